"""The campaign file: layout, row writes, done flags, resampling, resume checks."""

import json

import h5py
import numpy as np
import pytest

from hpcfdem.campaign.store import (
    CRUSH_COLUMNS,
    INDEX_COLUMNS,
    LAYOUT,
    TaskResult,
    _build_key,
    column,
    create_store,
    open_store,
    read_campaign,
    resample_curve,
    write_xdmf,
)
from hpcfdem.campaign.tasks import build_tasks, campaign_from_dict
from hpcfdem.errors import StoreError

GRAINS = [("ellipsoids", f"ell-{i:03d}") for i in range(3)]


@pytest.fixture
def comm():
    from mpi4py import MPI

    return MPI.COMM_SELF


def _cfg(**kw):
    base = {"stage": "synthetic", "grains": [{"dataset": "ellipsoids", "count": 3}],
            "shape": {"levels": [80, 320]}, "store": {"curve_points": 11, "raw_points": 50}}
    base.update(kw)
    return campaign_from_dict(base)


def test_layout_created_up_front_with_attributes(tmp_path, comm):
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    store = create_store(tmp_path / "c.h5", cfg, tasks, GRAINS, comm)
    store.close()
    with h5py.File(tmp_path / "c.h5", "r") as f:
        assert set(f) == {"meta", "grains", "shapes", "meshes", "crush", "weibull"}
        assert f.attrs["layout"] == LAYOUT
        assert json.loads(f.attrs["config_json"])["shape"]["levels"] == [80, 320]
        for key in ("git_hash", "hpcfdem_version", "created_utc", "task_digest"):
            assert f.attrs[key]
        T = len(tasks)
        assert f["meta/done"].shape == (T,) and not f["meta/done"][...].any()
        assert f["crush/force"].shape == (T, 11)
        assert f["crush/raw_force"].shape == (T, 50)
        assert f["meshes/vertices"].shape == (T, 320 // 2 + 2, 3)
        assert f["meshes/faces"].shape == (T, 320, 3)
        np.testing.assert_allclose(f["crush/disp_grid"][...], np.linspace(0, 6e-5, 11))
        assert list(np.char.decode(f["meta/variant"][...])[:2]) == ["spherical", "spherical"]
        assert list(f["meta/level"][...][:2]) == [80, 320]
        assert f["meta/status"][...].sum() == 0


def test_write_task_then_done_and_read_back(tmp_path, comm):
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    store = create_store(tmp_path / "c.h5", cfg, tasks, GRAINS, comm)
    v = np.random.default_rng(1).normal(size=(42, 3))
    f = np.arange(240).reshape(80, 3) % 42
    disp = np.linspace(0.0, 3e-5, 200)            # half the grid's travel
    res = TaskResult(indices={"volume_m3": 2.5e-10, "sphericity": 0.9},
                     fit={"rms_error": 0.01}, vertices=v, faces=f,
                     mesh={"n_tets": 100, "n_nodes": 40}, disp=disp, force=2e6 * disp,
                     crush={"peak_force_N": 60.0, "strength_Pa": 6e7},
                     timings={"shape_s": 0.5, "crush_s": 2.0}, star_shaped=1)
    store.write_task(3, res, rank=0, attempt=1, t_start=1.0, wall=2.5)
    store.write_task(4, None, rank=0, attempt=1, t_start=2.0, wall=0.1,
                     error="MeshError: broken")
    assert list(np.flatnonzero(store.done_mask())) == [3, 4]
    store.close()
    d = read_campaign(tmp_path / "c.h5")
    assert list(d["meta/status"][[2, 3, 4]]) == [0, 1, 2]
    assert d["meta/error"][4] == "MeshError: broken" and d["meta/error"][3] == ""
    i = INDEX_COLUMNS.index("sphericity")
    assert d["shapes/indices"][3, i] == 0.9 and np.isnan(d["shapes/indices"][3, 0:1]).sum() == 0
    assert np.isnan(d["shapes/indices"][3, INDEX_COLUMNS.index("roundness")])
    assert d["meshes/n_vertices"][3] == 42 and d["meshes/n_faces"][3] == 80
    np.testing.assert_array_equal(d["meshes/vertices"][3, :42], v)
    assert np.isnan(d["meshes/vertices"][3, 42:]).all() and (d["meshes/faces"][3, 80:] == -1).all()
    # raw series thinned to ≤ 50 points by an integer stride, length of the original kept
    assert d["crush/raw_len"][3] == 200 and d["crush/raw_stride"][3] == 4
    np.testing.assert_array_equal(d["crush/raw_disp"][3, :50], disp[::4])
    # the common grid: exact for a linear curve inside the series, NaN past its end
    grid = d["crush/disp_grid"]
    inside = grid <= 3e-5
    np.testing.assert_allclose(d["crush/force"][3, inside], 2e6 * grid[inside], rtol=1e-12)
    assert np.isnan(d["crush/force"][3, ~inside]).all()
    assert column(d, "crush/summary", "peak_force_N")[3] == 60.0
    assert d["meta/wall_s"][3] == 2.5 and d["meta/crush_s"][3] == 2.0
    assert np.isnan(d["crush/summary"][4]).all()
    assert len(CRUSH_COLUMNS) == d["crush/summary"].shape[1]


def test_surface_over_capacity_is_a_store_error(tmp_path, comm):
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    store = create_store(tmp_path / "c.h5", cfg, tasks, GRAINS, comm)
    try:
        big = TaskResult(vertices=np.zeros((500, 3)), faces=np.zeros((996, 3), int))
        with pytest.raises(StoreError, match="row capacity"):
            store.write_task(0, big, rank=0, attempt=1, t_start=0.0, wall=0.0)
        assert not store.done_mask()[0]
    finally:
        store.close()


def test_open_for_resume_checks_the_task_list(tmp_path, comm):
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    create_store(tmp_path / "c.h5", cfg, tasks, GRAINS, comm).close()
    s = open_store(tmp_path / "c.h5", cfg, tasks, comm)
    assert s.n_rows == len(tasks)
    s.close()
    other = _cfg(shape={"levels": [80, 320], "nmax": 10})
    with pytest.raises(StoreError, match="different task list"):
        open_store(tmp_path / "c.h5", other, build_tasks(other, GRAINS), comm)
    wider = _cfg(store={"curve_points": 12, "raw_points": 50})
    with pytest.raises(StoreError, match="another shape"):
        open_store(tmp_path / "c.h5", wider, build_tasks(wider, GRAINS), comm)
    with pytest.raises(StoreError, match="shard"):
        open_store(tmp_path / "c.h5", cfg, tasks, comm, shard=(0, 2))
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(StoreError, match="junk.h5"):
        open_store(tmp_path / "junk.h5", cfg, tasks, comm)


def test_resample_curve():
    d = np.array([0.0, 1.0, 2.0])
    f = np.array([0.0, 10.0, 0.0])
    out = resample_curve(d, f, np.array([-1.0, 0.5, 1.5, 2.0, 2.5]))
    np.testing.assert_allclose(out[1:4], [5.0, 5.0, 0.0])
    assert np.isnan(out[0]) and np.isnan(out[4])


def test_xdmf_references_finished_surfaces(tmp_path, comm):
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    store = create_store(tmp_path / "c.h5", cfg, tasks, GRAINS, comm)
    from hpcfdem.shapes.geodesic import icosphere

    v, f = icosphere(1)
    store.write_task(1, TaskResult(vertices=v, faces=f), rank=0, attempt=1,
                     t_start=0.0, wall=0.0)
    store.close()
    text = write_xdmf(tmp_path / "c.h5").read_text()
    assert text.count("<Grid Name=\"t") == 1 and "t0001_ell-000_spherical_320" in text
    assert "c.h5:/meshes/faces" in text and 'NumberOfElements="80"' in text


def test_resume_refuses_a_file_of_another_data_set_build(tmp_path, comm, monkeypatch):
    """Grains keep their names when a data set is rebuilt by a new procedure: the build
    key, not the name, says whether a file's rows belong to today's grains."""
    import hpcfdem.shapes.datasets as ds

    grains = [("lbs82", "os20003"), ("lbs82", "os20004")]
    cfg = _cfg(grains=[{"dataset": "lbs82", "count": 2}])
    tasks = build_tasks(cfg, grains)
    create_store(tmp_path / "c.h5", cfg, tasks, grains, comm).close()
    with h5py.File(tmp_path / "c.h5", "r") as f:
        assert json.loads(f.attrs["dataset_builds"]) == {"lbs82": ds.cache_key("lbs82")[:16]}
    open_store(tmp_path / "c.h5", cfg, tasks, comm).close()
    monkeypatch.setattr(ds, "CODE_VERSION", "another procedure")
    _build_key.cache_clear()          # the key is hashed once per process
    with pytest.raises(StoreError, match="another version of the data sets"):
        open_store(tmp_path / "c.h5", cfg, tasks, comm)
    monkeypatch.undo()
    _build_key.cache_clear()          # later tests hash the real build again

"""The real stages on a synthetic ellipsoid: SH fit (both variants) → geodesic surface →
indices, mesh quality → gmsh tets → a short FDEM crush, through the campaign driver."""

import numpy as np
import pytest

from hpcfdem.campaign.stages import surface_quality, synthetic_ellipsoid, tet_quality
from hpcfdem.campaign.store import (
    AREA_BINS,
    CRUSH_COLUMNS,
    FIT_COLUMNS,
    HEIGHT_BINS,
    INDEX_COLUMNS,
    read_campaign,
)
from hpcfdem.shapes.geodesic import icosphere


def test_surface_quality_of_an_icosphere():
    v, f = icosphere(3)
    pa, ph, val = surface_quality(v, f)
    # PDFs integrate to one; valences of a geodesic sphere: 12 of 5, the rest 6
    assert np.sum(pa * np.diff(AREA_BINS)) == pytest.approx(1.0)
    assert np.sum(ph * np.diff(HEIGHT_BINS)) == pytest.approx(1.0)
    assert val[5] == 12 and val[6] == len(v) - 12 and val.sum() == len(v)
    # near-equilateral triangles: n_H close to 1, n_A close to 1
    centres = 0.5 * (HEIGHT_BINS[1:] + HEIGHT_BINS[:-1])
    assert abs(np.sum(centres * ph * np.diff(HEIGHT_BINS)) - 1.0) < 0.15


def test_tet_quality_of_a_regular_tet():
    p = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    q = tet_quality(p, np.array([[0, 2, 1, 3]]))      # positively oriented
    assert q["min_dihedral_deg"] == pytest.approx(np.degrees(np.arccos(1 / 3)))
    assert q["min_radius_ratio"] == pytest.approx(1.0)
    assert q["min_volume_m3"] == pytest.approx(8 / 3)


def _run(tmp_path, stage, **kw):
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.tasks import campaign_from_dict

    cfg = campaign_from_dict({
        "name": "stages", "stage": stage,
        "grains": [{"dataset": "ellipsoids", "count": 1}],
        "shape": {"levels": [80], "nmax": 6, "refit_degrees": [3]},
        "crush": {"max_displacement_m": 1.0e-6},
        "store": {"curve_points": 11, "raw_points": 1000}, **kw,
    })
    s = run_campaign(cfg, tmp_path / "c.h5", MPI.COMM_SELF, progress=None)
    d = read_campaign(tmp_path / "c.h5")
    assert s["failed"] == 0, d["meta/error"]
    assert s["fits_computed"] == 2
    return d


def test_shape_stage_through_the_driver(tmp_path):
    d = _run(tmp_path, "shape")
    axes, _ = synthetic_ellipsoid(0)
    vol = 4 / 3 * np.pi * np.prod(axes)
    for r in range(2):
        idx = dict(zip(INDEX_COLUMNS, d["shapes/indices"][r], strict=True))
        fit = dict(zip(FIT_COLUMNS, d["shapes/fit"][r], strict=True))
        # an 80-triangle SH surface of the ellipsoid: volume within 20 %, elongation b/a
        assert idx["volume_m3"] == pytest.approx(vol, rel=0.2)
        assert idx["elongation"] == pytest.approx(axes[1] / axes[0], rel=0.1)
        assert fit["rms_dist"] < 0.05 and fit["condition_number"] >= 1.0
        assert d["meshes/n_faces"][r] == 80 and d["meshes/n_tets"][r] > 20
        assert d["meshes/tet_quality"][r, 0] > 0      # no degenerate tet
        assert np.isnan(d["crush/summary"][r]).all()  # shape stage only
    assert (d["shapes/star_shaped"] == 1).all()       # an ellipsoid is star-shaped
    assert d["meta/variant"][1] == "cartesian"
    assert d["shapes/fit"][1, FIT_COLUMNS.index("param_time_s")] > 0
    assert d["shapes/fit"][1, FIT_COLUMNS.index("flipped_faces")] == 0
    assert (d["shapes/valid"] == 1).all()


def test_shape_stage_stores_refits_and_the_source_reference(tmp_path):
    """Fig. 3's data: the indices of a refit at each listed degree (at 1280 triangles)
    against the source surface's own indices, stored by every task."""
    d = _run(tmp_path, "shape")
    axes, _ = synthetic_ellipsoid(0)
    vol = 4 / 3 * np.pi * np.prod(axes)
    ref = dict(zip(d["grains/indices@columns"], d["grains/indices"][0], strict=True))
    assert ref["volume_m3"] == pytest.approx(vol, rel=0.01)   # 1280-face ellipsoid
    assert ref["elongation"] == pytest.approx(axes[1] / axes[0], rel=0.01)
    assert 0 < ref["roundness"] <= 1
    assert d["grains/area_pdf"][0].sum() > 0 and d["grains/valence_hist"][0].sum() == 642
    cols = d["shapes/nmax_indices@columns"]
    assert d["shapes/nmax_rms_dist@method"] == "refit"
    for r in range(2):
        refits = d["shapes/nmax_indices"][r]
        done = np.isfinite(refits[:, cols.index("volume_m3")])
        assert list(np.flatnonzero(done)) == [3, 6]             # the listed degree + nmax
        assert np.isfinite(d["shapes/nmax_rms_dist"][r, [3, 6]]).all()
        err = [abs(refits[n, cols.index("volume_m3")] / ref["volume_m3"] - 1) for n in (3, 6)]
        assert err[1] <= err[0] + 1e-3 and err[1] < 0.03      # degree 6 closer than 3


def test_fields_grains_write_their_crush_outputs(tmp_path):
    d = _run(tmp_path, "full", store={"curve_points": 11, "raw_points": 1000,
                                      "fields_grains": ["ell-000"]})
    for r in range(2):
        rel = d["meta/fields_dir"][r]
        assert rel == f"c_fields/ell-000_{d['meta/variant'][r]}_80"
        assert (tmp_path / rel / "fields.vtu").is_file()
        assert (tmp_path / rel / "summary.json").is_file()


def test_crush_stage_through_the_driver(tmp_path):
    d = _run(tmp_path, "full")
    for r in range(2):
        crush = dict(zip(CRUSH_COLUMNS, d["crush/summary"][r], strict=True))
        assert d["meshes/n_interfaces"][r] > d["meshes/n_tets"][r]
        # 1 µm of travel at 2 nm per step, a positive peak force, σ = F/d²
        assert crush["steps"] == pytest.approx(501, abs=2)
        assert crush["peak_force_N"] > 0
        assert crush["strength_Pa"] == pytest.approx(crush["peak_force_N"] / crush["size_m"] ** 2)
        assert 0.5e-3 < crush["size_m"] < 1.5e-3          # the grain scaled to d_eq = 1 mm
        assert d["crush/raw_len"][r] == crush["steps"]
        n = int(d["crush/raw_len"][r])
        peak = np.nanmax(d["crush/raw_force"][r, :n])
        assert peak == pytest.approx(crush["peak_force_N"])
        assert np.isfinite(d["crush/force"][r]).all()      # the grid ends at the travel


def test_a_source_reference_that_fails_leaves_the_task_ok(tmp_path, monkeypatch):
    """The source surface's own indices are the reference of the errors, not a stage of
    the task: when they cannot be computed the task goes on and says why."""
    import json

    import hpcfdem.report.shapes as rs

    def broken(surface):
        raise ValueError("no sphere map")

    monkeypatch.setattr(rs, "original_indices", broken)
    d = _run(tmp_path, "shape", schedule={"isolation": "none"})
    assert (d["meta/status"] == 1).all()
    assert np.isnan(d["grains/indices"][0]).all()
    assert d["grains/valence_hist"][0].sum() == 642          # the mesh quality still there
    assert json.loads(d["shapes/stats_json"][0])["reference_error"] == (
        "ValueError: no sphere map")

"""An invalid SH surface is recorded as a failed task with its defects, never meshed."""

import json

import numpy as np

# the modules that bind evaluate_on_geodesic at import are imported before a test
# patches it, so that they do not keep the patched function for later tests
import hpcfdem.report.shapes  # noqa: F401
import hpcfdem.shapes.reconstruct  # noqa: F401
from hpcfdem.campaign.store import read_campaign


def _run_shape_stage(tmp_path, level):
    """One spherical SH ellipsoid through the campaign's shape stage at ``level`` triangles."""
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.tasks import campaign_from_dict

    cfg = campaign_from_dict({
        "name": "shape", "stage": "shape",
        "grains": [{"dataset": "ellipsoids", "count": 1}],
        "shape": {"levels": [level], "nmax": 6, "variants": ["spherical"]},
        "store": {"curve_points": 11, "raw_points": 1000},
        "schedule": {"isolation": "none"},     # the monkeypatches live in this process
    })
    return run_campaign(cfg, tmp_path / "c.h5", MPI.COMM_SELF, progress=None)


def test_self_intersecting_surface_fails_its_task_and_is_not_meshed(tmp_path, monkeypatch):
    import hpcfdem.meshing.tets as tets
    import hpcfdem.shapes.geodesic as geodesic
    from hpcfdem.shapes.surface import Surface

    real = geodesic.evaluate_on_geodesic

    def spiked(model, level, name=None):
        """The real SH surface with vertex 0 pushed through the centre and out."""
        s = real(model, level, name)
        v = s.vertices.copy()
        c = v.mean(axis=0)
        v[0] = c - 1.3 * (v[0] - c)
        return Surface(v, s.faces, s.name, s.source, s.meta)

    meshed = []
    monkeypatch.setattr(geodesic, "evaluate_on_geodesic", spiked)
    monkeypatch.setattr(tets, "mesh_surface", lambda *a, **k: meshed.append(a))
    s = _run_shape_stage(tmp_path, 80)
    d = read_campaign(tmp_path / "c.h5")
    assert s["failed"] == 1 and meshed == []
    assert d["meta/status"][0] == 2
    err = d["meta/error"][0]
    err = err.decode() if isinstance(err, bytes) else str(err)
    assert err.startswith("MeshError: ell-000: spherical SH at level 80 is not a valid surface")
    assert "self-intersecting" in err
    st = json.loads(d["shapes/stats_json"][0])
    assert st["valid"] is False and st["defects"][0].startswith("self-intersecting")
    # a spike through the centre is no local fold: untangling it changes the shape
    assert st["repair"]["attempted"] and not st["repair"]["repaired"]
    # the fit and the surface are kept, the indices and the tets are not computed
    assert d["meshes/n_faces"][0] == 80 and d["meshes/n_tets"][0] == 0
    assert np.isfinite(d["shapes/fit"][0]).any() and np.isnan(d["shapes/indices"][0]).all()


def test_a_folded_surface_is_repaired_and_the_repair_recorded(tmp_path, monkeypatch):
    import hpcfdem.shapes.geodesic as geodesic
    from hpcfdem.shapes.repair import vertex_neighbours
    from hpcfdem.shapes.surface import Surface
    from hpcfdem.shapes.validate import surface_defects

    real = geodesic.evaluate_on_geodesic
    folded_pairs = []

    def folded(model, level, name=None):
        """The real SH surface with vertex 7 carried 1.8 edges past a neighbour."""
        s = real(model, level, name)
        v = s.vertices.copy()
        indptr, idx = vertex_neighbours(s.faces, len(v))
        v[7] = v[7] + 1.8 * (v[idx[indptr[7]]] - v[7])
        folded_pairs.append(surface_defects(v, s.faces)["self_intersecting_pairs"])
        return Surface(v, s.faces, s.name, s.source, s.meta)

    monkeypatch.setattr(geodesic, "evaluate_on_geodesic", folded)
    s = _run_shape_stage(tmp_path, 1280)
    d = read_campaign(tmp_path / "c.h5")
    assert folded_pairs and folded_pairs[0] > 0  # the evaluated surface was folded
    assert s["failed"] == 0
    st = json.loads(d["shapes/stats_json"][0])
    assert st["valid"] is True and st["repair"]["repaired"] is True
    assert st["repair"]["moved_vertices"] > 0 and st["repair"]["max_index_change"] < 0.01
    assert np.isfinite(d["shapes/indices"][0]).any()

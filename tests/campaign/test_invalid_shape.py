"""An invalid SH surface is recorded as a failed task with its defects, never meshed."""

import json

import numpy as np

from hpcfdem.campaign.store import read_campaign


def test_self_intersecting_surface_fails_its_task_and_is_not_meshed(tmp_path, monkeypatch):
    from mpi4py import MPI

    import hpcfdem.meshing.tets as tets
    import hpcfdem.report.shapes  # noqa: F401  (modules that bind the real function at
    import hpcfdem.shapes.geodesic as geodesic
    import hpcfdem.shapes.reconstruct  # noqa: F401  import must not bind the patch)
    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.tasks import campaign_from_dict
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
    cfg = campaign_from_dict({
        "name": "invalid", "stage": "shape",
        "grains": [{"dataset": "ellipsoids", "count": 1}],
        "shape": {"levels": [80], "nmax": 6, "variants": ["spherical"]},
        "store": {"curve_points": 11, "raw_points": 1000},
        "schedule": {"isolation": "none"},     # the monkeypatches live in this process
    })
    s = run_campaign(cfg, tmp_path / "c.h5", MPI.COMM_SELF, progress=None)
    d = read_campaign(tmp_path / "c.h5")
    assert s["failed"] == 1 and meshed == []
    assert d["meta/status"][0] == 2
    err = d["meta/error"][0]
    err = err.decode() if isinstance(err, bytes) else str(err)
    assert err.startswith("MeshError: ell-000: spherical SH at level 80 is not a valid surface")
    assert "self-intersecting" in err
    st = json.loads(d["shapes/stats_json"][0])
    assert st["valid"] is False and st["defects"][0].startswith("self-intersecting")
    # the fit and the surface are kept, the indices and the tets are not computed
    assert d["meshes/n_faces"][0] == 80 and d["meshes/n_tets"][0] == 0
    assert np.isfinite(d["shapes/fit"][0]).any() and np.isnan(d["shapes/indices"][0]).all()

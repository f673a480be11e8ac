"""reconstruct(): both variants end to end, stats, the map cache (the CLI: tests/cli)."""

from pathlib import Path

import numpy as np
import pytest

from hpcfdem.errors import FitError
from hpcfdem.shapes.reconstruct import clear_cache, reconstruct
from hpcfdem.shapes.sh_fit import StarShapeWarning

_spec = __import__("importlib.util").util.spec_from_file_location(
    "_sh_shapes", Path(__file__).with_name("_sh_shapes.py"))
H = __import__("importlib.util").util.module_from_spec(_spec)
_spec.loader.exec_module(H)


def test_spherical_reconstruction_of_band_limited_grain_is_exact():
    c = H.star_coeffs(nmax=8, seed=21)
    s = H.sh_star(c, level=3)
    model, out, st = reconstruct(s, "spherical", 8, 4, centre=np.zeros(3), errors=True,
                                 sampling="vertices")  # the vertices lie on it exactly
    assert out.n_faces == 5120
    np.testing.assert_allclose(model.coefficients, c, rtol=1e-8, atol=1e-12 * c[0])
    # original vertices lie on the exact surface; the level-4 facets sit within chord error
    assert st["max_dist"] < 2e-3
    assert st["residual_rms_rel"] < 1e-12
    assert st["star_shaped"]


def test_cartesian_reconstruction_of_non_star_grain():
    clear_cache()
    s, _ = H.cart_surface(H.banana_coeffs(nmax=6), level=3)
    model, out, st = reconstruct(s, "cartesian", 15, 4, errors=True)
    assert st["flipped_faces"] == 0 and st["bijective"]
    assert not st["param_cached"]
    assert st["rms_dist"] < 3e-3 and st["max_dist"] < 2e-2  # measured 1.5e-3, 1.3e-2
    assert abs(st["volume_error"]) < 0.03
    assert out.volume > 0
    _, _, st2 = reconstruct(s, "cartesian", 10, 3)
    assert st2["param_cached"] and st2["param_time_s"] == st["param_time_s"]
    assert model.stats["flipped_faces"] == 0  # stats travel with the model


def test_cartesian_beats_spherical_on_non_star():
    s, _ = H.cart_surface(H.banana_coeffs(nmax=6), level=3)
    with pytest.warns(StarShapeWarning):
        _, _, sph = reconstruct(s, "spherical", 12, 3, errors=True)
    _, _, cart = reconstruct(s, "cartesian", 12, 3, errors=True)
    assert cart["rms_dist"] < 0.2 * sph["rms_dist"]


def test_bad_variant():
    s = H.sh_star(H.star_coeffs(nmax=3), level=2)
    with pytest.raises(FitError, match="variant"):
        reconstruct(s, "polar", 3, 2)


def test_point_mesh_distance_against_brute_force():
    from hpcfdem.shapes.convergence import point_mesh_distance
    from hpcfdem.shapes.geodesic import icosphere

    v, f = icosphere(2)
    rng = np.random.default_rng(5)
    p = rng.normal(size=(200, 3)) * rng.uniform(0.2, 2.0, (200, 1))
    d = point_mesh_distance(p, v, f)
    # brute force: dense sampling of every triangle (barycentric grid) bounds from above
    w = np.array([(i, j) for i in range(21) for j in range(21 - i)]) / 20.0
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    pts = (a[:, None] + w[None, :, :1] * (b - a)[:, None] + w[None, :, 1:] * (c - a)[:, None])
    pts = pts.reshape(-1, 3)
    from scipy.spatial import cKDTree

    dd, _ = cKDTree(pts).query(p)
    assert (d <= dd + 1e-12).all()
    assert np.abs(d - dd).max() < 0.01  # sampling step bounds the gap
    # points on the mesh: distance 0; a vertex-region point: exact distance
    np.testing.assert_allclose(point_mesh_distance(v, v, f), 0.0, atol=1e-15)
    far = 3.0 * v[:1]
    np.testing.assert_allclose(point_mesh_distance(far, v, f), [2.0], rtol=1e-12)


def test_convergence_study_records_and_plot(tmp_path):
    from hpcfdem.shapes.convergence import aggregate, plot_study, run_study

    groups = {"grains": [H.sh_star(H.star_coeffs(nmax=5, seed=s), level=3) for s in (1, 2)],
              "frags": [H.cart_surface(H.banana_coeffs(nmax=6), level=3)[0]]}
    rec = run_study(groups, ["spherical", "cartesian"], [2, 6], level=3)
    assert len(rec) == 3 * 2 * 2
    star = [r for r in rec if r["group"] == "grains" and r["variant"] == "spherical"]
    # band-limited at degree 5: nmax 6 is exact up to facets, nmax 2 is not
    assert max(r["rms_dist"] for r in star if r["nmax"] == 6) < 2e-3
    assert min(r["rms_dist"] for r in star if r["nmax"] == 2) > 3e-3
    cart = [r for r in rec if r["variant"] == "cartesian"]
    assert all(r["flipped_faces"] == 0 and r["param_time_s"] > 0 for r in cart)
    rows = aggregate(rec)
    assert {(r["group"], r["variant"], r["nmax"]) for r in rows} == {
        (g, v, n) for g in ("grains", "frags") for v in ("spherical", "cartesian") for n in (2, 6)}
    plot_study(rec, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 10000


def test_sanity_flags_blown_up_and_inverted_reconstructions():
    from hpcfdem.shapes.geodesic import icosphere
    from hpcfdem.shapes.reconstruct import reconstruction_sanity
    from hpcfdem.shapes.surface import Surface

    u, f = icosphere(2)
    grain = Surface(u * 5e-4, f)
    assert reconstruction_sanity(grain, Surface(u * 5.5e-4, f)) == (True, pytest.approx(1.1))
    blown = u * 5e-4
    blown[7] *= 300.0  # one vertex flung far away, as a diverged fit does
    assert reconstruction_sanity(grain, Surface(blown, f))[0] is False
    assert reconstruction_sanity(grain, Surface(u * 5e-4, f[:, ::-1]))[0] is False  # inverted


def test_resample_on_geodesic_lies_on_the_input_with_the_geodesic_triangles():
    from hpcfdem.shapes.convergence import point_mesh_distance
    from hpcfdem.shapes.geodesic import icosphere
    from hpcfdem.shapes.reconstruct import resample_on_geodesic
    from hpcfdem.shapes.surface import enclosed_volume

    s, _ = H.cart_surface(H.banana_coeffs(nmax=6), level=4)  # non-star: needs the map
    r = resample_on_geodesic(s, 3)
    assert r.n_faces == 1280
    np.testing.assert_array_equal(r.faces, icosphere(3)[1])
    size = np.ptp(s.vertices, axis=0).max()
    assert point_mesh_distance(r.vertices, s.vertices, s.faces).max() < 1e-12 * size
    v0, v1 = enclosed_volume(s.vertices, s.faces), enclosed_volume(r.vertices, r.faces)
    assert 0.9 * v0 < v1 < v0  # chords of a convex-ish surface cut a little off

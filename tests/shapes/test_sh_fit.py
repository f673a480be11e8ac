"""Spherical and Cartesian SH fits: exact recovery, sphere/ellipsoid, rotation invariance,
ray sampling against vertex sampling on an elongated grain."""

from pathlib import Path

import numpy as np
import pytest

from hpcfdem.errors import FitError
from hpcfdem.shapes import sh_basis as sb
from hpcfdem.shapes.parameterise import parameterise
from hpcfdem.shapes.sh_fit import (
    IllConditionedFitWarning,
    StarShapeWarning,
    direction_gap_deg,
    fit_cartesian,
    fit_spherical,
    radial_visibility,
)
from hpcfdem.shapes.surface import Surface

_spec = __import__("importlib.util").util.spec_from_file_location(
    "_sh_shapes", Path(__file__).with_name("_sh_shapes.py"))
H = __import__("importlib.util").util.module_from_spec(_spec)
_spec.loader.exec_module(H)
_mspec = __import__("importlib.util").util.spec_from_file_location(
    "_meshes", Path(__file__).with_name("_meshes.py"))
M = __import__("importlib.util").util.module_from_spec(_mspec)
_mspec.loader.exec_module(M)


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def test_spherical_recovers_known_coefficients():
    # the vertices lie on the SH surface exactly; rays meet its flat triangles instead
    c = H.star_coeffs(nmax=10, seed=1)
    s = H.sh_star(c, level=3)
    m = fit_spherical(s, 10, centre=np.zeros(3), sampling="vertices")
    assert _rel(m.coefficients, c) < 1e-8
    assert m.stats["condition_number"] >= 1.0
    assert m.stats["residual_max_m"] < 1e-15
    assert m.stats["star_shaped"]


def test_spherical_higher_nmax_keeps_recovery():
    c = H.star_coeffs(nmax=6, seed=2)
    s = H.sh_star(c, level=3)
    m = fit_spherical(s, 15, centre=np.zeros(3), sampling="vertices")
    assert _rel(m.coefficients[: len(c)], c) < 1e-8
    assert np.abs(m.coefficients[len(c):]).max() < 1e-8 * np.abs(c).max()


def test_sphere_gives_degree_zero_only():
    from hpcfdem.shapes.geodesic import icosphere

    u, f = icosphere(3)
    centre = np.array([2e-3, -1e-3, 5e-4])
    s = Surface(centre + 7e-4 * u, f)
    m = fit_spherical(s, 12, sampling="vertices")  # centre = mean of the vertices
    np.testing.assert_allclose(m.centre, centre, atol=1e-15)
    assert m.coefficients[0] == pytest.approx(7e-4 * np.sqrt(4 * np.pi), rel=1e-12)
    assert np.abs(m.coefficients[1:]).max() < 1e-12 * m.coefficients[0]


def test_ray_fit_converges_to_the_sh_surface_as_its_mesh_refines():
    """Rays meet the chords of the triangulated SH surface, which lie within h²/8 · |r''|
    of it: the coefficient error falls about 4x per level (measured 5.4e-3, 1.4e-3,
    3.6e-4 at levels 3, 4, 5)."""
    c = H.star_coeffs(nmax=10, seed=1)
    err = [_rel(fit_spherical(H.sh_star(c, level=lv), 10, centre=np.zeros(3)).coefficients, c)
           for lv in (3, 4, 5)]  # fmt: skip
    assert err[2] < 1e-3
    assert err[1] < err[0] / 3 and err[2] < err[1] / 3


def test_ray_sampling_is_well_posed_where_vertex_sampling_is_not():
    """A 5:1:1 ellipsoid with 642 vertices: the vertex directions crowd towards the long
    axis and leave a 17° gap; the vertex fit at nmax 15 is ill-conditioned and dips below
    r = 0 between samples. The ray fit has the condition number of the Fibonacci set and
    keeps r_min / r_max at the exact 1/5 within the facets' chord error."""
    from hpcfdem.shapes.geodesic import icosphere

    v, f = M.ellipsoid(5e-4, 1e-4, 1e-4, level=3)
    s = Surface(v, f, name="needle")
    u4 = icosphere(4)[0]
    with pytest.warns(IllConditionedFitWarning, match="ill-conditioned"):
        mv = fit_spherical(s, 15, sampling="vertices")
    assert mv.stats["condition_number"] > 1e4 and mv.stats["largest_gap_deg"] > 15
    rv = mv.radius_at(u4)
    assert rv.min() < 0
    mr = fit_spherical(s, 15)
    assert mr.stats["sampling"] == "rays" and mr.stats["n_points"] == 4000
    assert mr.stats["condition_number"] < 1.01 and mr.stats["largest_gap_deg"] < 3
    assert mr.stats["multi_hit_fraction"] == 0.0
    rr = mr.radius_at(u4)
    assert rr.min() / rr.max() == pytest.approx(0.2, abs=0.02)


def test_ray_fit_takes_the_outermost_crossing_of_a_non_star_grain():
    """Two concentric spheres (radii 1 and 2 mm) as one mesh: every ray crosses twice and
    the fit is the outer sphere, where the vertex fit averages the two."""
    from hpcfdem.shapes.geodesic import icosphere

    u, f = icosphere(4)
    s = Surface(np.vstack([1e-3 * u, 2e-3 * u]), np.vstack([f, f + len(u)]), name="shells")
    m = fit_spherical(s, 6, warn=False)
    assert m.stats["multi_hit_fraction"] == 1.0 and m.stats["miss_fraction"] == 0.0
    y00 = np.sqrt(4 * np.pi)
    assert m.coefficients[0] / y00 == pytest.approx(2e-3, rel=2e-3)  # chord sag at level 4
    mv = fit_spherical(s, 6, warn=False, sampling="vertices")
    assert mv.coefficients[0] / y00 == pytest.approx(1.5e-3, rel=1e-9)


def test_centre_outside_the_grain_samples_zero_radius_and_warns():
    s = H.sh_star(H.star_coeffs(nmax=3), level=3)
    with pytest.warns(StarShapeWarning, match="outside the solid"):
        m = fit_spherical(s, 4, centre=np.array([1e-2, 0.0, 0.0]))
    assert 0.9 < m.stats["miss_fraction"] < 1.0  # only a narrow cone of rays meets it
    assert m.stats["multi_hit_fraction"] > 0  # those that do, cross it twice


def test_direction_gap_of_the_octahedron_and_of_a_hemisphere():
    octa = np.vstack([np.eye(3), -np.eye(3)])
    assert direction_gap_deg(octa) == pytest.approx(np.degrees(np.arccos(1 / np.sqrt(3))))
    from hpcfdem.shapes.star import fibonacci_directions

    d = fibonacci_directions(500)
    assert direction_gap_deg(d[d[:, 2] > 0.1]) == 180.0


def test_volume_centroid_option():
    c = H.star_coeffs(nmax=5, seed=3)
    s = H.sh_star(c, level=3)
    m = fit_spherical(s, 5, centre="volume")
    from hpcfdem.shapes.surface import volume_centroid

    np.testing.assert_allclose(m.centre, volume_centroid(s.vertices, s.faces))
    assert m.stats["centre_rule"] == "volume"


def test_cartesian_recovers_known_coefficients_star():
    # a star-shaped surface written as Cartesian SH (x = r(u) u is not band-limited, so
    # take Cartesian coefficients directly): ellipsoid plus low-degree bumps
    rng = np.random.default_rng(4)
    coef = np.zeros((sb.n_coeffs(8), 3))
    coef[:4] = H.ellipsoid_coeffs()
    coef[4:] = rng.normal(size=(coef.shape[0] - 4, 3)) * 4e-6
    s, u = H.cart_surface(coef, level=3)
    assert radial_visibility(s.vertices, s.faces, s.vertices.mean(0))["star_shaped"]
    m = fit_cartesian(s, 8, u)
    assert _rel(m.coefficients, coef) < 1e-8


def test_cartesian_recovers_known_coefficients_non_star():
    coef = H.banana_coeffs(nmax=6)
    s, u = H.cart_surface(coef, level=3)
    assert not radial_visibility(s.vertices, s.faces, s.vertices.mean(0))["star_shaped"]
    m = fit_cartesian(s, 6, u)
    assert _rel(m.coefficients, coef) < 1e-8


def test_ellipsoid_is_cartesian_degree_one_only():
    coef = H.ellipsoid_coeffs()
    s, u = H.cart_surface(coef, level=3)
    m = fit_cartesian(s, 10, u)
    d = m.degree_descriptors()
    assert d[2:].max() < 1e-12 * d[1]
    np.testing.assert_allclose(m.centre, [1e-4, -2e-4, 3e-4], atol=1e-16)


def test_ellipsoid_with_computed_map_degree_one_truncation_is_the_ellipsoid():
    """Any degree ≤ 1 Cartesian model is an ellipsoid x = c + M u. With the area-corrected
    map (not the linear one) the degree-1 part is the best-fit ellipsoid, not the input:
    measured semi-axes 0.894, 0.586, 0.388 mm for 1, 0.6, 0.35 mm; higher odd degrees
    carry the rest (the even ones vanish by symmetry)."""
    axes = np.array([1e-3, 0.6e-3, 0.35e-3])
    s, _ = H.cart_surface(H.ellipsoid_coeffs(axes=axes), level=3)
    pm = parameterise(s.vertices, s.faces)
    m = fit_cartesian(s, 15, pm.points)
    y1 = np.sqrt(3 / (4 * np.pi))
    mat = np.stack([m.coefficients[sb.sh_index(1, k)] for k in (1, -1, 0)], 1) * y1
    sv = np.linalg.svd(mat, compute_uv=False)
    np.testing.assert_allclose(sv, axes, rtol=0.15)
    np.testing.assert_allclose(m.centre, [1e-4, -2e-4, 3e-4], atol=1e-3 * axes[0])
    d = m.degree_descriptors()
    assert d[2] < 1e-2 * d[1]  # the shape is symmetric: even degrees ≥ 2 vanish


def test_spherical_degree_descriptors_rotation_invariant():
    c = H.star_coeffs(nmax=10, seed=5)
    s = H.sh_star(c, level=3, centre=(1e-4, 2e-4, -3e-4))
    q = H.rotation(2)
    sr = Surface(s.vertices @ q.T, s.faces)
    d0 = fit_spherical(s, 10, sampling="vertices").degree_descriptors()
    d1 = fit_spherical(sr, 10, sampling="vertices").degree_descriptors()
    np.testing.assert_allclose(d1, d0, rtol=1e-9, atol=1e-12 * d0[0])
    # the rays do not turn with the grain: equal up to how the chords are sampled
    r0 = fit_spherical(s, 10).degree_descriptors()
    r1 = fit_spherical(sr, 10).degree_descriptors()
    np.testing.assert_allclose(r1, r0, atol=2e-3 * r0[0])


def test_cartesian_degree_descriptors_rotation_invariant():
    """The map uses intrinsic quantities only, so a rotated input is fitted alike; the
    remaining difference is the optimiser's stopping tolerance."""
    s, _ = H.cart_surface(H.banana_coeffs(nmax=6), level=3)
    q = H.rotation(3)
    sr = Surface(s.vertices @ q.T, s.faces)
    opt = {"rtol": 1e-10, "max_iter": 3000}
    d0 = fit_cartesian(s, 12, parameterise(s.vertices, s.faces, **opt).points)
    d1 = fit_cartesian(sr, 12, parameterise(sr.vertices, sr.faces, **opt).points)
    d0, d1 = d0.degree_descriptors(), d1.degree_descriptors()
    np.testing.assert_allclose(d1, d0, atol=1e-4 * d0[0])


def test_non_star_warns_and_carries_on():
    s, _ = H.cart_surface(H.banana_coeffs(nmax=6), level=3)
    with pytest.warns(StarShapeWarning, match="not star-shaped"):
        m = fit_spherical(s, 8)
    assert not m.stats["star_shaped"]
    assert m.stats["back_facing_area_fraction"] > 0.05
    assert np.isfinite(m.coefficients).all()


def test_too_few_vertices_is_fit_error():
    s = H.sh_star(H.star_coeffs(nmax=3), level=1)  # 42 vertices
    with pytest.raises(FitError, match="unknowns"):
        fit_spherical(s, 6, sampling="vertices")
    with pytest.raises(FitError, match="rays but"):
        fit_spherical(s, 6, n_rays=40)
    assert fit_spherical(s, 6).stats["n_points"] == 4000  # rays need no fine mesh
    with pytest.raises(FitError, match="unknowns"):
        fit_cartesian(s, 6, s.vertices / np.linalg.norm(s.vertices, axis=1)[:, None])

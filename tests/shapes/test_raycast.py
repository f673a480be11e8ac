"""Rays from one centre: outermost crossing, crossing counts and located faces."""

import numpy as np
import pytest

from hpcfdem.shapes.geodesic import icosphere
from hpcfdem.shapes.raycast import radial_crossings, radial_locate
from hpcfdem.shapes.star import fibonacci_directions, ray_hits
from hpcfdem.shapes.surface import Surface


def _plane_distance(v, f, face, c, d):
    """Distance along each ray to the plane of its located face (n,)."""
    a = v[f[face, 0]]
    n = np.cross(v[f[face, 1]] - a, v[f[face, 2]] - a)
    return np.einsum("ij,ij->i", a - c, n) / np.einsum("ij,ij->i", d, n)


def test_outermost_crossing_of_nested_shells_and_the_count():
    u, f = icosphere(3)
    v = np.vstack([0.5 * u, 2.0 * u])
    ff = np.vstack([f, f + len(u)])
    d = fibonacci_directions(700)
    c = np.array([0.05, -0.02, 0.01])  # off the centre: the distances differ per ray
    t, n = radial_crossings(v, ff, c, d)
    assert (n == 2).all()
    face, _ = radial_locate(v, ff, c, d)
    assert (face >= len(f)).all()  # always a triangle of the outer shell
    np.testing.assert_allclose(t, _plane_distance(v, ff, face, c, d), rtol=1e-12)


def test_counts_agree_with_the_brute_force_kernel_on_a_folded_surface():
    """A 5:1:1 ellipsoid bent into an arc (y += 0.8 x²): rays that leave the inside of
    the bend pass through the tip of an arm, three crossings. Same counts as the
    Möller–Trumbore loop over every triangle (hpcfdem.shapes.star)."""
    u, f = icosphere(4)
    v = u * np.array([3.0, 0.6, 0.6])
    v[:, 1] += 0.8 * v[:, 0] ** 2
    s = Surface(v, f)
    c = np.zeros(3)
    d = fibonacci_directions(2000)
    t, n = radial_crossings(s.vertices, s.faces, c, d)
    ref, _ = ray_hits(s, c, d)
    np.testing.assert_array_equal(n, ref)
    assert (n == 3).sum() > 10 and set(np.unique(n)) <= {1, 3}
    assert (t > 0).all()


def test_located_barycentrics_give_the_crossing_point():
    u, f = icosphere(2)
    v = u * np.array([3.0, 2.0, 1.0])
    d = fibonacci_directions(300)
    face, bary = radial_locate(v, f, np.zeros(3), d)
    assert (face >= 0).all()
    assert np.all(bary > -1e-9) and np.allclose(bary.sum(1), 1.0)
    p = np.einsum("nj,njk->nk", bary, v[f[face]])
    t, _ = radial_crossings(v, f, np.zeros(3), d)
    np.testing.assert_allclose(p, t[:, None] * d, atol=1e-12)


def test_a_centre_outside_misses():
    u, f = icosphere(2)
    d = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    t, n = radial_crossings(u, f, np.array([3.0, 0.0, 0.0]), d)
    np.testing.assert_array_equal(n, [0, 2, 0])
    assert t[0] == 0.0 and t[1] == pytest.approx(4.0, abs=1e-12)
    face, _ = radial_locate(u, f, np.array([3.0, 0.0, 0.0]), d)
    assert face[0] == -1 and face[1] >= 0

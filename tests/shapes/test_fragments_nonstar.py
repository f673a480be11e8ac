"""Strict ray census (hpcfdem.shapes.nonstar): counts against an independent ray kernel."""

from __future__ import annotations

import numpy as np

from hpcfdem.shapes.anm import icosphere
from hpcfdem.shapes.nonstar import census, multi_hit_fraction, ray_crossings
from hpcfdem.shapes.star import fibonacci_directions, ray_hit_counts
from hpcfdem.shapes.surface import Surface


def _sphere(r=1.0, level=3):
    u, f = icosphere(level)
    return Surface(u * r, f, "sphere")


def _bent_sheet(bend=1.6):
    """A closed 'C': a flattened sphere bent by ``bend`` rad per unit length of its axis."""
    u, f = icosphere(4)
    v = u * np.array([1.0, 0.35, 0.35])
    ang = bend * v[:, 0]
    rad = 1.0 + v[:, 1]
    x = np.stack([rad * np.sin(ang), rad * np.cos(ang) - 1.0, v[:, 2]], axis=1)
    return Surface(x, f, "bent")


def test_convex_surface_has_one_crossing_per_ray():
    s = _sphere()
    d = fibonacci_directions(3000)
    counts = ray_crossings(s, np.zeros(3), d)
    assert (counts == 1).all()
    assert multi_hit_fraction(s, 3000) == 0.0


def test_point_outside_sees_zero_or_two_crossings():
    s = _sphere()
    d = fibonacci_directions(3000)
    counts = ray_crossings(s, np.array([3.0, 0.0, 0.0]), d)
    assert set(np.unique(counts)) == {0, 2}
    # rays hitting a unit sphere from distance 3 fill a cap of half-angle asin(1/3)
    cap = 0.5 * (1 - np.cos(np.arcsin(1 / 3)))
    assert abs((counts == 2).mean() - cap) < 0.01


def test_counts_equal_the_independent_moller_trumbore_kernel():
    s = _bent_sheet()
    c = s.vertices.mean(axis=0) + np.array([0.0, 0.05, 0.01])
    d = fibonacci_directions(4000)
    ours = ray_crossings(s, c, d)
    theirs = ray_hit_counts(s, c, d)
    assert (ours > 1).any()  # the fold is seen
    np.testing.assert_array_equal(ours, theirs)


def test_census_fields():
    # sphere: star; bent 1.6: a fold seen by < 1 % of the rays; bent 2.2: centroid outside
    out = census([_sphere(), _bent_sheet(1.6), _bent_sheet(2.2)], n_rays=2000)
    fr = out["multi_hit_fraction"]
    assert out["count"] == 3 and out["n_rays"] == 2000
    assert fr[0] == 0.0 and 0.0 < fr[1] < 0.01 and fr[2] == 1.0
    assert out["non_star_fraction"] == 2 / 3 and out["at_least_1pc"] == 1 / 3
    assert out["centroid_outside"] == 1 / 3
    assert out["multi_hit_fraction_median"] == fr[1] and out["multi_hit_fraction_max"] == 1.0

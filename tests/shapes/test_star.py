"""Star-shapedness by ray casting: sphere, ellipsoid, SH grain (star) and a bent banana (not)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hpcfdem.shapes.anm import anm_to_surface, icosphere, read_anm
from hpcfdem.shapes.star import fibonacci_directions, is_star_shaped, ray_hit_counts
from hpcfdem.shapes.surface import Surface

ROOT = Path(__file__).resolve().parents[2]


def _banana(bend_radius: float) -> Surface:
    """A 10:1:1 ellipsoid bent into an arc of the given radius (x along the arc)."""
    v, f = icosphere(4)
    v = v * np.array([5.0, 1.0, 1.0])
    x, y, z = v.T
    r = bend_radius + z
    w = np.stack([r * np.sin(x / bend_radius), y, r * np.cos(x / bend_radius) - bend_radius], 1)
    return Surface(w, f)


def test_fibonacci_directions_unit_and_balanced():
    d = fibonacci_directions(1000)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.abs(d.mean(axis=0)).max() < 2e-3


def test_convex_shapes_are_star():
    v, f = icosphere(3)
    assert is_star_shaped(Surface(v, f)) == (True, 0.0)
    assert is_star_shaped(Surface(v * [3.0, 1.0, 0.3], f)) == (True, 0.0)


def test_real_sh_grain_is_star():
    _, c = read_anm(sorted((ROOT / "data/vcctl/Ottawa-sand").glob("*.dat"))[0])
    star, frac = is_star_shaped(anm_to_surface(c, level=3), center=np.zeros(3))
    assert star and frac == 0.0  # r(θ, φ) > 0 is star about its SH origin by construction


def test_bent_banana_is_not_star():
    straight = _banana(1e6)
    assert is_star_shaped(straight)[0]
    assert is_star_shaped(_banana(10.0))[0]  # gently bent: still star
    star, frac = is_star_shaped(_banana(2.0))
    assert not star and 0.03 < frac < 0.5
    # from a point in the hollow under the arc, the chord ray meets the arm twice
    counts = ray_hit_counts(_banana(2.0), np.array([0.0, 0.0, -1.5]), np.array([[1.0, 0, 0]]))
    assert counts[0] == 2


def test_outside_center_counts_as_non_star():
    v, f = icosphere(2)
    star, frac = is_star_shaped(Surface(v, f), center=np.array([3.0, 0, 0]))
    assert not star and frac > 0.9
    with pytest.raises(ValueError):
        is_star_shaped(Surface(v, f), center="nowhere")


def test_pocket_depth_measures_the_gap():
    from hpcfdem.shapes.star import pocket_depth

    b = _banana(2.0)
    # from inside the middle of the arc, the chord ray leaves once: no gap
    assert pocket_depth(b, np.array([0.0, 0.0, -0.5]), np.array([1.0, 0, 0])) == 0.0
    v, f = icosphere(2)
    sphere = Surface(v, f)
    assert pocket_depth(sphere, np.zeros(3), np.array([0, 0, 1.0])) == 0.0
    assert pocket_depth(sphere, np.array([3.0, 0, 0]), np.array([0, 0, 1.0])) == np.inf
    # two nested spheres seen from the centre: gap between radius 1 and 2 is outside
    v2 = np.concatenate([v, 2 * v])
    f2 = np.concatenate([f, f + len(v)])
    d = pocket_depth(Surface(v2, f2), np.full(3, 1e-3), np.array([0.3, 0.4, np.sqrt(0.75)]))
    assert d == pytest.approx(0.5, abs=0.05)  # midpoint of the gap is ~0.5 from both


def test_strict_and_default_agree_on_deep_pockets():
    b = _banana(2.0)
    strict = is_star_shaped(b, min_depth=0.0)[1]
    default = is_star_shaped(b)[1]
    assert default > 0.03 and strict >= default


@pytest.mark.parametrize("bend", [1.2, 2.0, 3.5])
@pytest.mark.parametrize("min_depth", [0.02, 0.1])
def test_batched_depths_give_the_ray_by_ray_verdicts(bend, min_depth):
    b = _banana(bend)
    from hpcfdem.bench.geometry import star_ray_by_ray

    ref = star_ray_by_ray(b, 2000, min_depth)  # one pocket_depth per multi-hit ray
    assert 0 < ref < 1  # some rays multi-hit, not all
    assert is_star_shaped(b, n_rays=2000, min_depth=min_depth)[1] == ref


def test_pocket_depths_equal_pocket_depth_per_ray():
    from hpcfdem.shapes.star import pocket_depth, pocket_depths

    b = _banana(2.0)
    c = np.array([0.0, 0.0, -0.3])
    dirs = fibonacci_directions(300)
    one = np.array([pocket_depth(b, c, d) for d in dirs])
    assert (one > 0).any() and np.isfinite(one).all()
    np.testing.assert_array_equal(pocket_depths(b, c, dirs), one)
    outside = pocket_depths(b, np.array([0.0, 0.0, 50.0]), np.array([[0.0, 0.0, 1.0]]))
    assert outside[0] == np.inf

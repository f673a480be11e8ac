"""Shape indices against closed forms: sphere, ellipsoid, cube, box, non-convex solids."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from hpcfdem.errors import MeshError
from hpcfdem.shapes.indices import (
    INDEX_KEYS,
    convex_hull_volume,
    principal_dimensions,
    shape_indices,
    sphericity,
)
from hpcfdem.shapes.surface import Surface

_spec = importlib.util.spec_from_file_location(
    "_shape_meshes", Path(__file__).with_name("_meshes.py")
)
M = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(M)


@pytest.fixture(scope="module")
def sphere_indices():
    v, f = M.icosphere(5, radius=0.5e-3)  # 20480 triangles, d = 1 mm
    return shape_indices(Surface(v, f))


def test_keys_in_print_order(sphere_indices):
    assert tuple(sphere_indices) == INDEX_KEYS


@pytest.mark.parametrize(
    "key",
    ["elongation", "flatness", "aspect_ratio", "sphericity", "convexity", "roundness"],
)
def test_sphere_dimensionless_indices_are_one(sphere_indices, key):
    # 20480-triangle icosphere: polygonal error ~1e-4 in V and A, so 1e-3 on every index
    assert sphere_indices[key] == pytest.approx(1.0, abs=1e-3)


def test_sphere_sizes(sphere_indices):
    r = 0.5e-3
    assert sphere_indices["volume_m3"] == pytest.approx(4 / 3 * np.pi * r**3, rel=2e-3)
    assert sphere_indices["area_m2"] == pytest.approx(4 * np.pi * r**2, rel=2e-3)
    assert sphere_indices["d_eq_m"] == pytest.approx(2 * r, rel=1e-3)
    for k in ("L", "I", "S"):
        assert sphere_indices[k] == pytest.approx(2 * r, rel=1e-3)
    assert sphere_indices["inscribed_radius_m"] == pytest.approx(r, rel=1e-3)


@pytest.mark.parametrize("abc", [(3.0, 2.0, 1.0), (2.0, 1.0, 1.0), (1.5, 1.5, 0.6)])
def test_ellipsoid_against_elliptic_integrals(abc):
    a, b, c = abc
    v, f = M.ellipsoid(a, b, c, level=5)
    ind = shape_indices(Surface(v, f))
    vol, area = M.ellipsoid_volume_area(a, b, c)
    # inscribed polyhedron: V and A converge as h² (h ~ edge/size ~ 0.02 at level 5)
    assert ind["volume_m3"] == pytest.approx(vol, rel=2e-3)
    assert ind["area_m2"] == pytest.approx(area, rel=2e-3)
    assert ind["sphericity"] == pytest.approx(sphericity(vol, area), rel=2e-3)
    assert (ind["L"], ind["I"], ind["S"]) == pytest.approx((2 * a, 2 * b, 2 * c), rel=1e-3)
    assert ind["elongation"] == pytest.approx(b / a, rel=1e-3)
    assert ind["flatness"] == pytest.approx(c / b, rel=1e-3)
    assert ind["aspect_ratio"] == pytest.approx(0.5 * (b / a + c / b), rel=1e-3)
    assert ind["convexity"] == pytest.approx(1.0, abs=1e-9)
    assert ind["inscribed_radius_m"] == pytest.approx(c, rel=1e-2)


def test_cube_sphericity_and_convexity():
    v, f = M.cube(2.0e-3, n=4)
    ind = shape_indices(Surface(v, f))
    assert ind["volume_m3"] == pytest.approx(8e-9, rel=1e-12)
    assert ind["area_m2"] == pytest.approx(24e-6, rel=1e-12)
    assert ind["sphericity"] == pytest.approx((np.pi / 6.0) ** (1 / 3), rel=1e-9)
    assert round(ind["sphericity"], 3) == 0.806
    assert ind["convexity"] == pytest.approx(1.0, rel=1e-12)
    assert ind["inscribed_radius_m"] == pytest.approx(1e-3, rel=1e-2)


def test_box_principal_dimensions_follow_the_sides():
    mask = np.ones((5, 3, 2), bool)
    v, f = M.voxel_surface(mask, 1.0)
    rot = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    (dl, di, ds), axes = principal_dimensions(v @ rot.T + 7.0, f)
    assert (dl, di, ds) == pytest.approx((5.0, 3.0, 2.0), rel=1e-9)
    assert abs(axes[0] @ rot[:, 0]) == pytest.approx(1.0, abs=1e-9)


def test_l_shape_convexity_against_known_hull():
    # 2x2x1 block minus one unit cube: V = 3, hull = 2x2x1 minus half a unit cube = 3.5
    mask = np.ones((2, 2, 1), bool)
    mask[1, 1, 0] = False
    v, f = M.voxel_surface(mask, 1.0)
    assert convex_hull_volume(v) == pytest.approx(3.5, rel=1e-12)
    ind = shape_indices(Surface(v, f))
    assert ind["volume_m3"] == pytest.approx(3.0, rel=1e-12)
    assert ind["convexity"] == pytest.approx(3.0 / 3.5, rel=1e-12)
    assert ind["inscribed_radius_m"] == pytest.approx(0.5, rel=1e-2)


def test_notched_cube_convexity():
    # 3³ cube without one corner unit cube: hull cuts the corner tetrahedron of volume 1/6
    mask = np.ones((3, 3, 3), bool)
    mask[2, 2, 2] = False
    v, f = M.voxel_surface(mask, 1.0)
    ind = shape_indices(Surface(v, f))
    assert ind["volume_m3"] == pytest.approx(26.0, rel=1e-12)
    assert ind["area_m2"] == pytest.approx(54.0, rel=1e-12)
    assert ind["convexity"] == pytest.approx(26.0 / (27.0 - 1.0 / 6.0), rel=1e-12)


def test_inverted_surface_is_an_error():
    v, f = M.icosphere(2)
    with pytest.raises(MeshError, match="not positive"):
        shape_indices(Surface(v, f[:, ::-1], name="g7"))


def test_without_roundness_gives_nan():
    v, f = M.icosphere(3)
    ind = shape_indices(Surface(v, f), with_roundness=False)
    assert np.isnan(ind["roundness"]) and np.isnan(ind["inscribed_radius_m"])
    assert ind["sphericity"] == pytest.approx(1.0, abs=1e-2)


def test_roundness_on_a_given_roundness_surface():
    """roundness and the inscribed radius come from ``roundness_surface``, the rest from
    the surface itself (the 1280-triangle comparison of the report)."""
    from hpcfdem.shapes.indices import ROUNDNESS_FACES, ROUNDNESS_LEVEL

    assert ROUNDNESS_FACES == 20 * 4**ROUNDNESS_LEVEL == 1280
    fine = Surface(*M.ellipsoid(3.0, 2.0, 1.0, level=5))
    coarse = Surface(*M.ellipsoid(3.0, 2.0, 1.0, level=3))
    ind = shape_indices(fine, roundness_surface=coarse)
    own_fine, own_coarse = shape_indices(fine), shape_indices(coarse)
    assert ind["roundness"] == own_coarse["roundness"] != own_fine["roundness"]
    assert ind["inscribed_radius_m"] == own_coarse["inscribed_radius_m"]
    assert ind["volume_m3"] == own_fine["volume_m3"] and ind["area_m2"] == own_fine["area_m2"]

"""The seeded jitter of a grain's interior nodes: positive tets, the same solid, the same
mesh for the same seed, the mesh itself at 0."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import prepare_mesh
from hpcfdem.meshing.perturb import MIN_VOLUME_RATIO, jitter_interior, shortest_incident_edge
from hpcfdem.meshing.tets import principal_axes, read_tet_mesh, tet_volumes


@pytest.fixture(scope="module")
def sphere(repo_root):
    return read_tet_mesh(repo_root / "data/bench/sphere_320.msh")


@pytest.mark.parametrize("fraction", [0.1, 0.3, 0.9])
def test_jitter_keeps_every_tet_positive_and_the_solid(sphere, fraction):
    j = jitter_interior(sphere, fraction, seed=7)
    v0, v1 = tet_volumes(sphere.points, sphere.tets), tet_volumes(j.points, j.tets)
    assert np.all(v1 >= MIN_VOLUME_RATIO * v0 * (1 - 1e-12))
    # the boundary stays, the interior moves within fraction × its shortest edge
    b = np.unique(sphere.boundary)
    np.testing.assert_array_equal(j.points[b], sphere.points[b])
    d = np.linalg.norm(j.points - sphere.points, axis=1)
    h = shortest_incident_edge(sphere.points, sphere.tets)
    assert np.all(d <= fraction * h * (1 + 1e-12))
    assert j.meta["jitter"]["moved_nodes"] > 0.5 * (len(sphere.points) - b.size)
    # the same region of space: volume, centroid and second moments of the solid
    assert abs(v1.sum() / v0.sum() - 1.0) < 1e-12
    c0, _, m0 = principal_axes(sphere.points, sphere.tets)
    c1, _, m1 = principal_axes(j.points, j.tets)
    np.testing.assert_allclose(c1, c0, atol=1e-12 * np.abs(sphere.points).max())
    np.testing.assert_allclose(m1, m0, rtol=1e-10)


def test_jitter_is_reproducible_by_seed_and_zero_is_the_mesh(sphere):
    a, b = jitter_interior(sphere, 0.2, 3), jitter_interior(sphere, 0.2, 3)
    np.testing.assert_array_equal(a.points, b.points)
    c = jitter_interior(sphere, 0.2, 4)
    assert np.abs(c.points - a.points).max() > 0
    assert jitter_interior(sphere, 0.0, 3) is sphere
    with pytest.raises(ValueError, match="jitter"):
        jitter_interior(sphere, 1.0, 3)


def test_a_sliver_is_backed_off_not_inverted():
    # a flat tet whose apex is its only interior node: the apex is wrapped in a shell of
    # boundary tets around a near-degenerate inner one, so any move may flip it
    from hpcfdem.meshing.tets import TetMesh, boundary_triangles

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1e-3], [0.3, 0.3, -1.0],
                    [0.3, 0.3, 1.0]], dtype=float)
    tets = np.array([[0, 1, 2, 3], [0, 2, 1, 4], [0, 1, 3, 5], [1, 2, 3, 5],
                     [2, 0, 3, 5]], dtype=np.int64)
    assert np.all(tet_volumes(pts, tets) > 0)
    m = TetMesh(pts, tets, boundary_triangles(tets))
    assert 3 not in np.unique(m.boundary)  # the apex is interior
    v0 = tet_volumes(pts, tets)
    halved = 0
    for seed in range(20):
        j = jitter_interior(m, 0.9, seed)
        assert np.all(tet_volumes(j.points, tets) >= MIN_VOLUME_RATIO * v0 * (1 - 1e-12))
        halved += j.meta["jitter"]["halved_nodes"]
    assert halved > 0  # the draws did flip the sliver, and the halving undid it


def test_the_scene_keys_reach_the_prepared_mesh(repo_root):
    path = repo_root / "data/bench/sphere_320.msh"
    plain = prepare_mesh(load_scene(None), path)
    again = prepare_mesh(load_scene(None, ["grain.jitter=0"]), path)
    np.testing.assert_array_equal(plain.points, again.points)
    j1 = prepare_mesh(load_scene(None, ["grain.jitter=0.1", "grain.seed=1"]), path)
    j1b = prepare_mesh(load_scene(None, ["grain.jitter=0.1", "grain.seed=1"]), path)
    np.testing.assert_array_equal(j1.points, j1b.points)
    assert j1.n_tets == plain.n_tets  # (the Morton order follows the moved centroids)
    assert 0 < np.abs(j1.points - plain.points).max() < 0.1 * 1e-3
    assert j1.meta["jitter"] == {**j1.meta["jitter"], "fraction": 0.1, "seed": 1}
    assert abs(j1.volume / plain.volume - 1.0) < 1e-12


def test_a_jitter_of_a_whole_edge_or_more_is_rejected_by_the_scene():
    from hpcfdem.errors import ConfigError

    with pytest.raises(ConfigError, match="jitter"):
        load_scene(None, ["grain.jitter=1.0"])

"""Node split, interface table, surface faces, adjacency and Morton ordering."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.meshing.cohesive import split_for_cohesion
from hpcfdem.meshing.ordering import morton_codes, morton_order, reorder_tets
from hpcfdem.meshing.tets import read_tet_mesh


@pytest.fixture(scope="module")
def sphere(repo_root):
    return read_tet_mesh(repo_root / "data/bench/sphere_320.msh")


def test_counts_follow_euler(sphere):
    c = split_for_cohesion(sphere)
    t = sphere.n_tets
    assert c.X.shape == (4 * t, 3)
    # 4t faces = 2 × internal + boundary
    assert 2 * c.n_interfaces + c.surface.shape[0] == 4 * t
    assert c.surface.shape[0] == sphere.boundary.shape[0]


def test_pairs_match_and_normals_point_from_a_to_b(sphere):
    c = split_for_cohesion(sphere)
    a, b = c.iface[:, :3], c.iface[:, 3:]
    assert np.array_equal(c.orig[a], c.orig[b])
    t = sphere.n_tets
    assert np.array_equal(a % t, np.repeat(c.iface_tets[:, :1], 3, 1))
    assert np.array_equal(b % t, np.repeat(c.iface_tets[:, 1:], 3, 1))
    xa = c.X[a]
    n = np.cross(xa[:, 1] - xa[:, 0], xa[:, 2] - xa[:, 0])
    cen = c.X[c.tets].mean(1)
    d = cen[c.iface_tets[:, 1]] - cen[c.iface_tets[:, 0]]
    assert np.all(np.einsum("ij,ij->i", n, d) > 0)


def test_adjacency_is_symmetric(sphere):
    c = split_for_cohesion(sphere)
    adj = c.adjacency
    for k in range(0, adj.shape[0], 17):
        for nb in adj[k][adj[k] >= 0]:
            assert k in adj[nb]
    assert (adj < 0).sum() == c.surface.shape[0]


def test_morton_codes_interleave_bits():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    codes = morton_codes(p, bits=1)
    assert codes.tolist() == [0, 1, 2, 4, 7]


def test_morton_order_improves_locality(sphere):
    perm = morton_order(sphere)
    assert np.array_equal(np.sort(perm), np.arange(sphere.n_tets))
    r = reorder_tets(sphere, perm)
    before = split_for_cohesion(sphere).iface_tets
    after = split_for_cohesion(r).iface_tets
    span = lambda it: np.median(np.abs(it[:, 1] - it[:, 0]))  # noqa: E731
    assert span(after) < span(before)


def test_conforming_topology_keeps_shared_nodes(sphere):
    from hpcfdem.meshing.cohesive import conforming_topology

    c = conforming_topology(sphere)
    assert c.X.shape == sphere.points.shape and not c.split
    assert c.n_interfaces == 0
    assert c.surface.shape[0] == sphere.boundary.shape[0]
    assert np.array_equal(np.sort(np.sort(c.surface, 1), 0),
                          np.sort(np.sort(sphere.boundary, 1), 0))

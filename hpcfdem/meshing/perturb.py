"""A seeded perturbation of a grain's tet mesh, to sample the fracture path.

Every interface sits on a mesh face, so the mesh is the crack path's lattice: one mesh
gives one path per loading, and the peak force of a brittle crush depends on it. Moving
the interior nodes by a random fraction of their shortest incident edge gives another
lattice of the same grain, and a set of seeds a sample of paths (``hpcfdem bench crush
--seeds``).

It keeps the solid: the boundary nodes do not move and every tet stays positively
oriented, so the solid is the same region of space (its volume, centroid and second
moments, which only depend on the region, are unchanged); only the subdivision of the
interior changes: the interface faces, the lumped masses and the tet shapes (the time
step falls with the smallest inscribed radius; docs/physics.md gives what it does to
the crush peak).

Public
------
jitter_interior(mesh, fraction, seed) -> TetMesh   interior nodes moved, tets positive
"""

from __future__ import annotations

import numpy as np

from .tets import TetMesh, tet_volumes

# a moved tet keeps at least this share of its volume; the displacement of the nodes of
# the tets below it is halved until none is (a sliver can flip under a tiny move)
MIN_VOLUME_RATIO = 0.25
_MAX_HALVINGS = 40  # 2⁻⁴⁰ of an edge is below round-off: the node is then left in place

_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], dtype=np.int64)


def shortest_incident_edge(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """h_i = min over the edges of the tets at node i of the edge length (n,) [m]
    (inf for a node in no tet). points (n, 3) [m], tets (t, 4)."""
    e = tets[:, _EDGES].reshape(-1, 2)
    length = np.linalg.norm(points[e[:, 1]] - points[e[:, 0]], axis=1)
    h = np.full(points.shape[0], np.inf)
    np.minimum.at(h, e[:, 0], length)
    np.minimum.at(h, e[:, 1], length)
    return h


def jitter_interior(mesh: TetMesh, fraction: float, seed: int = 0) -> TetMesh:
    """Move every interior node of ``mesh`` to a random point of the ball of radius
    ``fraction`` × h_i around it (h_i: its shortest incident edge, uniform in the ball).

        x_i' = x_i + fraction · h_i · r_i^(1/3) · e_i,   e_i uniform on the unit sphere,
        r_i uniform in [0, 1), from numpy.random.default_rng(seed), for every node i
        not on a boundary triangle (boundary nodes: x_i' = x_i)

    then, while a tet has V' < MIN_VOLUME_RATIO · V, the displacement of its four nodes is
    halved (deterministic, so the seed alone fixes the mesh). Returns a new TetMesh with
    the same tets and boundary, the meta extended by ``jitter`` (fraction, seed, moved
    nodes, halved nodes); ``fraction`` = 0 returns ``mesh`` itself.

    Parameters
    ----------
    mesh : TetMesh [m], positively oriented tets
    fraction : 0 ≤ fraction < 1, the radius of the move in shortest incident edges
    seed : the generator's seed (the same seed and mesh give the same perturbed mesh)
    """
    if not (0.0 <= fraction < 1.0):
        raise ValueError(f"jitter fraction {fraction}: need 0 ≤ fraction < 1")
    if fraction == 0.0:
        return mesh
    p = mesh.points
    n = p.shape[0]
    rng = np.random.default_rng(seed)
    e = rng.normal(size=(n, 3))
    e /= np.linalg.norm(e, axis=1)[:, None]
    r = rng.random(n) ** (1.0 / 3.0)
    h = shortest_incident_edge(p, mesh.tets)
    interior = np.ones(n, dtype=bool)
    interior[np.unique(mesh.boundary)] = False
    interior &= np.isfinite(h)
    u = np.where(interior[:, None], (fraction * h * r)[:, None] * e, 0.0)
    v0 = tet_volumes(p, mesh.tets)
    halved = np.zeros(n, dtype=bool)
    for _ in range(_MAX_HALVINGS):
        bad = tet_volumes(p + u, mesh.tets) < MIN_VOLUME_RATIO * v0
        if not bad.any():
            break
        nodes = np.unique(mesh.tets[bad])
        u[nodes] *= 0.5
        halved[nodes] = True
    else:  # left after every halving: those nodes stay where they were
        u[np.unique(mesh.tets[tet_volumes(p + u, mesh.tets) < MIN_VOLUME_RATIO * v0])] = 0.0
    meta = dict(mesh.meta)
    meta["jitter"] = {"fraction": float(fraction), "seed": int(seed),
                      "moved_nodes": int(np.count_nonzero(np.any(u != 0.0, axis=1))),
                      "halved_nodes": int(np.count_nonzero(halved & interior))}
    return TetMesh(np.ascontiguousarray(p + u), mesh.tets, mesh.boundary, mesh.name,
                   mesh.source, meta)

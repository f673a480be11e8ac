"""Cohesive topology: split nodes so every tet owns its 4 nodes, one 6-node interface per
internal face (like Abaqus COH3D6), the surface faces and the tet adjacency.

Index sketch (after the split, node ``j·t + k`` is local vertex ``j`` of tet ``k``, t the
number of tets: *vertex-major*, so that the positions of vertex j of consecutive tets are
consecutive in memory and the tet kernel vectorises over tets)::

    tet A (nodes A, t+A, 2t+A, 3t+A)   tet B (nodes B, t+B, 2t+B, 3t+B)
         a2                             b2
        /  \\      interface i:         /  \\
      a0 -- a1    iface[i] = [a0, a1, a2, b0, b1, b2]      orig(a_k) == orig(b_k)
                  (a0, a1, a2) counter-clockwise seen from B: normal A → B

Public
------
CohesiveTopology          the split mesh (dataclass of flat arrays)
split_for_cohesion(mesh)  TetMesh → CohesiveTopology (split nodes, interfaces)
split_node(tet, vertex, n_tets) / node_tet(node, n_tets) / node_vertex(node, n_tets)
                          the split numbering and its inverse
conforming_topology(mesh) TetMesh → CohesiveTopology with shared nodes and no interfaces
                          (an elastic-only scene)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tets import TET_FACES, TetMesh


def split_node(tet, vertex, n_tets: int):
    """Split-node id of local vertex ``vertex`` (0..3) of tet ``tet``: vertex·t + tet."""
    return np.asarray(vertex) * n_tets + np.asarray(tet)


def node_tet(node, n_tets: int):
    """The tet owning split node ``node`` (int or array): node mod t."""
    return np.asarray(node) % n_tets


def node_vertex(node, n_tets: int):
    """The local vertex (0..3) of split node ``node``: node div t."""
    return np.asarray(node) // n_tets


def split_tets(n_tets: int) -> np.ndarray:
    """(t, 4) int64 node ids of the split tets: tets[k, j] = j·t + k."""
    return (np.arange(4, dtype=np.int64)[None, :] * n_tets
            + np.arange(n_tets, dtype=np.int64)[:, None])


@dataclass(frozen=True)
class CohesiveTopology:
    """Flat arrays of a tet mesh with split nodes.

    Attributes
    ----------
    X : (n, 3) float64 reference coordinates [m]; split: n = 4t and node j·t + k is
        vertex j of tet k
    tets : (t, 4) int64 node ids of each tet (split: tets[k, j] = j·t + k)
    orig : (n,) int64 original (shared) node id of each node
    split : True if every tet owns its nodes
    iface : (i, 6) int64 split-node ids [a0, a1, a2, b0, b1, b2], pairs in matching order,
        (a0, a1, a2) oriented with the normal pointing from tet A into tet B
    iface_tets : (i, 2) int64 the tets (A, B) of each interface
    surface : (b, 3) int64 split-node ids of the boundary faces, outward
    surface_tet : (b,) int64 the tet owning each boundary face
    adjacency : (t, 4) int64 neighbour tet across the face opposite local vertex j, -1 on
        the boundary
    """

    X: np.ndarray
    tets: np.ndarray
    orig: np.ndarray
    split: bool
    iface: np.ndarray
    iface_tets: np.ndarray
    surface: np.ndarray
    surface_tet: np.ndarray
    adjacency: np.ndarray

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])

    @property
    def n_interfaces(self) -> int:
        return int(self.iface.shape[0])

    @property
    def surface_nodes(self) -> np.ndarray:
        """Split-node ids on the boundary (sorted, unique)."""
        return np.unique(self.surface)


def _faces_and_pairs(tets: np.ndarray, where: str):
    """All 4t local faces and the pairs of local faces that coincide."""
    t = tets.shape[0]
    fglob = tets[:, TET_FACES].reshape(-1, 3)
    ftet = np.repeat(np.arange(t), 4)
    fj = np.tile(np.arange(4), t)
    key = np.sort(fglob, axis=1)
    order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
    ks = key[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    if np.any(same[1:] & same[:-1]):
        from ..errors import MeshError

        raise MeshError(f"{where}: a face is shared by more than two tets")
    first = order[:-1][same]
    second = order[1:][same]
    paired = np.zeros(4 * t, dtype=bool)
    paired[first] = True
    paired[second] = True
    return fglob, ftet, fj, first, second, paired


def conforming_topology(mesh: TetMesh) -> CohesiveTopology:
    """The mesh as it is (shared nodes, no interfaces): the topology of an elastic scene."""
    tets = np.asarray(mesh.tets, np.int64)
    fglob, ftet, fj, first, second, paired = _faces_and_pairs(tets, mesh.source or mesh.name)
    adjacency = np.full((tets.shape[0], 4), -1, dtype=np.int64)
    adjacency[ftet[first], fj[first]] = ftet[second]
    adjacency[ftet[second], fj[second]] = ftet[first]
    surf_idx = np.flatnonzero(~paired)
    return CohesiveTopology(
        X=np.ascontiguousarray(mesh.points, np.float64), tets=tets.copy(),
        orig=np.arange(mesh.points.shape[0]), split=False,
        iface=np.zeros((0, 6), np.int64), iface_tets=np.zeros((0, 2), np.int64),
        surface=np.ascontiguousarray(fglob[surf_idx]), surface_tet=ftet[surf_idx].copy(),
        adjacency=adjacency,
    )


def split_for_cohesion(mesh: TetMesh) -> CohesiveTopology:
    """Split the shared nodes of ``mesh`` and build the interface table.

    Every internal face (used by two tets) becomes one interface; every face used by one
    tet is a surface face. Tets must be positively oriented (TetMesh guarantees it).
    Interfaces are sorted by (min tet, max tet) so that tet ordering (e.g. Morton) carries
    over to the interface loop.
    """
    tets = np.asarray(mesh.tets, np.int64)
    t = tets.shape[0]
    X = np.ascontiguousarray(mesh.points[tets.T].reshape(-1, 3))  # vertex-major
    orig = tets.T.reshape(-1).copy()
    # all 4t local faces: (tet, local face j) with global node ids, outward orientation
    loc = TET_FACES  # (4, 3) local vertex ids
    fglob, ftet, fj, first, second, paired = _faces_and_pairs(tets, mesh.source or mesh.name)
    # orient each pair so A is the lower tet index
    swap = ftet[first] > ftet[second]
    fa = np.where(swap, second, first)
    fb = np.where(swap, first, second)
    ta, tb = ftet[fa], ftet[fb]
    ga = fglob[fa]  # (i, 3) global ids, outward of A = pointing into B
    # split ids on A
    a_loc = loc[fj[fa]]  # (i, 3) local vertex ids in A
    a_ids = split_node(ta[:, None], a_loc, t)
    # on B, find the local vertex holding each global id of ga
    tb_nodes = tets[tb]  # (i, 4)
    match = tb_nodes[:, None, :] == ga[:, :, None]  # (i, 3, 4)
    b_loc = np.argmax(match, axis=2)
    b_ids = split_node(tb[:, None], b_loc, t)
    iface = np.concatenate([a_ids, b_ids], axis=1)
    srt = np.lexsort((tb, ta))
    iface = np.ascontiguousarray(iface[srt])
    iface_tets = np.ascontiguousarray(np.stack([ta, tb], axis=1)[srt])
    adjacency = np.full((t, 4), -1, dtype=np.int64)
    adjacency[ta, fj[fa]] = tb
    adjacency[tb, fj[fb]] = ta
    surf_idx = np.flatnonzero(~paired)
    surface = split_node(ftet[surf_idx][:, None], loc[fj[surf_idx]], t)
    return CohesiveTopology(
        X=X,
        tets=split_tets(t),
        orig=orig,
        split=True,
        iface=iface,
        iface_tets=iface_tets,
        surface=np.ascontiguousarray(surface),
        surface_tet=ftet[surf_idx].copy(),
        adjacency=adjacency,
    )

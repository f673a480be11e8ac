"""Who computes what, and who sends what, when one grain's tets are split over ranks.

Split nodes (node ``j·t + k`` is vertex ``j`` of tet ``k``) make the bookkeeping local: a rank
owns its tets and their nodes, and only interfaces couple ranks. For every interface a rank
*needs* (one of its two tets is local) the plan says whether it is

    interior      both tets here: computed here
    halo-compute  one tet remote, this rank owns it: needs the remote side's 3 nodes
                  (ghosts: positions, velocities) and sends the interface force back
    halo-receive  one tet remote, the neighbour owns it: sends its own 3 face nodes and
                  receives the interface force

Halo ownership alternates with the global interface id (even → side A's rank, odd → side
B's), which splits halo work evenly between the two sides of a partition boundary.

Forces are kept per interface, ``F[slot, k, :3]`` acting on side A's node k (side B gets
−F) with the entry's category in ``F[slot, k, 3]``, and each node *gathers* its interface
forces category by category in ascending global interface order. That order is the same
on any number of ranks and is the serial step's, so the parallel sum equals the serial one
bit for bit: a halo-receive interface's force arrives as the same doubles its owner
computed.

    rank 0                      rank 1
    owned nodes | ghosts        owned nodes | ghosts
    [0 ... n0)  [n0 ... )       [0 ... n1)  [n1 ... )
        send_nodes[1] ────────────────► ghosts from 0   (positions, velocities)
        F of halo-compute[1] ─────────► halo-receive from 0   (interface forces)

Public
------
HaloPlan                      the arrays of one rank's plan (dataclass)
build_plan(part, rank, iface, iface_tets, n_tets)   the plan of ``rank``
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HaloPlan:
    """One rank's share of a partitioned cohesive mesh (ids int64, but the slot lists that
    the interface kernels walk, uint32).

    tets : (t_l,) global ids of the local tets, ascending
    nodes : (n_l + g,) global split-node ids of the local numbering: the 4·t_l owned nodes
        (local j·t_l + p is vertex j of local tet p),
        then the ghosts grouped by neighbour (ascending rank, then ascending global id)
    n_owned : number of owned nodes (4·t_l)
    need : (q,) global ids of every interface touching a local tet, ascending; its position
        is the interface's *slot* in the per-interface force buffer F (q, 3, 3)
    interior_slots, halo_slots : (ci,), (ch,) uint32 slots of interior and halo-compute
        interfaces
    iface_local : (q, 6) local node ids of each needed interface, −1 where not local
    neighbours : (p,) neighbour ranks, ascending
    ghost_ranges : (p + 1,) ghost k of neighbour p is local node n_owned + ghost_ranges[p] + k
    send_nodes : list of (s_p,) local owned node ids whose x, v neighbour p needs (in the
        order of its ghosts from us)
    send_force_slots : list of (h_p,) halo-compute slots whose F goes to neighbour p
    recv_force_slots : list of (r_p,) halo-receive slots whose F comes from neighbour p
    gather_ptr, gather_slot, gather_k, gather_sign : CSR over owned nodes: node n adds
        sign·F[slot, k] for its entries, in ascending global interface id
    """

    tets: np.ndarray
    nodes: np.ndarray
    n_owned: int
    need: np.ndarray
    interior_slots: np.ndarray
    halo_slots: np.ndarray
    iface_local: np.ndarray
    neighbours: np.ndarray
    ghost_ranges: np.ndarray
    send_nodes: list
    send_force_slots: list
    recv_force_slots: list
    gather_ptr: np.ndarray
    gather_slot: np.ndarray
    gather_k: np.ndarray
    gather_sign: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def compute_slots(self) -> np.ndarray:
        """Slots computed on this rank: interior then halo-compute."""
        return np.concatenate([self.interior_slots, self.halo_slots])


def halo_owner(iface_tets: np.ndarray, part: np.ndarray) -> np.ndarray:
    """Rank that computes each interface: its tets' rank, or alternating A/B by id parity."""
    pa = part[iface_tets[:, 0]]
    pb = part[iface_tets[:, 1]]
    ids = np.arange(iface_tets.shape[0])
    return np.where((pa == pb) | (ids % 2 == 0), pa, pb).astype(np.int64)


def build_plan(
    part: np.ndarray, rank: int, iface: np.ndarray, iface_tets: np.ndarray, n_tets: int
) -> HaloPlan:
    """Build the halo plan of ``rank`` from a tet partition.

    Parameters
    ----------
    part : (t,) rank of every tet (from :func:`hpcfdem.parallel.partition.partition_tets`)
    rank : this rank
    iface : (i, 6) split-node ids [a0, a1, a2, b0, b1, b2] of every interface
    iface_tets : (i, 2) tets (A, B) of every interface
    n_tets : total number of tets
    """
    part = np.asarray(part, dtype=np.int64)
    iface = np.asarray(iface, dtype=np.int64)
    iface_tets = np.asarray(iface_tets, dtype=np.int64)
    tets = np.flatnonzero(part == rank).astype(np.int64)
    # owned split nodes in local order j·t_l + p (vertex-major, as the serial numbering)
    owned = (np.arange(4, dtype=np.int64)[:, None] * n_tets + tets[None, :]).ravel()
    n_owned = owned.shape[0]
    pa, pb = part[iface_tets[:, 0]], part[iface_tets[:, 1]]
    owner = halo_owner(iface_tets, part)
    need = np.flatnonzero((pa == rank) | (pb == rank)).astype(np.int64)
    n_a, n_b, own = pa[need], pb[need], owner[need]
    slots = np.arange(need.shape[0], dtype=np.int64)
    interior = (n_a == rank) & (n_b == rank)
    halo_compute = ~interior & (own == rank)
    halo_receive = ~interior & (own != rank)
    other = np.where(n_a == rank, n_b, n_a)  # the neighbour rank of a halo interface

    # ghosts: remote side's nodes of halo-compute interfaces
    remote_side_nodes = np.where((n_a == rank)[:, None], iface[need, 3:], iface[need, :3])
    neighbours = np.unique(other[~interior]).astype(np.int64)
    ghosts, ranges = [], [0]
    for p in neighbours:
        g = np.unique(remote_side_nodes[halo_compute & (other == p)].ravel())
        ghosts.append(g)
        ranges.append(ranges[-1] + g.shape[0])
    ghost_nodes = np.concatenate(ghosts) if ghosts else np.zeros(0, np.int64)
    nodes = np.concatenate([owned, ghost_nodes]).astype(np.int64)

    # global node → local index (owned nodes are j·t_l + position; ghosts by search)
    tet_pos = np.full(n_tets, -1, dtype=np.int64)
    tet_pos[tets] = np.arange(tets.shape[0])

    t_l = tets.shape[0]

    def local_of(gnodes: np.ndarray) -> np.ndarray:
        p = tet_pos[gnodes % n_tets]
        return np.where(p >= 0, (gnodes // n_tets) * t_l + p, -1)

    iface_local = np.full((need.shape[0], 6), -1, dtype=np.int64)
    mine_side = np.where((n_a == rank)[:, None], iface[need, :3], iface[need, 3:])
    for col in range(6):
        iface_local[:, col] = local_of(iface[need, col])
    # ghosts of halo-compute rows (ghost_nodes is sorted within each neighbour's block)
    for p_idx, p in enumerate(neighbours):
        block = ghost_nodes[ranges[p_idx] : ranges[p_idx + 1]]
        rows = np.flatnonzero(halo_compute & (other == p))
        for col in range(6):
            g = iface[need[rows], col]
            miss = iface_local[rows, col] < 0
            pos = np.searchsorted(block, g[miss])
            iface_local[rows[miss], col] = n_owned + ranges[p_idx] + pos

    # what each neighbour needs from us: our side's nodes of the interfaces *it* computes
    send_nodes, send_force, recv_force = [], [], []
    for p in neighbours:
        sel = halo_receive & (other == p)
        g = np.unique(mine_side[sel].ravel())
        send_nodes.append(local_of(g))
        send_force.append(slots[halo_compute & (other == p)])
        recv_force.append(slots[sel])

    # gather CSR over owned nodes, entries in ascending global interface id (= slot order)
    node_l = iface_local[:, :3].ravel(), iface_local[:, 3:].ravel()
    ks = np.tile(np.arange(3), need.shape[0])
    sl = np.repeat(slots, 3)
    ent_node = np.concatenate([node_l[0], node_l[1]])
    ent_slot = np.concatenate([sl, sl])
    ent_k = np.concatenate([ks, ks])
    ent_sign = np.concatenate([np.ones_like(ks), -np.ones_like(ks)]).astype(np.float64)
    keep = (ent_node >= 0) & (ent_node < n_owned)
    ent_node, ent_slot, ent_k, ent_sign = (a[keep] for a in (ent_node, ent_slot, ent_k, ent_sign))
    order = np.lexsort((ent_slot, ent_node))
    ent_node, ent_slot, ent_k, ent_sign = (a[order] for a in (ent_node, ent_slot, ent_k, ent_sign))
    ptr = np.zeros(n_owned + 1, dtype=np.int64)
    np.cumsum(np.bincount(ent_node, minlength=n_owned), out=ptr[1:])

    return HaloPlan(
        tets=tets,
        nodes=nodes,
        n_owned=int(n_owned),
        need=need,
        interior_slots=slots[interior].astype(np.uint32),  # unsigned: the kernels' indices
        halo_slots=slots[halo_compute].astype(np.uint32),
        iface_local=iface_local,
        neighbours=neighbours,
        ghost_ranges=np.asarray(ranges, dtype=np.int64),
        send_nodes=send_nodes,
        send_force_slots=send_force,
        recv_force_slots=recv_force,
        gather_ptr=ptr,
        gather_slot=ent_slot.astype(np.int64),
        gather_k=ent_k.astype(np.int64),
        gather_sign=ent_sign,
    )

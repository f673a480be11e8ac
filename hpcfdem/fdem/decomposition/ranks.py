"""One grain split over the ranks of a communicator: what the step does between its phases.

:class:`RankDecomposition` is what a :class:`~hpcfdem.fdem.solver.Stepper` holds to run on
one rank's :class:`~hpcfdem.fdem.decomposition.domain.LocalDomain`: the halo messages, the
delivery of the forces of partition-boundary nodes, the reductions, ownership, fragment
labels by propagation and the replicated contact surface. The physics stays in the
Stepper; every message goes through :mod:`hpcfdem.parallel.collectives`.

Delivery: the cohesive phase runs on *slots* (the interfaces touching a local tet, in
ascending global id). Nodes whose interfaces are all interior take their forces straight
into f (the serial scatter order); the others keep one row of F per slot with the
category of each entry (:mod:`hpcfdem.fdem.kernels_slots`), so halo forces travel as the
doubles their owner computed and every node adds its entries category by category in
global interface order, the serial order. Positions, velocities, damage and fragments are
therefore bit-identical on any number of ranks and to the serial solver; the reduced sums
(platen forces, energies) differ from the 1-rank sums only by the order of the final
per-rank addition.

The step's messages (the Stepper calls them in this order)::

    post_receives       persistent receives: ghost positions and returned halo forces
    send_positions      pack x of the nodes each neighbour needs, start the sends (24 B/node)
    (interior forces)   tets + interior slots, messages in flight                 ← overlap
    wait_positions      unpack the neighbours' x into the ghost rows
    (halo interfaces)   the halo-compute slots (ghost rows are plain rows of x)
    send_halo_forces    pack F of the halo-compute slots, start the sends
    gather_early        f[n] += Σ sign·F for boundary nodes that wait for nothing  ← overlap
    wait_halo_forces    unpack F of the halo-receive slots
    gather_late         the remaining boundary nodes (global interface order)
    reduce_step         Allreduce SUM of (F_bot, F_top, newly failed pairs): 24 bytes

Global quantities
-----------------
* stable dt: each rank bounds ω² on its owned nodes (the serial rule, bit for bit), the
  step is the MIN over ranks (:func:`parallel_stable_time_step`).
* damage: an interface is computed by exactly one rank (its owner in the plan).
* energies: rank-local sums, SUM-reduced at record steps only (:meth:`sum_ledger`); the
  platen work is computed on every rank from the reduced F_top.
* fragment labels: label propagation (:meth:`fragment_roots`): local union-find, then
  min-label rounds over unfailed halo interfaces; the labels equal the serial
  union-find's roots (smallest tet id of the fragment).
* fragment contact: *replicated*. At each broad-phase rebuild the ranks allgather the ids
  of their fully failed interfaces, the fragment labels of the contact faces' tets and x, v
  of every contact node; every rank builds the same candidate list on these compact
  arrays. Between rebuilds only the nodes of candidate pairs travel. Each rank computes
  every contact force and keeps those on its owned nodes. Cost per step ∝ the active
  contact set, not ∝ 1/ranks: right for one grain up to a few 10⁵ tets
  (docs/scaling.md).

Public
------
decompose(comm, scene, tm, method) -> (LocalDomain, partition stats)   collective set-up
parallel_stable_time_step(comm, dom, material, damping_ratio, safety, user_dt, contact_k)
RankDecomposition(comm, dom, stats=None)
"""

from __future__ import annotations

import numpy as np

from ...errors import ConfigError, SimulationError
from ...parallel import collectives as coll
from ...parallel.partition import DEFAULT_PARTITION, partition_tets
from ..energy import FIELDS, EnergyLedger
from ..fragments import fragment_labels
from ..inertia import Clusters
from ..kernels_slots import (
    add_mapped,
    compact_gather,
    gather_forces_by_category,
    pack_rows,
    pack_slots,
    unpack_rows,
    unpack_slots,
    zero_rows,
)
from ..timestep import TimeStepInfo, highest_omega_sq
from .domain import LocalDomain, build_domain, direct_scatter_mask, nodal_omega_sq

TAG_GHOST = 71
TAG_FORCE = 72
TAG_FAILED = TAG_FORCE + 10
TAG_LABEL = TAG_FORCE + 11
TAG_COPIES = TAG_FORCE + 12
# ledger fields summed over ranks (platen work is identical on every rank; contact
# energies are computed redundantly on every rank and counted on rank 0 only)
_SUMMED = ("kinetic", "strain", "interface_elastic", "platen_penalty", "contact_penalty",
           "fracture", "damping", "friction")
# what the summary reports per phase: the step's fine phases summed into these names
RANK_PHASES = {"interior": ("tets", "interfaces"), "halo_wait": ("halo_wait",),
               "halo_compute": ("halo_compute",), "gather": ("gather",),
               "platens": ("platens",), "reduce": ("reduce",), "contact": ("contact",),
               "integrate": ("integrate",)}


def decompose(comm, scene, tm, method: str = DEFAULT_PARTITION):
    """Collective: the grain ``tm`` (a normalised TetMesh, the same on every rank) split
    for cohesion, partitioned on rank 0 and broadcast, and this rank's share.

    Returns (LocalDomain, partition stats: edge_cut, imbalance, work per rank, method).
    Every rank builds the global State once and keeps its rows (replicated O(t) set-up).
    """
    from ...meshing.cohesive import split_for_cohesion
    from ..inertia import scale_pair_modes
    from ..state import build_state

    rank = comm.Get_rank()
    topo = split_for_cohesion(tm)
    gstate = build_state(topo, scene.material, scene.cohesive, scene.platens)
    scale_pair_modes(gstate, scene)
    if rank == 0:
        centroids = gstate.X[gstate.tets].mean(axis=1)
        part, stats = partition_tets(gstate.n_tets, gstate.iface_tets, comm.Get_size(),
                                     centroids=centroids, method=method)
    else:
        part, stats = None, None
    part, stats = comm.bcast((part, stats), root=0)
    return build_domain(gstate, topo, part, rank), stats


def parallel_stable_time_step(comm, dom: LocalDomain, material, damping_ratio: float,
                              safety: float, user_dt: float = 0.0,
                              contact_k: float = 0.0) -> TimeStepInfo:
    """The serial stable step (:func:`hpcfdem.fdem.timestep.stable_time_step`), reduced MIN.

    Every rank bounds ω² on its owned nodes (:func:`~.domain.nodal_omega_sq`) and proposes
    dt_r = 2/ω_r (√(1+ξ²) − ξ); the step is min_r dt_r (one allgather of a few doubles per
    rank, once). Equal to the 1-rank step bit for bit.
    """
    w = nodal_omega_sq(dom, material, contact_k)
    beta = dom.state.beta[: dom.n_owned]
    w_s = w["interfaces"] / (1.0 + beta)
    scaled_here = bool(np.any(beta > 0.0))
    rest = w["tets"] + w["platen contact"] + w["fragment contact"]
    if rest.size:
        tot_here, parts_here = highest_omega_sq(w["tets"], w["interfaces"],
                                                w["platen contact"], w["fragment contact"],
                                                beta)
        i = int(np.argmax(rest))
        mine = (tot_here, parts_here, float(w["tets"].max()), float(w["interfaces"].max()),
                float(w["platen contact"].max()), scaled_here,
                (float(rest[i]), {k: float(a[i]) for k, a in w.items()}), float(w_s.max()))
    else:
        zero = {k: 0.0 for k in w}
        mine = (0.0, zero, 0.0, 0.0, 0.0, False, (0.0, zero), 0.0)
    allv = comm.allgather(mine)
    xi = damping_ratio
    shrink = np.sqrt(1.0 + xi * xi) - xi
    if any(a[5] for a in allv):
        # mass-scaled pair modes: max over ranks of the rest plus that of the scaled
        # interface term (timestep.highest_omega_sq), the serial bound
        best = max(range(len(allv)), key=lambda r: (allv[r][6][0], -r))
        parts = dict(allv[best][6][1])
        parts["interfaces"] = max(a[7] for a in allv)
        tot = float(sum(parts.values()))
    else:

        def dt_of(t):  # the rank's own stable step (∞ for an empty rank)
            return 2.0 / np.sqrt(t[0]) * shrink if t[0] > 0 else np.inf

        best = min(range(len(allv)), key=lambda r: (dt_of(allv[r]), r))
        tot, parts = allv[best][0], allv[best][1]
    omega = float(np.sqrt(tot))
    if not np.isfinite(omega) or omega <= 0:
        raise SimulationError(f"time step: bad highest frequency {omega}")
    constraint = max(parts, key=parts.get)
    dt_stable = 2.0 / omega * shrink
    dt = safety * dt_stable
    if 0.0 < user_dt < dt:
        dt = user_dt
        constraint = "user"
    w_tet = max(a[2] for a in allv)
    w_if = max(a[3] for a in allv)
    w_pl = max(a[4] for a in allv)
    comp = {
        "dt_tets_s": float(2.0 / np.sqrt(w_tet)),
        "dt_interfaces_s": float(2.0 / np.sqrt(w_if)) if dom.n_interfaces else None,
        "dt_platens_s": float(2.0 / np.sqrt(w_pl)) if w_pl > 0 else None,
        "share_at_critical_node": {k: float(v / tot) for k, v in parts.items()},
        "reduced_over_ranks": len(allv),
        **dom.scaling,
    }
    return TimeStepInfo(float(dt), float(dt_stable), constraint, omega, comp)


class RankDecomposition:
    """One rank's share of a grain and everything that differs from a serial run.

    comm : the communicator the grain is split over; dom : this rank's LocalDomain;
    stats : the partition's statistics (reported in the summary).
    Attributes the Stepper reads: nranks, rank, is_root, h_median, height, volume,
    n_tets / n_interfaces / n_nodes (global), interior / halo / computed (ascending slot
    lists: the interior slots, the halo-compute slots, both),
    the global topology (surface_global, iface_global, ...), phases,
    halo_bytes_per_step, contact_bytes (sent in contact exchanges, cumulative).
    """

    phases = RANK_PHASES

    def __init__(self, comm, dom: LocalDomain, stats: dict | None = None):
        self.comm = comm
        self.dom = dom
        self.plan = pl = dom.plan
        self.state = dom.state
        self.stats = stats
        self.rank = comm.Get_rank()
        self.nranks = comm.Get_size()
        self.is_root = self.rank == 0
        self.h_median = dom.h_median
        self.height = dom.height
        self.volume = float(dom.vol_global.sum())
        self.n_tets, self.n_interfaces, self.n_nodes = (dom.n_tets, dom.n_interfaces,
                                                        dom.n_nodes)
        self.n_owned_nodes = dom.n_owned
        for name in ("surface_global", "surface_tet_global", "iface_global",
                     "iface_tets_global", "orig_global", "X_global", "vol_global"):
            setattr(self, name, getattr(dom, name))
        self.interior = pl.interior_slots
        self.halo = pl.halo_slots
        self.computed = pl.compute_slots
        self.contact_bytes = 0
        self._red = np.zeros(3)
        self._red_out = np.zeros(3)
        self._split_gather()
        self._setup_halo()

    # ---- set-up ---------------------------------------------------------------------
    def validate(self, scene) -> None:
        """ConfigError for what a decomposed run does not support."""
        if scene.damping.relative_ratio > 0:
            raise ConfigError("damping.relative_ratio > 0 runs on one rank only (its "
                              "fragment sums are not reduced over ranks); set it to 0 or "
                              "run the grain serially")

    def stable_time_step(self, material, damping_ratio, safety, user_dt, contact_k):
        """The MIN over ranks of the serial rule on owned nodes."""
        return parallel_stable_time_step(self.comm, self.dom, material, damping_ratio,
                                         safety, user_dt, contact_k)

    def initial_energy(self, lam: float, mu: float) -> float:
        """0: the run starts from the built state at rest (a sum of rank-local E_0 would
        count halo interfaces twice)."""
        return 0.0

    def delivery(self) -> tuple:
        """(frow, F, direct): forces of the boundary slots go to their rows of F."""
        return self._frow, self._F, self._direct

    def _split_gather(self) -> None:
        """Direct-scatter flags, the rows of F, and the gathered nodes split by whether
        they wait for a received force (the others are gathered while the forces travel),
        each list with its own compact entries (:func:`compact_gather`)."""
        pl = self.plan
        self._direct, gathered = direct_scatter_mask(pl)
        recv = np.zeros(self.state.n_interfaces, bool)
        for r in pl.recv_force_slots:
            recv[r] = True
        # a row of F for every slot with a node that is not direct (the boundary slots)
        # and every halo-receive slot; the other slots scatter straight into f (frow = −1)
        has_row = ~self._direct.all(axis=1) | recv
        self._frow = np.full(self.state.n_interfaces, -1, np.int32)
        self._frow[has_row] = np.arange(int(has_row.sum()), dtype=np.int32)
        # per-row forces and, in column 3, the category of the entry (split phase)
        self._F = np.zeros((max(int(has_row.sum()), 1), 3, 4))
        ent_node = np.repeat(np.arange(pl.n_owned), np.diff(pl.gather_ptr))
        waits = np.zeros(pl.n_owned, bool)
        waits[ent_node[recv[pl.gather_slot]]] = True
        self._gather_lists = [
            (nodes,) + compact_gather(pl.gather_ptr, pl.gather_slot, pl.gather_k,
                                      pl.gather_sign, self._frow, nodes)
            for nodes in (gathered[~waits[gathered]], gathered[waits[gathered]])]

    def _setup_halo(self) -> None:
        """Buffers and persistent requests of the ghost and halo-force messages."""
        pl = self.plan
        self._msg = msg = coll.PersistentMessages(self.comm)
        self._ghost_rows, self._gx_recv, self._gx_send = [], [], []
        self._f_recv, self._f_send = [], []
        for pi, q in enumerate(pl.neighbours.tolist()):
            g0, g1 = pl.ghost_ranges[pi], pl.ghost_ranges[pi + 1]
            self._ghost_rows.append(np.arange(pl.n_owned + g0, pl.n_owned + g1, dtype=np.int64))
            gr = np.zeros((g1 - g0, 3))
            gs = np.zeros((pl.send_nodes[pi].shape[0], 3))
            fr = np.zeros((pl.recv_force_slots[pi].shape[0], 3, 4))  # recv_force_slots order
            fs = np.zeros((pl.send_force_slots[pi].shape[0], 3, 4))
            self._gx_recv.append(gr)
            self._gx_send.append(gs)
            self._f_recv.append(fr)
            self._f_send.append(fs)
            msg.recv("recv", gr, q, TAG_GHOST)
            msg.recv("recv", fr, q, TAG_FORCE)
            msg.send("send_x", gs, q, TAG_GHOST)
            msg.send("send_f", fs, q, TAG_FORCE)
        self._ghost_waits = msg.groups.get("recv", [])[0::2]
        self._force_waits = msg.groups.get("recv", [])[1::2]
        # the rows of F that the force messages carry
        self._send_rows = [self._rows_of(sl) for sl in pl.send_force_slots]
        self._recv_rows = [self._rows_of(sl) for sl in pl.recv_force_slots]
        self.halo_bytes_per_step = int(sum(b.nbytes for b in self._gx_send + self._f_send))

    def _rows_of(self, slots: np.ndarray) -> np.ndarray:
        """Rows of F of the slots ``slots`` (each must have one)."""
        rows = self._frow[slots].astype(np.int64)
        if rows.size and rows.min() < 0:
            raise SimulationError("halo plan: a force-message slot has no row in F")
        return rows

    def free(self) -> None:
        """Release the persistent requests (once, after the run)."""
        self._msg.free()
        self._ghost_waits, self._force_waits = [], []

    # ---- mass-scaled vertex clusters (fdem.inertia) -------------------------------------
    def clusters(self) -> Clusters:
        """The scaled clusters with a copy on this rank. A cluster whose copies all live
        here is summed row by row (ascending local = ascending global id); one cut by
        the partition (*split*) from a CSR over every copy in ascending global id:
        local rows for ours, entries of the received buffer for the others (from their
        owners, once per step: :meth:`remote_copy_forces`). Either way each cluster's
        force is summed in the serial order.

        A cluster's momentum term is counted by the owner of its lowest copy. The send
        list to rank q is our copies of the clusters that q also holds, ascending global
        id: q builds the same list for its receive buffer from the same global arrays.
        """
        s, dom = self.state, self.dom
        nt = dom.n_tets
        n_own = dom.n_owned
        mine = np.flatnonzero(s.beta[:n_own] > 0.0)
        ids = np.unique(s.orig[mine])  # our clusters, by vertex id
        node_cluster = np.full(s.n_nodes, -1, np.int64)
        node_cluster[mine] = np.searchsorted(ids, s.orig[mine])
        g = np.flatnonzero(np.isin(dom.orig_global, ids))  # every copy, ascending id
        g = g[np.argsort(dom.orig_global[g], kind="stable")]  # grouped by cluster
        owner = dom.part[g % nt]
        cl_of = np.searchsorted(ids, dom.orig_global[g])
        split = np.zeros(ids.size, bool)
        split[cl_of[owner != self.rank]] = True
        first = np.zeros(ids.size, np.int64)
        first[cl_of[::-1]] = g[::-1]  # the lowest copy of each cluster
        counted = dom.part[first % nt] == self.rank
        # the CSR of the split clusters
        keep = split[cl_of]
        g, owner, cl_of = g[keep], owner[keep], cl_of[keep]
        split_ids = np.flatnonzero(split)
        ptr = np.r_[0, np.cumsum(np.bincount(np.searchsorted(split_ids, cl_of),
                                             minlength=split_ids.size))].astype(np.int64)
        rows = np.empty(g.size, np.int64)
        here = owner == self.rank
        rows[here] = dom.local_of(g[here])
        sends, sizes = [], []
        off = 0
        peers = sorted(set(owner.tolist()) - {self.rank})
        for q in peers:
            theirs = np.flatnonzero(owner == q)  # ascending global id within each cluster
            theirs = theirs[np.argsort(g[theirs], kind="stable")]  # ... and overall
            rows[theirs] = -1 - (off + np.arange(theirs.size))
            off += theirs.size
            on_q = np.zeros(ids.size, bool)
            on_q[cl_of[owner == q]] = True
            sends.append(dom.local_of(np.sort(g[here & on_q[cl_of]])))
            sizes.append(theirs.size)
        self._copy_buf = np.zeros((off, 3))
        bounds = np.r_[0, np.cumsum(sizes)].astype(np.int64)
        # persistent messages on fixed buffers, as the halo's: nothing allocated per step
        self._copy_send = []
        for k, q in enumerate(peers):
            buf = np.zeros((sends[k].size, 3))
            self._copy_send.append((sends[k], buf))
            self._msg.recv("copies_recv", self._copy_buf[bounds[k]:bounds[k + 1]], q,
                           TAG_COPIES)
            self._msg.send("copies_send", buf, q, TAG_COPIES)
        self._has_copies = bool(peers)
        at = mine[np.unique(node_cluster[mine], return_index=True)[1]]
        return Clusters(node_cluster, s.beta[at].copy(), s.cmass[at].copy(), counted,
                        np.zeros((ids.size, 3)), split, split_ids, ptr, rows,
                        int(mine.size))

    def remote_copy_forces(self, f: np.ndarray) -> np.ndarray:
        """(r, 3) forces of the remote copies of our clusters: one exchange with every
        rank that holds a copy of one (24 B per copy each way)."""
        if self._has_copies:
            self._msg.start("copies_recv")
            for rows, buf in self._copy_send:
                pack_rows(f, rows, buf)
            self._msg.start("copies_send")
            self._msg.wait("copies_recv", "copies_send")
        return self._copy_buf

    # ---- the messages of a step -------------------------------------------------------
    def post_receives(self) -> None:
        self._msg.start("recv")

    def send_positions(self, x: np.ndarray) -> None:
        for pi in range(len(self._gx_send)):
            pack_rows(x, self.plan.send_nodes[pi], self._gx_send[pi])
        self._msg.start("send_x")

    def wait_positions(self, x: np.ndarray) -> None:
        if self._ghost_waits:
            coll.wait_all(self._ghost_waits)
        for pi in range(len(self._gx_recv)):
            unpack_rows(self._gx_recv[pi], x, self._ghost_rows[pi])

    def send_halo_forces(self) -> None:
        for pi in range(len(self._f_send)):
            pack_slots(self._F, self._send_rows[pi], self._f_send[pi])
        self._msg.start("send_f")

    def gather_early(self, f: np.ndarray) -> None:
        """Boundary nodes that need no received force (while the forces travel)."""
        if self.state.n_interfaces:
            nodes, ptr, row, k, sign = self._gather_lists[0]
            gather_forces_by_category(self._F, ptr, row, k, sign, f, nodes)

    def wait_halo_forces(self) -> None:
        """The halo-receive forces, and the completion of this rank's own sends."""
        if self._force_waits:
            coll.wait_all(self._force_waits)
        for pi in range(len(self._f_recv)):
            unpack_slots(self._f_recv[pi], self._F, self._recv_rows[pi])
        self._msg.wait("send_x", "send_f")

    def gather_late(self, f: np.ndarray) -> None:
        """The remaining boundary nodes (each node in global interface order)."""
        if self.state.n_interfaces:
            nodes, ptr, row, k, sign = self._gather_lists[1]
            gather_forces_by_category(self._F, ptr, row, k, sign, f, nodes)

    # ---- reductions -------------------------------------------------------------------
    def reduce_step(self, f_bot: float, f_top: float, newf: int) -> tuple[float, float, int]:
        """Global platen forces [N] and newly failed pairs (one 3-double Allreduce)."""
        self._red[0] = f_bot
        self._red[1] = f_top
        self._red[2] = newf
        coll.allreduce_sum(self.comm, self._red, self._red_out)
        return float(self._red_out[0]), float(self._red_out[1]), int(self._red_out[2])

    def sum_ledger(self, led: EnergyLedger) -> EnergyLedger:
        """The energy ledger of the whole grain (collective: SUM over ranks)."""
        loc = np.array([getattr(led, k) for k in _SUMMED])
        out = coll.allreduce_sum(self.comm, loc, np.zeros_like(loc))
        g = EnergyLedger(**{k: float(v) for k, v in zip(_SUMMED, out, strict=True)})
        g.platen_work = led.platen_work
        g.initial = led.initial
        assert set(FIELDS) == set(_SUMMED) | {"platen_work"}
        return g

    def min(self, x: float) -> float:
        return coll.allreduce_min(self.comm, x)

    def max(self, x: float) -> float:
        return coll.allreduce_max(self.comm, x)

    def barrier(self) -> None:
        self.comm.Barrier()

    # ---- fragments --------------------------------------------------------------------
    def failed_interfaces(self) -> np.ndarray:
        """Ascending global ids of the fully failed interfaces (every rank: the same)."""
        s = self.state
        cs = self.plan.compute_slots
        mine = s.ids[cs[np.all(s.dmg[cs] >= 1.0, axis=1)]].astype(np.int64)
        counts = np.asarray(self.comm.allgather(int(mine.shape[0])), np.int64)
        failed = coll.allgatherv(self.comm, mine, counts)
        self.contact_bytes += mine.nbytes
        failed.sort()
        return failed

    def _halo_links(self):
        """Per neighbour: the halo slots shared with it in ascending global id (the same
        order on both sides) and, per slot, the position of our tet in the plan."""
        pl = self.plan
        s = self.state
        links = []
        for pi in range(len(pl.neighbours)):
            sl = np.concatenate([pl.send_force_slots[pi], pl.recv_force_slots[pi]])
            sl = sl[np.argsort(s.ids[sl], kind="stable")]
            tg = s.iface_tets[sl]
            mine = np.where(self.dom.part[tg[:, 0]] == self.rank, tg[:, 0], tg[:, 1])
            links.append((sl, self.dom.tet_pos[mine]))
        return links

    def fragment_roots(self) -> np.ndarray:
        """Fragment label of every local tet: the smallest global tet id of its fragment
        (the serial union-find's root), by label propagation over halo interfaces.

        Collective. Local components through unfailed interior interfaces (serial
        union-find on the rank's tets), then rounds of min-label exchange with the
        neighbours across unfailed halo interfaces (8 B per halo interface and round, one
        flag reduction per round) until no label changes; the rounds are bounded by the
        number of partitions a fragment crosses. The failed state of a halo interface
        comes from its owner (1 B per halo interface, once).
        """
        pl = self.plan
        s = self.state
        n_l = pl.tets.shape[0]
        peers = pl.neighbours.tolist()
        failed = np.all(s.dmg >= 1.0, axis=1)
        # local components through the unfailed interior interfaces
        it = pl.interior_slots
        loc = self.dom.tet_pos[s.iface_tets[it]]
        dm = np.where(failed[it], 1.0, 0.0)[:, None] * np.ones(3)
        if it.size:
            comp = fragment_labels(n_l, loc, dm)
        else:  # no interior interface: every local tet is its own component
            comp = np.arange(n_l, dtype=np.int64)
        label = np.full(int(comp.max()) + 1 if n_l else 0, np.iinfo(np.int64).max, np.int64)
        np.minimum.at(label, comp, pl.tets)
        links = self._halo_links()
        # the owner's failed flag of every halo interface
        mine = [np.asarray(failed[sl], np.uint8) for sl, _ in links]
        theirs = [np.empty_like(m) for m in mine]
        coll.exchange_with(self.comm, peers, mine, theirs, TAG_FAILED)
        open_links = []
        for (sl, _), m, t in zip(links, mine, theirs, strict=True):
            owned_here = np.isin(sl, pl.halo_slots)
            open_links.append(~np.where(owned_here, m, t).astype(bool))
        while True:
            out = [label[comp[tpos]] if tpos.size else np.zeros(0, np.int64)
                   for _, tpos in links]
            inn = [np.empty_like(o) for o in out]
            coll.exchange_with(self.comm, peers, out, inn, TAG_LABEL)
            changed = False
            for pi in range(len(links)):
                _, tpos = links[pi]
                ok = open_links[pi]
                c = comp[tpos[ok]]
                lower = inn[pi][ok] < label[c]
                if lower.any():
                    np.minimum.at(label, c[lower], inn[pi][ok][lower])
                    changed = True
            if not coll.allreduce_or(self.comm, changed):
                break
        return label[comp] if n_l else np.zeros(0, np.int64)

    def fragment_labels_at(self, tets: np.ndarray) -> np.ndarray:
        """(t,) array holding the fragment roots of the global ``tets`` (ascending, the
        same on every rank; other entries −1): fragment_roots + one allgather of those
        tets' labels."""
        d = self.dom
        roots = self.fragment_roots()
        owner = d.part[tets]
        order = np.argsort(owner, kind="stable")
        counts = np.bincount(owner, minlength=self.nranks).astype(np.int64)
        mine = roots[d.tet_pos[tets[owner == self.rank]]].astype(np.int64)
        got = coll.allgatherv(self.comm, mine, counts)
        self.contact_bytes += mine.nbytes
        out = np.full(d.n_tets, -1, np.int64)
        out[tets[order]] = got
        return out

    # ---- contact ------------------------------------------------------------------------
    def allgather_rows(self, owner: np.ndarray, gnodes: np.ndarray, xc: np.ndarray,
                       rows: np.ndarray, src: np.ndarray) -> None:
        """Fill xc[rows] with ``src`` (n_local, 3) of the global nodes ``gnodes``; every
        rank passes the same ``gnodes``/``rows``, ``owner`` is the rank of each node."""
        order = np.argsort(owner, kind="stable")
        counts = np.bincount(owner, minlength=self.nranks).astype(np.int64)
        mine = gnodes[owner == self.rank]
        send = np.empty((mine.shape[0], 3))
        pack_rows(src, self.dom.local_of(mine), send)
        recv = coll.allgatherv(self.comm, send, counts, 3)
        self.contact_bytes += send.nbytes
        unpack_rows(recv, xc, rows[order])

    def contact_view(self, faces: np.ndarray, cnodes: np.ndarray, dt: float):
        """The contact surface replicated on every rank (compact node rows)."""
        return _ReplicatedContact(self, faces, cnodes)

    # ---- results ------------------------------------------------------------------------
    def gather_damage(self, root: int = 0):
        """(i, 3) global damage on ``root`` (None elsewhere): gather of the owned slots."""
        s = self.state
        cs = self.plan.compute_slots
        parts = self.comm.gather((s.ids[cs], s.dmg[cs]), root=root)
        if self.rank != root:
            return None
        dmg = np.zeros((self.dom.n_interfaces, 3))
        for ids, vals in parts:
            dmg[ids] = vals
        return dmg

    def gather_tets(self, values: np.ndarray, root: int = 0):
        """(t, ...) global per-tet array on ``root`` from the local (t_l, ...) ``values``."""
        parts = self.comm.gather((self.plan.tets, values), root=root)
        if self.rank != root:
            return None
        out = np.zeros((self.dom.n_tets,) + values.shape[1:], values.dtype)
        for ids, vals in parts:
            out[ids] = vals
        return out

    def gather_nodes(self, values: np.ndarray, root: int = 0):
        """(n, ...) global per-node array on ``root`` from the owned rows of ``values``."""
        n = self.dom.n_owned
        parts = self.comm.gather((self.dom.owned_nodes, values[:n]), root=root)
        if self.rank != root:
            return None
        out = np.zeros((self.dom.n_nodes,) + values.shape[1:], values.dtype)
        for ids, vals in parts:
            out[ids] = vals
        return out

    def gather_state(self, root: int = 0):
        """The grain's global arrays on ``root`` (None elsewhere), collective.

        A namespace with x, X (n, 3) [m], tets (t, 4), vol (t,), dmg (i, 3), iface_tets
        (i, 2) and the n_* sizes: what the writers of :mod:`hpcfdem.fdem.output` read.
        Cost: one gather of every owned node and computed interface (~100 B per tet).
        """
        from types import SimpleNamespace

        from ...meshing.cohesive import split_tets

        st = self.state
        x = self.gather_nodes(st.x, root)
        X = self.gather_nodes(st.X, root)
        vol = self.gather_tets(st.vol, root)
        dmg = self.gather_damage(root)
        if self.rank != root:
            return None
        d = self.dom
        return SimpleNamespace(x=x, X=X, tets=split_tets(d.n_tets), vol=vol, dmg=dmg,
                               iface_tets=d.iface_tets_global, n_tets=d.n_tets,
                               n_nodes=d.n_nodes, n_interfaces=d.n_interfaces)

    def open_h5(self, path, mode: str):
        """The HDF5 file shared by every rank (parallel HDF5, collective)."""
        from ...parallel.h5 import open_parallel

        return open_parallel(path, mode, self.comm)

    def write_field_rows(self, ds: dict, x: np.ndarray, von_mises: np.ndarray) -> None:
        """This rank's owned node rows and its tets into the shared datasets ``ds``
        (nodes, tets, von_mises): one hyperslab per run of consecutive global tets, per
        vertex (split numbering: global node j·t + k, local j·t_l + p)."""
        d = self.dom
        tets = d.plan.tets
        brk = np.flatnonzero(np.diff(tets) != 1) + 1
        starts = np.concatenate([[0], brk])
        ends = np.concatenate([brk, [tets.shape[0]]])
        nt, t_l = d.n_tets, tets.shape[0]
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            t0, t1 = int(tets[a]), int(tets[b - 1]) + 1
            for j in range(4):
                ds["nodes"][j * nt + t0: j * nt + t1] = x[j * t_l + a: j * t_l + b]
            ds["tets"][t0:t1] = np.arange(4)[None, :] * nt + np.arange(t0, t1)[:, None]
            ds["von_mises"][t0:t1] = von_mises[a:b]

    def result_inputs(self, stepper, hist) -> dict | None:
        """Collective: the keyword arguments of :func:`~hpcfdem.fdem.solver.crush_result`
        on rank 0 (None elsewhere): the slowest rank's wall and phase times, the gathered
        damage, volumes and von Mises field, the reduced ledger and memory."""
        from ..state import state_bytes

        comm = self.comm
        st = self.state
        wall = self.max(hist.wall)
        phases = comm.gather(hist.phase_s, root=0)
        led = stepper.global_ledger()
        dmg = self.gather_damage()
        vol = self.gather_tets(st.vol)
        vm = self.gather_tets(stepper.von_mises(hist.x_peak))
        halo = comm.gather(self.halo_bytes_per_step, root=0)
        sbytes = comm.gather(state_bytes(st), root=0)
        contact_bytes = comm.gather(self.contact_bytes, root=0)
        k_lo = self.min(float(st.stiff.min()) if st.stiff.size else np.inf)
        k_hi = self.max(float(st.stiff.max()) if st.stiff.size else -np.inf)
        if not self.is_root:
            return None
        d = self.dom
        extra = {"phase_s": {k: max(ph[k] for ph in phases) for k in phases[0]},
                 "ranks": self.nranks, "halo_bytes_per_step": int(sum(halo)),
                 "contact_bytes_sent": int(sum(contact_bytes))}
        if self.stats is not None:
            extra["partition"] = self.stats
        return dict(
            wall=wall, counts=(d.n_tets, d.n_interfaces, d.n_nodes),
            iface_tets=d.iface_tets_global, dmg=dmg, vol=vol, von_mises_peak=vm, ledger=led,
            state_bytes_total=sum(sbytes),
            stiff=np.array([k_lo, k_hi]) if d.n_interfaces else np.zeros(0), extra=extra)


class _ReplicatedContact:
    """The contact surface on every rank: compact rows x, v, f of the contact nodes
    (gathered at the rebuild; between rebuilds only the nodes of candidate pairs), forces
    kept on this rank's owned nodes, energies counted on rank 0 only (every rank computes
    the same ones)."""

    def __init__(self, dec: RankDecomposition, faces: np.ndarray, cnodes: np.ndarray):
        d = dec.dom
        self.dec = dec
        self.cnodes = cnodes
        nc = cnodes.shape[0]
        self.faces = np.ascontiguousarray(np.searchsorted(cnodes, faces))
        self.nodes = np.arange(nc, dtype=np.int64)
        self.counts_energy = dec.is_root
        self.owner = owner = d.part[cnodes % d.n_tets]
        self.x = np.zeros((nc, 3))
        self.v = np.zeros((nc, 3))  # velocities too: the contact friction spring
        self.f = np.zeros((nc, 3))
        dec.allgather_rows(owner, cnodes, self.x, self.nodes, dec.state.x)
        dec.allgather_rows(owner, cnodes, self.v, self.nodes, dec.state.v)
        self._fresh = True

    def to_global(self, ids: np.ndarray) -> np.ndarray:
        """Global split-node ids of compact rows ``ids``."""
        return self.cnodes[ids]

    def set_pairs(self, cn: np.ndarray, cf: np.ndarray) -> None:
        """The candidate pairs: their nodes are the rows refreshed every step."""
        dec = self.dec
        active = np.unique(np.concatenate([cn, self.faces[cf].ravel()]))
        self._active = active
        self._active_g = self.cnodes[active]
        self._active_owner = self.owner[active]
        own = self._active_owner == dec.rank
        self._active_own_c = active[own]
        self._active_own_l = dec.dom.local_of(self._active_g[own])

    def refresh(self) -> None:
        """x and v of the nodes of candidate pairs (not in the step of the rebuild)."""
        if not self._fresh:
            st = self.dec.state
            self.dec.allgather_rows(self._active_owner, self._active_g, self.x,
                                    self._active, st.x)
            self.dec.allgather_rows(self._active_owner, self._active_g, self.v,
                                    self._active, st.v)
        self._fresh = False

    def clear(self) -> None:
        zero_rows(self.f, self._active)

    def deliver(self) -> None:
        """Add the contact forces of this rank's owned nodes into f."""
        add_mapped(self.dec.state.f, self.f, self._active_own_l, self._active_own_c)

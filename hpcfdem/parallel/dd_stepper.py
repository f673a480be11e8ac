"""The explicit FDEM step of one grain split over the ranks of a communicator.

:class:`ParallelStepper` is the serial :class:`~hpcfdem.fdem.solver.Stepper` on a rank's
:class:`~hpcfdem.parallel.domain.LocalDomain`: the tet, platen and integration phases are
the serial ones on the local arrays; the cohesive phase is the serial split phase (linear
pairs, active interfaces, pairs handed over in the step) on slots, keeping the forces of
nodes at the partition boundary per interface with their category
(:mod:`hpcfdem.fdem.kernels_gather`): halo forces travel as the doubles their owner
computed and every node adds its entries category by category in global interface order,
the serial order. Positions, velocities, damage and fragments are therefore bit-identical
on any number of ranks and to the serial solver; the reduced sums (platen forces,
energies) differ from the 1-rank sums only by the order of the final per-rank addition
(≤ 1e-15 relative).

One step (``ParallelStepper.step``)::

    1 post receives        persistent Recv_init: ghost positions and returned halo forces
    2 send ghosts          pack x of the nodes each neighbour needs, Start the sends (the
                           cohesive law reads positions and slip history only: 24 B/node;
                           each returned halo force is 3 doubles + its category)
    3 interior forces      tets (f = f_tet) + interior interfaces: nodes whose interfaces
                           are all interior take them straight into f (the serial
                           scatter order), boundary nodes' pairs go to F (a row per
                           boundary slot)                                   ← overlap
    4 wait ghosts          unpack the neighbours' x into the ghost rows
    5 halo interfaces      F of the halo-compute slots (ghost rows are plain rows of x)
    6 send halo forces     pack F[halo-compute slots], Start the sends
    7 gather early         f[n] += Σ sign·F, boundary nodes without received forces ← overlap
    8 wait forces          unpack F of the halo-receive slots
    9 gather late          the remaining boundary nodes (every node: global interface order)
   10 platens              the serial phase on the owned surface nodes
   11 reduce               Allreduce SUM of (F_bot, F_top, newly failed pairs): 24 bytes
   12 contact              fragment contact (only after the first failure, see below)
   13 integrate            the serial leapfrog (ghost rows have 1/m = 0 and stay put)

Global quantities
-----------------
* stable dt: each rank bounds ω² on its owned nodes (the serial rule, bit for bit), the
  step is the MIN over ranks (:func:`parallel_stable_time_step`).
* damage: an interface is computed by exactly one rank (its owner in the plan); halo-
  receive slots on the other side hold no damage of their own.
* energies: state energies and dissipations are rank-local sums, SUM-reduced at record
  steps only (:meth:`ParallelStepper.global_ledger`); the platen work is computed on every
  rank from the reduced F_top.
* fragments at output: damage Gatherv'd to rank 0 (24 bytes per interface, once) and
  labelled there by the serial union-find.
* fragment labels during the run: label propagation
  (:meth:`ParallelStepper.fragment_roots`): local union-find, then min-label rounds over
  unfailed halo interfaces; the labels equal the serial union-find's roots (smallest tet
  id of the fragment).
* fragment contact (after the first failure): *replicated contact*. At each broad-phase
  rebuild (every ``contact.rebuild_every`` steps) the ranks Allgatherv the ids of their
  fully failed interfaces (8 bytes each), label fragments by propagation and Allgatherv
  the labels of the contact faces' tets (8 bytes each), and Allgatherv x of every contact
  node (the grain surface + both faces of failed interfaces, 24 bytes per node); every
  rank then builds the same candidate list on these compact arrays. Between rebuilds
  only the nodes of candidate pairs are Allgatherv'd each step. Each rank computes every
  contact force (identical everywhere) and keeps those on its owned nodes. Cost per step
  ∝ the active contact set (not ∝ 1/ranks): right for one grain up to a few 10⁵ tets;
  beyond, a ghost layer of surface faces per neighbour is the scalable replacement
  (docs/scaling.md).

Public
------
parallel_stable_time_step(comm, dom, material, damping_ratio, safety, user_dt, contact_k)
ParallelStepper(comm, dom, scene, mesh=None)
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SimulationError
from ..fdem.contact import (
    ARM_TOLERANCE,
    build_candidates,
    carry_armed,
    carry_rows,
    contact_forces_friction,
    pair_keys,
)
from ..fdem.energy import FIELDS, EnergyLedger, alarm_floor
from ..fdem.fragments import fragment_labels
from ..fdem.kernels import min_det_f
from ..fdem.kernels_gather import (
    add_mapped,
    compact_gather,
    gather_forces_by_category,
    linear_pair_forces_slots,
    pack_rows,
    pack_slots,
    unpack_rows,
    unpack_slots,
    zero_rows,
)
from ..fdem.solver import PairTable, Stepper, _first_mode_omega
from ..fdem.timestep import TimeStepInfo
from .domain import LocalDomain, direct_scatter_mask, nodal_omega_sq

TAG_GHOST = 71
TAG_FORCE = 72
# ledger fields summed over ranks (platen work is identical on every rank; contact
# energies are computed redundantly on every rank and counted on rank 0 only)
_SUMMED = ("kinetic", "strain", "interface_elastic", "platen_penalty", "contact_penalty",
           "fracture", "damping", "friction")


def parallel_stable_time_step(comm, dom: LocalDomain, material, damping_ratio: float,
                              safety: float, user_dt: float = 0.0,
                              contact_k: float = 0.0) -> TimeStepInfo:
    """The serial stable step (:func:`hpcfdem.fdem.timestep.stable_time_step`), reduced MIN.

    Every rank bounds ω² on its owned nodes (:func:`~hpcfdem.parallel.domain.nodal_omega_sq`)
    and proposes dt_r = 2/ω_r (√(1+ξ²) − ξ); the step is min_r dt_r (one allgather of a
    few doubles per rank, once). Equal to the 1-rank step bit for bit.
    """
    w = nodal_omega_sq(dom, material, contact_k)
    total = w["tets"] + w["interfaces"] + w["platen contact"] + w["fragment contact"]
    if total.size:
        i = int(np.argmax(total))
        mine = (float(total[i]), {k: float(a[i]) for k, a in w.items()},
                float(w["tets"].max()), float(w["interfaces"].max()),
                float(w["platen contact"].max()))
    else:
        mine = (0.0, {k: 0.0 for k in w}, 0.0, 0.0, 0.0)
    allv = comm.allgather(mine)
    xi = damping_ratio
    shrink = np.sqrt(1.0 + xi * xi) - xi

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
    }
    return TimeStepInfo(float(dt), float(dt_stable), constraint, omega, comp)


class ParallelStepper(Stepper):
    """The phases of :class:`~hpcfdem.fdem.solver.Stepper` on one rank's LocalDomain.

    Same attributes as the serial Stepper (dt, dt_info, ledger, step_index, disp, f_top,
    f_bot, contact_on, failed_pairs); f_top, f_bot, failed_pairs, contact_on are global
    (identical on every rank); ``ledger`` holds rank-local sums, :meth:`global_ledger` the
    reduced one. ``timers`` (when ``timing``): interior, halo_wait, halo_compute, gather,
    platens, reduce, contact, integrate [s]; ``halo_bytes_per_step`` sent by this rank.
    """

    def __init__(self, comm, dom: LocalDomain, scene, mesh=None):
        # the serial constructor sets every attribute the phases use; the quantities it
        # derives from the State it is given (dt, h_median, grain height) are local there
        # and are replaced by the global ones below
        super().__init__(dom.state, scene, mesh)
        self.comm = comm
        self.dom = dom
        self.plan = dom.plan
        self.rank = comm.Get_rank()
        mat = scene.material
        self.h_median = dom.h_median
        self.kc = scene.contact.penalty_factor * mat.E * self.h_median
        # the run starts from the built state at rest (E_0 = 0 exactly; a rank-local E_0
        # would count halo interfaces twice), and the alarm floor is the whole grain's
        self.ledger.initial = 0.0
        self._energy_floor = alarm_floor(scene, float(dom.vol_global.sum()))
        if scene.damping.relative_ratio > 0:
            from ..errors import ConfigError

            raise ConfigError("damping.relative_ratio > 0 runs on one rank only (its "
                              "fragment sums are not reduced over ranks); set it to 0 or "
                              "run the grain serially")
        self.dt_info = parallel_stable_time_step(
            comm, dom, mat, scene.damping.element_ratio, scene.timestep.safety,
            scene.timestep.dt, self.kc if self._use_contact else 0.0)
        self.dt = self.dt_info.dt
        self.beta = 2.0 * scene.damping.element_ratio / self.dt_info.omega_max
        self.alpha = 2.0 * scene.damping.mass_ratio * _first_mode_omega(mat, dom.height)
        p = scene.platens
        self.d_step = p.velocity * self.dt if p.velocity > 0 else p.step_displacement
        self.timers = {k: 0.0 for k in ("interior", "halo_wait", "halo_compute", "gather",
                                        "platens", "reduce", "contact", "integrate")}
        self.clock = time.perf_counter  # phase timer clock (time.thread_time: CPU only)
        self._newf = 0
        self._red = np.zeros(3)
        self._red_out = np.zeros(3)
        self._split_gather()
        self._setup_halo()
        self._setup_contact()

    def _split_gather(self) -> None:
        """Direct-scatter flags, the rows of F, and the gathered nodes split by whether
        they wait for a received force (the others are gathered while the forces travel),
        each list with its own compact entries (:func:`compact_gather`)."""
        pl = self.plan
        self._direct, gathered = direct_scatter_mask(pl)
        recv = np.zeros(self.state.n_interfaces, bool)
        for r in pl.recv_force_slots:
            recv[r] = True
        # a row of F for every slot with a node that is not direct (boundary slots: about
        # 7 % of a rank's slots on sphere_5120 at 2 ranks) and every halo-receive slot;
        # the other slots scatter straight into f (frow = −1)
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

    # ---- messages -----------------------------------------------------------------
    def _setup_halo(self) -> None:
        """Buffers and persistent requests of the ghost and halo-force messages."""
        pl = self.plan
        comm = self.comm
        self._ghost_rows, self._gx_recv, self._gx_send = [], [], []
        self._f_recv, self._f_send = [], []
        recv_reqs, send_x, send_f = [], [], []
        for pi, q in enumerate(pl.neighbours.tolist()):
            g0, g1 = pl.ghost_ranges[pi], pl.ghost_ranges[pi + 1]
            self._ghost_rows.append(np.arange(pl.n_owned + g0, pl.n_owned + g1, dtype=np.int64))
            gr = np.zeros((g1 - g0, 3))
            gs = np.zeros((pl.send_nodes[pi].shape[0], 3))
            fr = np.zeros((pl.recv_force_slots[pi].shape[0], 3, 4))  # in recv_force_slots order
            fs = np.zeros((pl.send_force_slots[pi].shape[0], 3, 4))
            self._gx_recv.append(gr)
            self._gx_send.append(gs)
            self._f_recv.append(fr)
            self._f_send.append(fs)
            recv_reqs.append(comm.Recv_init(gr, source=q, tag=TAG_GHOST))
            recv_reqs.append(comm.Recv_init(fr, source=q, tag=TAG_FORCE))
            send_x.append(comm.Send_init(gs, dest=q, tag=TAG_GHOST))
            send_f.append(comm.Send_init(fs, dest=q, tag=TAG_FORCE))
        self._recv_reqs = recv_reqs
        self._ghost_recv_reqs = recv_reqs[0::2]
        self._force_recv_reqs = recv_reqs[1::2]
        self._send_x_reqs = send_x
        self._send_f_reqs = send_f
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
        """Release the persistent requests (call once, after the run)."""
        for r in self._recv_reqs + self._send_x_reqs + self._send_f_reqs:
            r.Free()
        self._recv_reqs, self._send_x_reqs, self._send_f_reqs = [], [], []

    # ---- phases -------------------------------------------------------------------
    def interface_phase(self, slots: np.ndarray | None = None) -> None:
        """Cohesive forces of the slots ``slots`` (default: every computed slot), by the
        split phase of the serial step (linear pairs, active interfaces, pairs handed over
        in this step: :meth:`_split_slots`), delivered straight into f for direct nodes
        and into F with their category for the others.

        The interior call overwrites the local interface energy, the halo call adds to it.
        """
        s = self.state
        pl = self.plan
        first = slots is None or slots is pl.interior_slots
        if slots is None:
            slots = pl.compute_slots
        if s.n_interfaces == 0 or slots.shape[0] == 0:
            if first:
                self.ledger.interface_elastic = 0.0
            return
        e, dfr, dfc, newf = self._split_slots(slots)
        if first:
            self.ledger.interface_elastic = e
        else:
            self.ledger.interface_elastic += e
        self.ledger.fracture += dfr
        self.ledger.friction += dfc
        self._newf += newf

    def _split_slots(self, slots: np.ndarray):
        """The three kernels of the split phase on one ascending slot list."""
        s = self.state
        c = self.scene.cohesive
        if self._pairs is None:
            self._pairs = PairTable(s, c)
        pt = self._pairs
        e, nv = linear_pair_forces_slots(s.x, pt.nodes, pt.wk, pt.lim, pt.stiff, pt.sig_n,
                                         pt.tau_min2, slots, self._frow, self._F, self._direct,
                                         s.f, pt.viol)
        return self._full_law_phase(pt, pt.active_in(slots), nv, e)

    def _delivery(self) -> tuple:
        """(frow, F, direct): forces of the boundary slots go to their rows of F."""
        return self._frow, self._F, self._direct

    def reduce_phase(self) -> None:
        """Global platen forces and newly failed pairs (one 3-double Allreduce)."""
        from mpi4py import MPI

        self._red[0] = self.f_bot
        self._red[1] = self.f_top
        self._red[2] = self._newf
        self.comm.Allreduce(self._red, self._red_out, op=MPI.SUM)
        self.f_bot = float(self._red_out[0])
        self.f_top = float(self._red_out[1])
        newf = int(self._red_out[2])
        self._newf = 0
        if newf:
            self.failed_pairs += newf
            if self._use_contact and not self.contact_on:
                self.contact_on = True
                self.contact_step = self.step_index

    def step(self) -> None:
        """One step in the phases of the module docstring."""
        from mpi4py import MPI

        s = self.state
        pl = self.plan
        timing = self.timing
        clock = self.clock
        t0 = clock() if timing else 0.0
        # 1 post receives: ghost positions and returned halo forces from every neighbour
        if self._recv_reqs:
            MPI.Prequest.Startall(self._recv_reqs)
        # 2 pack and send the positions of our nodes that the neighbours' halo interfaces need
        for pi in range(len(self._gx_send)):
            pack_rows(s.x, pl.send_nodes[pi], self._gx_send[pi])
        if self._send_x_reqs:
            MPI.Prequest.Startall(self._send_x_reqs)
        # 3 interior forces: tets (overwrite f) and interior interfaces, messages in flight
        self.tet_phase()
        self.interface_phase(pl.interior_slots)
        t1 = clock() if timing else 0.0
        # 4 wait for the ghosts and copy them into the ghost rows
        if self._ghost_recv_reqs:
            MPI.Request.Waitall(self._ghost_recv_reqs)
        for pi in range(len(self._gx_recv)):
            unpack_rows(self._gx_recv[pi], s.x, self._ghost_rows[pi])
        t2 = clock() if timing else 0.0
        # 5 halo interfaces (this rank owns them; ghost rows are ordinary rows of x)
        self.interface_phase(pl.halo_slots)
        # 6 pack and send the halo forces back to the neighbours that own those nodes
        for pi in range(len(self._f_send)):
            pack_slots(self._F, self._send_rows[pi], self._f_send[pi])
        if self._send_f_reqs:
            MPI.Prequest.Startall(self._send_f_reqs)
        t3 = clock() if timing else 0.0
        # 7 gather the nodes that need no received force while the forces travel
        if s.n_interfaces:
            nodes, ptr, row, k, sign = self._gather_lists[0]
            gather_forces_by_category(self._F, ptr, row, k, sign, s.f, nodes)
        t4 = clock() if timing else 0.0
        # 8 wait for the halo-receive forces (and for our own sends to complete)
        if self._force_recv_reqs:
            MPI.Request.Waitall(self._force_recv_reqs)
        for pi in range(len(self._f_recv)):
            unpack_slots(self._f_recv[pi], self._F, self._recv_rows[pi])
        if self._send_x_reqs:
            MPI.Request.Waitall(self._send_x_reqs)
            MPI.Request.Waitall(self._send_f_reqs)
        t5 = clock() if timing else 0.0
        # 9 gather the remaining nodes (each node in global interface order)
        if s.n_interfaces:
            nodes, ptr, row, k, sign = self._gather_lists[1]
            gather_forces_by_category(self._F, ptr, row, k, sign, s.f, nodes)
        t6 = clock() if timing else 0.0
        # 10 platens: the serial phase on the owned surface nodes (rank-local F_bot, F_top)
        self.platen_phase()
        t6p = clock() if timing else 0.0
        # 11 global platen forces and failure count (switches contact on everywhere at once)
        self.reduce_phase()
        t7 = clock() if timing else 0.0
        # 12 fragment contact (replicated, after the first failure only)
        self.contact_phase()
        t8 = clock() if timing else 0.0
        # 13 leapfrog, dissipation, platen work and advance (the serial phase)
        self.integrate()
        if timing:
            t9 = clock()
            t = self.timers
            t["interior"] += t1 - t0
            t["halo_wait"] += (t2 - t1) + (t5 - t4)
            t["halo_compute"] += t3 - t2
            t["gather"] += (t4 - t3) + (t6 - t5)
            t["platens"] += t6p - t6
            t["reduce"] += t7 - t6p
            t["contact"] += t8 - t7
            t["integrate"] += t9 - t8

    # ---- fragment contact (replicated) ----------------------------------------------
    def _setup_contact(self) -> None:
        self._cand = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._keys = np.zeros(0, np.int64)  # stable pair keys (the serial rule)
        self._armed = np.zeros(0, np.uint8)  # pairs allowed to push (contact: arming)
        self._arm_tol = 0.0
        self._faces = np.zeros((0, 3), np.int64)
        self._frag = None
        self.contact_bytes = 0  # bytes this rank sent in contact exchanges (cumulative)

    def _allgatherv_rows(self, owner: np.ndarray, gnodes: np.ndarray, xc, rows,
                         src: np.ndarray | None = None) -> None:
        """Fill xc[rows] (compact contact rows) with ``src`` (default x) of the global nodes
        ``gnodes``.

        Every rank passes the same ``gnodes``/``rows``; ``owner`` is the rank of each node.
        """
        from mpi4py import MPI

        nr = self.comm.Get_size()
        order = np.argsort(owner, kind="stable")
        counts = np.bincount(owner, minlength=nr).astype(np.int64)
        mine = gnodes[owner == self.rank]
        send = np.empty((mine.shape[0], 3))
        pack_rows(self.state.x if src is None else src, self.dom.local_of(mine), send)
        recv = np.empty((gnodes.shape[0], 3))
        if nr > 1:
            self.comm.Allgatherv(send, [recv, 3 * counts, 3 * np.concatenate(
                [[0], np.cumsum(counts)[:-1]]), MPI.DOUBLE])
        else:
            recv[:] = send
        self.contact_bytes += send.nbytes
        unpack_rows(recv, xc, rows[order])

    def _rebuild_contact(self) -> None:
        """Global failed set, fragment labels, contact surface and candidate pairs."""
        from mpi4py import MPI

        d = self.dom
        s = self.state
        pl = self.plan
        cs = pl.compute_slots
        mine = s.ids[cs[np.all(s.dmg[cs] >= 1.0, axis=1)]].astype(np.int64)
        counts = np.asarray(self.comm.allgather(int(mine.shape[0])), np.int64)
        failed = np.empty(int(counts.sum()), np.int64)
        if self.comm.Get_size() > 1:
            self.comm.Allgatherv(mine, [failed, counts, np.concatenate(
                [[0], np.cumsum(counts)[:-1]]), MPI.INT64_T])
        else:
            failed[:] = mine
        self.contact_bytes += mine.nbytes
        failed.sort()
        fa = d.iface_global[failed, :3]
        fb = d.iface_global[failed][:, [3, 5, 4]]
        faces = np.concatenate([d.surface_global, fa, fb])
        ftet = np.concatenate([d.surface_tet_global, d.iface_tets_global[failed, 0],
                               d.iface_tets_global[failed, 1]])
        cnodes = np.unique(faces)
        self._frag = self._labels_of(np.unique(ftet))
        fc = np.searchsorted(cnodes, faces)
        nc = cnodes.shape[0]
        xc = np.zeros((nc, 3))
        owner = d.part[cnodes % d.n_tets]
        self._allgatherv_rows(owner, cnodes, xc, np.arange(nc, dtype=np.int64))
        vc = np.zeros((nc, 3))  # velocities too: the contact friction spring (serial rule)
        self._allgatherv_rows(owner, cnodes, vc, np.arange(nc, dtype=np.int64), self.state.v)
        node_frag = self._frag[cnodes % d.n_tets]
        margin = 0.25 * self.h_median
        ext = xc[fc].max(axis=1) - xc[fc].min(axis=1)
        cell = float(ext.max()) + 2.0 * margin
        cn, cf = build_candidates(xc, fc, d.orig_global[faces], self._frag[ftet],
                                  np.arange(nc, dtype=np.int64), d.orig_global[cnodes],
                                  node_frag, cell, margin)
        active = np.unique(np.concatenate([cn, fc[cf].ravel()]))
        self._faces = np.ascontiguousarray(fc)
        # deepest penetration treated per face: half its tet's height (the serial rule)
        x0 = d.X_global[faces]
        a2 = np.linalg.norm(np.cross(x0[:, 1] - x0[:, 0], x0[:, 2] - x0[:, 0]), axis=1)
        self._dmax = np.minimum(0.5 * 3.0 * d.vol_global[ftet] / (0.5 * a2),
                                0.5 * self.h_median)
        self._cand = (cn, cf)
        # arming (the serial rule): keys of global node ids, identical on every rank
        keys = pair_keys(cnodes[cn], cf, d.surface_global.shape[0], failed, d.n_interfaces)
        self._armed = carry_armed(self._keys, self._armed, keys)
        self._ut = carry_rows(self._keys, self._ut, keys)
        self._keys = keys
        self._arm_tol = ARM_TOLERANCE * margin
        self._xc, self._vc, self._fc = xc, vc, np.zeros((nc, 3))
        self._active = active
        self._active_g = cnodes[active]
        self._active_owner = owner[active]
        own = self._active_owner == self.rank
        self._active_own_c = active[own]
        self._active_own_l = d.local_of(self._active_g[own])
        self._fresh = True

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
        neighbours across unfailed halo interfaces (8 B per halo interface and round,
        one 1-byte Allreduce per round) until no label changes; the rounds are bounded by
        the number of partitions a fragment crosses. The failed state of a halo interface
        comes from its owner (1 B per halo interface, once).
        """
        from mpi4py import MPI

        pl = self.plan
        s = self.state
        comm = self.comm
        n_l = pl.tets.shape[0]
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
        reqs, fl_recv = [], []
        for pi, q in enumerate(pl.neighbours.tolist()):
            sl, _ = links[pi]
            mine = np.asarray(failed[sl], np.uint8)
            theirs = np.empty_like(mine)
            reqs.append(comm.Irecv(theirs, source=q, tag=TAG_FORCE + 10))
            reqs.append(comm.Isend(mine, dest=q, tag=TAG_FORCE + 10))
            fl_recv.append((mine, theirs, sl))
        MPI.Request.Waitall(reqs)
        open_links = []
        for mine, theirs, sl in fl_recv:
            owned_here = np.isin(sl, pl.halo_slots)
            fl = np.where(owned_here, mine, theirs).astype(bool)
            open_links.append(~fl)
        while True:
            reqs, bufs = [], []
            for pi, q in enumerate(pl.neighbours.tolist()):
                _, tpos = links[pi]
                out = label[comp[tpos]] if tpos.size else np.zeros(0, np.int64)
                inn = np.empty_like(out)
                reqs.append(comm.Irecv(inn, source=q, tag=TAG_FORCE + 11))
                reqs.append(comm.Isend(out, dest=q, tag=TAG_FORCE + 11))
                bufs.append((out, inn))
            MPI.Request.Waitall(reqs)
            changed = False
            for pi in range(len(bufs)):
                _, tpos = links[pi]
                _, inn = bufs[pi]
                ok = open_links[pi]
                c = comp[tpos[ok]]
                lower = inn[ok] < label[c]
                if lower.any():
                    np.minimum.at(label, c[lower], inn[ok][lower])
                    changed = True
            if not comm.allreduce(changed, op=MPI.LOR):
                break
        return label[comp] if n_l else np.zeros(0, np.int64)

    def _labels_of(self, tets: np.ndarray) -> np.ndarray:
        """(t,) array holding the fragment roots of the global ``tets`` (same on every
        rank; other entries −1): fragment_roots + one Allgatherv of those tets' labels."""
        from mpi4py import MPI

        d = self.dom
        roots = self.fragment_roots()
        owner = d.part[tets]
        order = np.argsort(owner, kind="stable")
        counts = np.bincount(owner, minlength=self.comm.Get_size()).astype(np.int64)
        mine = roots[d.tet_pos[tets[owner == self.rank]]].astype(np.int64)
        got = np.empty(tets.shape[0], np.int64)
        if self.comm.Get_size() > 1:
            self.comm.Allgatherv(mine, [got, counts, np.concatenate(
                [[0], np.cumsum(counts)[:-1]]), MPI.INT64_T])
        else:
            got[:] = mine
        self.contact_bytes += mine.nbytes
        out = np.full(d.n_tets, -1, np.int64)
        out[tets[order]] = got
        return out

    def contact_phase(self) -> None:
        """Fragment contact on the replicated contact surface (nothing before a failure)."""
        if not self.contact_on:
            return
        rb = self.scene.contact.rebuild_every
        if (self.step_index - self.contact_step) % rb == 0:
            self._rebuild_contact()
        if not self._fresh:  # positions of the nodes of candidate pairs, every step
            self._allgatherv_rows(self._active_owner, self._active_g, self._xc, self._active)
            self._allgatherv_rows(self._active_owner, self._active_g, self._vc, self._active,
                                  self.state.v)
        self._fresh = False
        cn, cf = self._cand
        zero_rows(self._fc, self._active)
        e, _, dfc = contact_forces_friction(
            self._xc, self._vc, self._faces, cn, cf, self.kc, self._dmax, self._armed,
            self._arm_tol, self.scene.contact.friction, self.dt, self._ut, self._fc)
        add_mapped(self.state.f, self._fc, self._active_own_l, self._active_own_c)
        # computed identically on every rank: counted once (rank 0) in the global sums
        self.ledger.contact_penalty = e if self.rank == 0 else 0.0
        if self.rank == 0:
            self.ledger.friction += dfc

    # ---- global views -------------------------------------------------------------
    def global_ledger(self) -> EnergyLedger:
        """The energy ledger of the whole grain (collective: SUM over ranks)."""
        from mpi4py import MPI

        led = self.ledger
        loc = np.array([getattr(led, k) for k in _SUMMED])
        out = np.zeros_like(loc)
        self.comm.Allreduce(loc, out, op=MPI.SUM)
        g = EnergyLedger(**{k: float(v) for k, v in zip(_SUMMED, out, strict=True)})
        g.platen_work = led.platen_work
        g.initial = led.initial
        assert set(FIELDS) == set(_SUMMED) | {"platen_work"}
        return g

    def check(self) -> None:
        """Collective: SimulationError on every rank on NaN, inverted tet or energy blow-up."""
        from mpi4py import MPI

        led = self.global_ledger()
        s = self.state
        if not np.isfinite(led.kinetic + led.strain + led.interface_elastic):
            raise SimulationError(f"step {self.step_index}: non-finite energy (unstable dt?)")
        jl = min_det_f(s.x, s.tets, s.vol) if s.n_tets else np.inf
        jmin = self.comm.allreduce(float(jl), op=MPI.MIN)
        if jmin <= 0.0:
            raise SimulationError(f"step {self.step_index}: inverted tetrahedron (J = {jmin:.3g})")
        out = self.scene.output
        if led.supplied() > self._energy_floor and abs(led.balance()) > (
                out.energy_tolerance * led.supplied()):
            raise SimulationError(
                f"step {self.step_index}: energy balance error {led.balance_error():.3%} of the "
                f"energy supplied exceeds output.energy_tolerance = {out.energy_tolerance:g} "
                f"({led.as_dict()}); lower timestep.safety or the penalties")

    def gather_damage(self, root: int = 0):
        """(i, 3) global damage on ``root`` (None elsewhere): Gatherv of the owned slots."""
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

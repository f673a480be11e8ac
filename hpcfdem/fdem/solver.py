"""The time loop of one crushing run, and the step written in phases.

``Stepper.step()`` interleaves the physics with the messages of its decomposition (no-ops
on one process, :mod:`hpcfdem.fdem.decomposition`)::

    post receives            decomposition: ghost positions, returned halo forces
    send positions           decomposition: x of the nodes the neighbours read
    tet_phase()              f = f_tet(x, v)               (overwrites f)
    interface_phase(interior)  f += f_coh, interior interfaces        ← messages in flight
    wait positions           decomposition: ghost rows of x
    interface_phase(halo)    f += f_coh, halo-compute interfaces
    send halo forces, gather early, wait halo forces, gather late     (decomposition)
    platen_phase()           f += platen penalty + friction
    reduce_phase()           the grain's platen forces and failure count
    contact_phase()          f += fragment contact          (only after the first failure)
    integrate()              leapfrog, energies, platen advance

Measurement lives in hooks (``on_start / on_record / on_end`` methods, each optional)
called by :func:`run`; the loop itself only keeps the force curve and the ledger.

Public
------
prepare_mesh(scene, mesh=None) -> TetMesh        normalised, jittered, Morton-ordered grain
Stepper(state, scene, mesh=None, decomposition=None)   the phases, the ledger, the platens
PairTable(state, cohesive)                       the interfaces of the split phase
CrushResult                                      what a run returns
run(stepper, max_steps=None, hooks=()) -> CrushResult | None   (on the root process)
run_steps(stepper, max_steps, ledger, hooks=(), barrier=None) -> StepHistory   the loop
phase_timers(stepper)                            with-block: per-phase wall clocks on
build_stepper(scene, mesh=None, comm=None, partition="auto") -> Stepper
crush(scene, mesh=None, hooks=(), max_steps=None, comm=None) -> CrushResult   one call
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import HpcfdemError, SimulationError
from ..meshing.cohesive import conforming_topology, split_for_cohesion
from ..meshing.ordering import morton_order, reorder_tets
from ..meshing.perturb import jitter_interior
from ..meshing.tets import TetMesh, load_grain_mesh, mesh_surface, normalise_grain
from ..parallel.partition import DEFAULT_PARTITION
from .cohesive_law import fast_path_bounds, law_constants
from .contact import (
    ARM_TOLERANCE,
    SIDE_TOLERANCE,
    build_candidates,
    carry_armed,
    carry_rows,
    contact_forces_friction,
    pair_keys,
    platen_candidates,
    platen_forces,
)
from .damping import apply_relative_damping
from .decomposition.serial import SerialDecomposition
from .energy import EnergyLedger, alarm_floor
from .inertia import kinetic_masses, scale_pair_modes, scaled_inertia_forces
from .kernels_integrate import leapfrog_split
from .kernels_interfaces import (
    interface_forces,
    linear_pair_forces,
    merge_active,
    merge_new,
    take_flagged,
)
from .kernels_slots import (
    interface_forces_blocks,
    linear_pair_forces_slots,
    pair_list_forces_slots,
)
from .kernels_tets import min_det_f, tet_cauchy_stress, tet_forces, tet_forces_split, von_mises
from .results import CrushResult, crush_result, initial_stiffness  # noqa: F401
from .scene import Scene
from .state import State, build_state
from .timestep import lame


def prepare_mesh(scene: Scene, mesh=None) -> TetMesh:
    """The grain of ``scene`` as a normalised TetMesh.

    ``mesh`` may be None (use ``scene.grain.mesh``), a path (tet or surface mesh file), a
    :class:`~hpcfdem.shapes.surface.Surface` (meshed with gmsh) or a TetMesh. Then the
    interior nodes are jittered by ``grain.jitter`` with ``grain.seed``
    (:func:`~hpcfdem.meshing.perturb.jitter_interior`; 0: the mesh as normalised) and
    the tets put in Morton order.
    """
    g = scene.grain
    d_eq = g.equivalent_diameter if g.equivalent_diameter > 0 else None
    if mesh is None:
        mesh = g.mesh
    if isinstance(mesh, (str, Path)):
        tm = load_grain_mesh(mesh, d_eq, g.orient, g.size_factor)
    elif isinstance(mesh, TetMesh):
        tm = normalise_grain(mesh, d_eq, g.orient)
    else:  # a Surface
        tm = normalise_grain(mesh_surface(mesh, size_factor=g.size_factor), d_eq, g.orient)
    # after normalising: the jitter keeps the solid's region, so its scale and axes hold
    tm = jitter_interior(tm, g.jitter, g.seed)
    if g.morton:
        tm = reorder_tets(tm, morton_order(tm))
    return tm


class _ActiveSubset:
    """The active interfaces among one ascending interface list (a rank's interior or
    halo slots), kept up to date as interfaces are activated: a rebuild from lim costs a
    pass over the whole list, and activations come every few steps in the early crush.

    ids : the list; member : (i,) bool, its interfaces; buf : (len(ids),) uint32, the
    subset's room (it never holds more than the list); active : the view buf[:a]."""

    def __init__(self, ids: np.ndarray, lim: np.ndarray):
        self.ids = ids
        self.member = np.zeros(lim.size, bool)
        self.member[ids] = True
        act = ids[lim[ids] < 0.0]
        self.buf = np.empty(ids.size, np.uint32)
        self.buf[: act.size] = act
        self.active = self.buf[: act.size]


class PairTable:
    """The interfaces of the split interface phase, as flat arrays.

    nodes : (i, 6) uint32 node ids, side A's three then side B's (``state.iface``
    unsigned: the kernels index with it, and a signed index costs a wrap-around test per
    access); wk : (i,) A₀/3 · K [N/m];
    lim : (i,) (σ_min/K)² [m²], −1 once the interface is *active* (computed by the full
    law every step from then on: it has damage, or a pair left the linear range and the
    normal-based test could not show that it cannot initiate); stiff : (i,) K [Pa/m],
    sig_n [Pa], tau_min2 [Pa²]: that test's data; viol : (i rounded up to 8,) uint8 bit
    masks of the pairs the linear kernel handed over; active : (a,) uint32 sorted
    active interface ids.

    Built from the damage at the first split interface phase; from then on only the
    kernels change the damage. Code that edits ``state.dmg`` of a running stepper must call
    :meth:`Stepper.reset_interfaces` (a damaged interface must never take the linear path).
    """

    def __init__(self, state: State, cohesive):
        if max(state.n_nodes, 3 * state.n_interfaces) >= 2**32:
            raise ValueError(f"{state.n_nodes} nodes, {state.n_interfaces} interfaces: "
                             "beyond the uint32 ids of the interface kernels")
        sig_t, smin, tmin = fast_path_bounds(cohesive)
        self.nodes = np.ascontiguousarray(state.iface, np.uint32)
        self.wk = state.area / 3.0 * state.stiff
        self.lim = (smin / state.stiff) ** 2
        self.stiff = state.stiff
        self.sig_n = float(sig_t)
        self.tau_min2 = float(tmin) ** 2
        self.viol = np.zeros(-(-state.n_interfaces // 8) * 8, np.uint8)  # 8-byte words
        # the active list and the hand-over lists live in buffers: no allocation per step
        self._active_buf = np.empty(state.n_interfaces, np.uint32)
        self.active = self._active_buf[:0]
        self._flag_q = np.empty(64, np.uint32)
        self._flag_pairs = np.empty(3 * 64, np.uint32)
        self._active_in: dict = {}
        self.activate(np.flatnonzero(np.any(state.dmg > 0.0, axis=1)))

    def activate(self, ids: np.ndarray) -> None:
        """Move interfaces ``ids`` (ascending, unique) to the full law for good."""
        if ids.size:
            for sub in self._active_in.values():  # before merge_active marks them active
                sub.active = sub.buf[: merge_new(sub.buf, sub.active.size, ids, self.lim,
                                                 sub.member)]
            n = merge_active(self._active_buf, self.active.size, ids, self.lim)
            self.active = self._active_buf[:n]

    def active_in(self, ids: np.ndarray) -> np.ndarray:
        """The active interfaces among the ascending list ``ids`` (kept per list: a view
        that the next activation replaces)."""
        sub = self._active_in.get(id(ids))
        if sub is None or sub.ids is not ids:
            sub = _ActiveSubset(ids, self.lim)
            self._active_in[id(ids)] = sub
        return sub.active

    def handed_over(self) -> tuple[np.ndarray, np.ndarray]:
        """(interfaces flagged by the linear kernel, their flagged pairs 3 i + k, sorted);
        clears the flags. Views of buffers that the next call overwrites."""
        while True:
            nq, npairs = take_flagged(self.viol, self._flag_q, self._flag_pairs)
            if nq >= 0:
                return self._flag_q[:nq], self._flag_pairs[:npairs]
            m = min(2 * self._flag_q.size, self.viol.size)  # grows once or twice per run
            self._flag_q = np.empty(m, np.uint32)
            self._flag_pairs = np.empty(3 * m, np.uint32)

    def nbytes(self) -> int:
        """Bytes held by the table's arrays."""
        return int(self.nodes.nbytes + self.wk.nbytes + self.lim.nbytes
                   + self.viol.nbytes + self._active_buf.nbytes + self._flag_q.nbytes
                   + self._flag_pairs.nbytes
                   + sum(sub.buf.nbytes + sub.member.nbytes
                         for sub in self._active_in.values()))


def _first_mode_omega(material, length: float) -> float:
    """ω₁ ≈ π √(E/ρ) / L of the grain's axial mode [rad/s] (for mass damping)."""
    return float(np.pi * np.sqrt(material.E / material.rho) / length)


class Stepper:
    """The explicit step of one grain, split into phases (see the module docstring).

    ``decomposition`` owns what differs between one process and many ranks: the halo
    messages, the reductions, ownership, fragment labels and the contact surface
    (default: :class:`~hpcfdem.fdem.decomposition.serial.SerialDecomposition`, the whole
    grain here). Every global quantity (dt, damping coefficients, contact stiffness, the
    alarm floor) is computed once, here, from the decomposition's global figures.

    Attributes the hooks read: state, scene, decomposition, dt, dt_info, ledger (this
    process's sums; :meth:`global_ledger` the grain's), step_index, disp (top platen
    travel [m]), f_top, f_bot (platen forces on the grain [N], ≥ 0, global), contact_on,
    failed_pairs (node pairs with D = 1, global).
    """

    def __init__(self, state: State, scene: Scene, mesh: TetMesh | None = None,
                 decomposition=None):
        self.state = state
        self.scene = scene
        self.mesh = mesh
        d = decomposition if decomposition is not None else SerialDecomposition(state)
        d.validate(scene)
        self.decomposition = d
        mat = scene.material
        self.lam, self.mu = lame(mat)
        self.law = law_constants(scene.cohesive)  # the interface law's constants
        self.h_median = d.h_median
        self.kc = scene.contact.penalty_factor * mat.E * self.h_median
        use_contact = scene.contact.enabled and d.n_interfaces > 0
        self.dt_info = d.stable_time_step(mat, scene.damping.element_ratio,
                                          scene.timestep.safety, scene.timestep.dt,
                                          self.kc if use_contact else 0.0)
        self.dt = self.dt_info.dt
        self.beta = 2.0 * scene.damping.element_ratio / self.dt_info.omega_max
        self.alpha = 2.0 * scene.damping.mass_ratio * _first_mode_omega(mat, d.height)
        p = scene.platens
        self.d_step = p.velocity * self.dt if p.velocity > 0 else p.step_displacement
        self.z_top0 = state.z_top
        self.ledger = EnergyLedger()
        self.ledger.initial = d.initial_energy(self.lam, self.mu)
        self._energy_floor = alarm_floor(scene, d.volume)
        self._ut = np.zeros((0, 3))  # tangential springs of the fragment contact pairs
        self.step_index = 0
        self.disp = 0.0
        self.f_top = 0.0
        self.f_bot = 0.0
        self._f_top_prev = 0.0
        self._newf = 0  # node pairs that failed in this step on this process
        self.contact_on = False
        self.contact_step = -1
        self.failed_pairs = 0
        self._use_contact = use_contact
        self._cand = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._keys = np.zeros(0, np.int64)  # stable pair keys (contact.pair_keys)
        self._armed = np.zeros(0, np.uint8)  # pairs allowed to push (contact: arming)
        self._arm_tol = 0.0
        self._side_tol = 0.0
        self._faces = np.zeros((0, 3), np.int64)
        self._frag = None
        self._contact = None  # the decomposition's contact surface (at each rebuild)
        self._p_visc = 0.0
        self._pnodes = np.zeros(0, np.int64)  # nodes near a platen (platen_phase)
        self._platen_next = 0
        self.max_penetration = 0.0  # deepest node penetration into a platen so far [m]
        self.aborted_reason = ""  # set by run(): why the alarm stopped the run, if it did
        self.first_failure: dict | None = None  # where the first interfaces failed (_where)
        self._clusters = d.clusters()  # the mass-scaled vertex clusters (fdem.inertia)
        self._F_cl = np.zeros((self._clusters.n_clusters, 3))
        self._kmass = kinetic_masses(state)
        self._pairs: PairTable | None = None  # built at the first split interface phase
        self._law: tuple | None = None  # the full law's arguments (_law_args)
        if not state.shared and not np.array_equal(state.tets[:, 1:2] - state.tets[:, :1],
                                                    np.full((state.n_tets, 1), state.n_tets)):
            raise SimulationError("split state: tets must be numbered vertex-major "
                                  "(node j·t + k is vertex j of tet k)")
        self.timers = {k: 0.0 for k in _FINE_PHASES}
        self.timing = False
        self.clock = time.perf_counter  # phase timer clock (the bench may use CPU time)

    # ---- phases -------------------------------------------------------------------
    def tet_phase(self) -> None:
        """Tet internal forces (overwrites f) and the strain energy."""
        s = self.state
        if s.shared:
            s.f[:] = 0.0
            w, p = tet_forces(s.x, s.v, s.tets, s.bmat, s.vol, self.lam, self.mu, self.beta,
                              True, s.f)
        else:
            w, p = tet_forces_split(s.x.T, s.v.T, s.bmat.T, s.vol, self.lam, self.mu,
                                    self.beta, s.f.T)
        self.ledger.strain = w
        self._p_visc = p

    def interface_phase(self, ids: np.ndarray | None = None, accumulate: bool = False) -> None:
        """Cohesive forces added into f by the split phase (linear pairs, active
        interfaces, pairs handed over in this step): of every interface of this process
        (``ids`` None: the streaming kernel), or of the ascending interface (slot) list
        ``ids``, delivered as the decomposition says (:meth:`_split_slots`).

        The interface energy is overwritten, or added to with ``accumulate`` (the halo
        list after the interior one); failed pairs count towards the step's reduction.
        """
        s = self.state
        if ids is None:
            ids = self.decomposition.computed
        if s.n_interfaces == 0 or (ids is not None and ids.shape[0] == 0):
            if not accumulate:
                self.ledger.interface_elastic = 0.0
            return
        if ids is None:
            e, dfr, dfc, newf = self._interfaces_split()
        else:
            e, dfr, dfc, newf = self._split_slots(ids)
        self._add_interface_work(e, dfr, dfc, newf, accumulate)

    def full_law_phase(self, ids: np.ndarray, accumulate: bool = False) -> None:
        """The full law of every interface in ``ids`` (the reference the split phase is
        tested against: the same forces to round-off)."""
        s = self.state
        e, dfr, dfc, newf = interface_forces(
            s.x, s.iface, ids, s.area, s.stiff, s.frame_w, self.law, s.dmg, s.slip, s.f)
        self._add_interface_work(e, dfr, dfc, newf, accumulate)

    def _add_interface_work(self, e, dfr, dfc, newf, accumulate) -> None:
        led = self.ledger
        led.interface_elastic = led.interface_elastic + e if accumulate else e
        led.fracture += dfr
        led.friction += dfc
        self._newf += newf

    def reset_interfaces(self) -> None:
        """Rebuild the interface table from the current damage (after editing state.dmg)."""
        self._pairs = None
        self._law = None

    def _law_args(self) -> tuple:
        """The arguments the full law's kernels share after the geometry, built once."""
        if self._law is None:
            s = self.state
            self._law = (s.frame_w, self.law, s.dmg, s.slip, *self.decomposition.delivery(),
                         s.f)
        return self._law

    def _table(self) -> PairTable:
        if self._pairs is None:
            self._pairs = PairTable(self.state, self.scene.cohesive)
        return self._pairs

    def _full_law_phase(self, pt: PairTable, active: np.ndarray, nv: int, e: float):
        """After a linear kernel (energy e, nv interfaces flagged): the full law on the
        active interfaces ``active``, then on the pairs handed over in this step, which
        become active. Returns (elastic energy, fracture and friction dissipation [J],
        pairs that reached D = 1)."""
        s = self.state
        law = self._law_args()
        dfr = dfc = 0.0
        newf = 0
        if active.size:
            e2, dfr, dfc, newf = interface_forces_blocks(s.x, pt.nodes, active, s.area,
                                                        s.stiff, *law, 1.0)
            e += e2
        if nv:
            flagged, pairs = pt.handed_over()
            e3, dfr3, dfc3, newf3 = pair_list_forces_slots(s.x, pt.nodes, pairs, s.area,
                                                           s.stiff, *law)
            e += e3
            dfr += dfr3
            dfc += dfc3
            newf += newf3
            pt.activate(flagged)
        return e, dfr, dfc, newf

    def _interfaces_split(self):
        """Every interface in two kernels: intact pairs in their linear range pair by pair
        (:func:`linear_pair_forces`, a stream over the interfaces), the *active* interfaces and
        the pairs that just left the linear range by the full law. The same forces as
        the full law on every interface, to round-off (K Δ against its decomposition in
        the frame)."""
        s = self.state
        pt = self._table()
        e, nv = linear_pair_forces(s.x.T, pt.nodes, pt.wk, pt.lim, pt.stiff, pt.sig_n,
                                   pt.tau_min2, s.f.T, pt.viol)
        return self._full_law_phase(pt, pt.active, nv, e)

    def _split_slots(self, slots: np.ndarray):
        """The three kernels of the split phase on one ascending slot list, forces
        delivered straight into f for direct nodes and into the decomposition's rows of
        F (with their category) for the others."""
        s = self.state
        pt = self._table()
        frow, F, direct = self.decomposition.delivery()
        e, nv = linear_pair_forces_slots(s.x, pt.nodes, pt.wk, pt.lim, pt.stiff, pt.sig_n,
                                         pt.tau_min2, slots, frow, F, direct, s.f, pt.viol)
        return self._full_law_phase(pt, pt.active_in(slots), nv, e)

    def platen_phase(self) -> None:
        """Platen penalty and friction on every node near a platen (this process's forces).

        The candidates are this process's owned nodes within a margin of a platen plane,
        rebuilt every ``contact.rebuild_every`` steps; the margin covers twice the travel
        of the platen and of the fastest node in that time, so no node reaches a platen
        unseen."""
        s = self.state
        p = self.scene.platens
        if self.step_index >= self._platen_next:
            self._rebuild_platen_candidates()
        fb, ft, e, dfc, g = platen_forces(s.x, s.v, self._pnodes, s.kp, s.z_bot, s.z_top,
                                          p.friction, self.dt, s.ut, s.f)
        self.f_bot, self.f_top = fb, ft
        self.ledger.platen_penalty = e
        self.ledger.friction += dfc
        if g > self.max_penetration:
            self.max_penetration = g

    def _rebuild_platen_candidates(self) -> None:
        s = self.state
        n = self.decomposition.n_owned_nodes
        every = self.scene.contact.rebuild_every
        vz = float(np.abs(s.v[:n, 2]).max()) if n else 0.0
        margin = 2.0 * every * (abs(self.d_step) + vz * self.dt) + 1e-3 * self.h_median
        self._pnodes = platen_candidates(s.x, n, s.z_bot, s.z_top, margin)
        self._platen_next = self.step_index + every

    def reduce_phase(self) -> None:
        """The grain's platen forces and newly failed pairs (switches contact on, on every
        process at once)."""
        self.f_bot, self.f_top, newf = self.decomposition.reduce_step(self.f_bot, self.f_top,
                                                                      self._newf)
        self._newf = 0
        if newf:
            self.failed_pairs += newf
            if self._use_contact and not self.contact_on:
                self.contact_on = True
                self.contact_step = self.step_index

    def _rebuild_contact(self) -> None:
        """The contact surface (grain surface + both faces of every failed interface),
        the fragment labels and the candidate pairs (contact.build_candidates)."""
        d = self.decomposition
        failed = d.failed_interfaces()
        if self.first_failure is None and failed.size:
            self.first_failure = self._where(failed)
        fa = d.iface_global[failed, :3]
        fb = d.iface_global[failed][:, [3, 5, 4]]
        faces = np.concatenate([d.surface_global, fa, fb])
        ftet = np.concatenate([d.surface_tet_global, d.iface_tets_global[failed, 0],
                               d.iface_tets_global[failed, 1]])
        cnodes = np.unique(faces)
        self._frag = d.fragment_labels_at(np.unique(ftet))
        view = d.contact_view(faces, cnodes, self.dt)
        node_frag = self._frag[cnodes % d.n_tets]
        margin = 0.25 * self.h_median
        xf = view.x[view.faces]
        ext = xf.max(axis=1) - xf.min(axis=1)
        cell = float(ext.max()) + 2.0 * margin
        cn, cf = build_candidates(view.x, view.faces, d.orig_global[faces], self._frag[ftet],
                                  view.nodes, d.orig_global[cnodes], node_frag, cell, margin)
        view.set_pairs(cn, cf)
        self._contact = view
        self._faces = view.faces
        # deepest penetration treated per face: half its tet's height
        x0 = d.X_global[faces]
        a2 = np.linalg.norm(np.cross(x0[:, 1] - x0[:, 0], x0[:, 2] - x0[:, 0]), axis=1)
        self._dmax = np.minimum(0.5 * 3.0 * d.vol_global[ftet] / (0.5 * a2),
                                0.5 * self.h_median)
        self._cand = (cn, cf)
        # arming: pairs keep their flag over the rebuild; new ones must come from outside
        keys = pair_keys(view.to_global(cn), cf, d.surface_global.shape[0], failed,
                         d.n_interfaces)
        self._armed = carry_armed(self._keys, self._armed, keys)
        self._ut = carry_rows(self._keys, self._ut, keys)
        self._keys = keys
        self._arm_tol = ARM_TOLERANCE * margin
        self._side_tol = SIDE_TOLERANCE * margin

    def _where(self, failed: np.ndarray) -> dict:
        """Where the interfaces ``failed`` (global ids) lie in the reference grain, in grain
        radii R = (3V/4π)^⅓: distance of their centroids from the loading axis (the z line
        through the grain's centroid) and from the nearer platen; with the step."""
        d = self.decomposition
        X = d.X_global
        c = X[d.iface_global[failed, :3]].mean(axis=1)
        R = (3.0 * d.volume / (4.0 * np.pi)) ** (1.0 / 3.0)
        xc = X.mean(axis=0)
        r_axis = np.hypot(c[:, 0] - xc[0], c[:, 1] - xc[1]) / R
        z0, z1 = float(X[:, 2].min()), float(X[:, 2].max())
        d_plat = np.minimum(c[:, 2] - z0, z1 - c[:, 2]) / R
        return {"step": int(self.step_index), "disp_m": float(self.disp),
                "interfaces": int(failed.size),
                "axis_distance_R": [float(r_axis.min()), float(np.median(r_axis))],
                "platen_distance_R": [float(d_plat.min()), float(np.median(d_plat))]}

    def n_fragments_now(self) -> int:
        """Fragments at the last contact rebuild (1 before the first failure; the labels
        of the contact surface's tets, the same on every process)."""
        if self._frag is None:
            return 1
        lab = self._frag[self._frag >= 0]  # a decomposed run labels the surface tets only
        return int(np.unique(lab).size)

    def contact_phase(self) -> None:
        """Fragment contact (nothing before the first failure)."""
        if not self.contact_on:
            return
        rb = self.scene.contact.rebuild_every
        if (self.step_index - self.contact_step) % rb == 0:
            self._rebuild_contact()
        view = self._contact
        view.refresh()
        view.clear()
        cn, cf = self._cand
        e, _, dfc = contact_forces_friction(
            view.x, view.v, self._faces, cn, cf, self.kc, self._dmax, self._armed,
            self._arm_tol, self._side_tol, self.scene.contact.friction, self.dt, self._ut,
            view.f)
        view.deliver()
        # a replicated contact surface is computed alike everywhere: counted once
        self.ledger.contact_penalty = e if view.counts_energy else 0.0
        if view.counts_energy:
            self.ledger.friction += dfc

    def inertia_phase(self) -> tuple[float, float]:
        """f → M_c M⁻¹ f on the mass-scaled vertex clusters (fdem.inertia), with the
        momentum terms of the kinetic energy and mass damping (0, 0 without scaling)."""
        cl = self._clusters
        if cl.n_clusters == 0:
            return 0.0, 0.0
        s = self.state
        fr = self.decomposition.remote_copy_forces(s.f)
        return scaled_inertia_forces(s.f.T, fr, s.mass, cl.node_cluster, cl.beta, cl.mass,
                                     cl.counted, cl.momentum, cl.split, cl.split_ids,
                                     cl.ptr, cl.rows, self._F_cl, self.dt, self.alpha)

    def integrate(self) -> None:
        """Leapfrog update (of the mass-scaled forces), dissipation and platen work, then
        advance the top platen."""
        s = self.state
        led = self.ledger
        dke, ddamp = self.inertia_phase()
        ke, dmass = leapfrog_split(s.x.T, s.v.T, s.f.T, s.inv_m, self._kmass, self.dt,
                                   self.alpha)
        led.kinetic = ke + dke
        led.damping += dmass + ddamp + self._p_visc * self.dt
        if self.step_index > 0:
            led.platen_work += 0.5 * (self._f_top_prev + self.f_top) * self.d_step
        self._f_top_prev = self.f_top
        s.z_top -= self.d_step
        self.step_index += 1
        self.disp = self.z_top0 - s.z_top

    def step(self) -> None:
        """One full step: every phase in order (force at the current platen position);
        with ``timing`` the wall (or ``clock``) time of each phase is added to ``timers``."""
        d = self.decomposition
        s = self.state
        clk = self.clock if self.timing else _no_clock
        t0 = clk()
        # post receives: ghost positions and returned halo forces from every neighbour
        d.post_receives()
        # pack and send the positions of our nodes that the neighbours' halo interfaces read
        d.send_positions(s.x)
        # interior forces: tets (overwrite f) and interior interfaces, messages in flight
        self.tet_phase()
        t1 = clk()
        self.interface_phase(d.interior)
        t2 = clk()
        # wait for the ghost positions
        d.wait_positions(s.x)
        t3 = clk()
        # halo interfaces (computed here; ghost rows are ordinary rows of x)
        if d.halo is not None:
            self.interface_phase(d.halo, accumulate=True)
        # send the halo forces back to the ranks that own those nodes
        d.send_halo_forces()
        t4 = clk()
        # gather the boundary nodes that wait for no received force, while forces travel
        d.gather_early(s.f)
        t5 = clk()
        # wait for the returned halo forces
        d.wait_halo_forces()
        t6 = clk()
        # gather the remaining boundary nodes (every node in global interface order)
        d.gather_late(s.f)
        t7 = clk()
        self.platen_phase()
        t8 = clk()
        # the grain's platen forces and failure count
        self.reduce_phase()
        t9 = clk()
        self.contact_phase()
        apply_relative_damping(self)  # nothing unless damping.relative_ratio > 0
        t10 = clk()
        # leapfrog, dissipation, platen work and advance
        self.integrate()
        if self.timing:
            t11 = clk()
            t = self.timers
            t["tets"] += t1 - t0
            t["interfaces"] += t2 - t1
            t["halo_wait"] += (t3 - t2) + (t6 - t5)
            t["halo_compute"] += t4 - t3
            t["gather"] += (t5 - t4) + (t7 - t6)
            t["platens"] += t8 - t7
            t["reduce"] += t9 - t8
            t["contact"] += t10 - t9
            t["integrate"] += t11 - t10

    def phase_report(self, timers: dict | None = None) -> dict:
        """Seconds per phase under the decomposition's names (``timers``: default the
        stepper's fine phase timers)."""
        t = self.timers if timers is None else timers
        return {name: float(sum(t[k] for k in parts))
                for name, parts in self.decomposition.phases.items()}

    def global_ledger(self) -> EnergyLedger:
        """The energy ledger of the whole grain (collective in a decomposed run)."""
        return self.decomposition.sum_ledger(self.ledger)

    def check(self) -> None:
        """Stop with SimulationError on NaN, an inverted tet or an energy blow-up
        (collective in a decomposed run: every process raises)."""
        d = self.decomposition
        led = self.global_ledger()
        s = self.state
        if not np.isfinite(led.kinetic + led.strain + led.interface_elastic):
            raise SimulationError(f"step {self.step_index}: non-finite energy (unstable dt?)")
        jmin = d.min(min_det_f(s.x, s.tets, s.vol) if s.n_tets else np.inf)
        if jmin <= 0.0:
            raise SimulationError(f"step {self.step_index}: inverted tetrahedron (J = {jmin:.3g})")
        out = self.scene.output
        if led.supplied() > self._energy_floor and abs(led.balance()) > (
                out.energy_tolerance * led.supplied()):
            raise SimulationError(
                f"step {self.step_index}: energy balance error {led.balance_error():.3%} of the "
                f"energy supplied exceeds output.energy_tolerance = {out.energy_tolerance:g} "
                f"({led.as_dict()}); lower timestep.safety or the penalties")

    def von_mises(self, x: np.ndarray | None = None) -> np.ndarray:
        """Von Mises stress per tet (t,) [Pa] at positions x (default: current)."""
        s = self.state
        sig = np.empty((s.n_tets, 6))
        tet_cauchy_stress(s.x if x is None else x, s.tets, s.bmat, s.vol, self.lam, self.mu,
                          sig)
        return von_mises(sig)

    def free(self) -> None:
        """Release what the decomposition holds (persistent messages), once, after the run."""
        self.decomposition.free()


# the step's phases, each timed on its own (Stepper.timers); the decomposition groups them
_FINE_PHASES = ("tets", "interfaces", "halo_wait", "halo_compute", "gather", "platens",
                "reduce", "contact", "integrate")


# x is kept for the fields at the peak when the mean platen force passes the kept one by
# this fraction: the fields belong to a step within 0.1 % of the peak force, and the copy
# of x is not made at every step of the rising curve
PEAK_KEEP = 1e-3


@dataclass
class StepHistory:
    """What the time loop keeps: per step (n_done,) platen travel [m] and forces [N], the
    record-step history ``rec`` (lists per key), x at the peak of the mean platen force
    (kept at step ``n_x_peak``, mean force ``f_x_peak`` [N]), the loop's wall time [s] on
    this process, the wall seconds per phase (``phase_s``), and ``status`` "ok" or
    "aborted" with the ``reason`` (the check's message) of a run stopped by its alarm."""

    disp: np.ndarray
    ftop: np.ndarray
    fbot: np.ndarray
    rec: dict
    x_peak: np.ndarray
    n_done: int
    wall: float
    phase_s: dict
    n_x_peak: int = 0
    f_x_peak: float = 0.0
    status: str = "ok"
    reason: str = ""


def run_steps(stepper, max_steps: int | None, ledger, hooks=(), barrier=None) -> StepHistory:
    """The time loop of one run, serial or over ranks: step to the scene's stop criterion
    (or ``max_steps``), keep the force curve, and at every ``output.record_every`` steps
    check the state, record ``ledger()`` (an EnergyLedger) and call the hooks'
    ``on_record(stepper)`` (a hook without one is skipped). ``barrier`` (a callable) runs
    before the clock starts. Phase timers are on for the loop (:func:`phase_timers`)."""
    recorders = [h.on_record for h in hooks if hasattr(h, "on_record")]
    sc = stepper.scene
    p = sc.platens
    n_max = int(np.ceil(p.max_displacement / stepper.d_step)) + 1
    if max_steps is not None:
        n_max = min(n_max, int(max_steps))
    every = sc.output.record_every
    disp = np.zeros(n_max)
    ftop = np.zeros(n_max)
    fbot = np.zeros(n_max)
    rec: dict[str, list] = {"step": [], "disp_m": [], "n_failed_pairs": []}
    for k in EnergyLedger().as_dict():
        rec[k] = []
    # the state at the peak of the mean platen force: x is kept whenever the force passes
    # the kept one by PEAK_KEEP (relative), so the fields belong to a step whose force is
    # within that fraction of the peak
    x_peak = stepper.state.x.copy()
    f_peak = -1.0
    f_kept = -1.0
    n_kept = 0
    n_peak = 0
    status, reason = "ok", ""
    with phase_timers(stepper) as timers:
        if barrier is not None:
            barrier()
        t0 = time.perf_counter()
        n_done = 0
        for n in range(n_max):
            d_now = stepper.disp
            stepper.step()
            disp[n] = d_now
            ftop[n] = stepper.f_top
            fbot[n] = stepper.f_bot
            n_done = n + 1
            f_mean = 0.5 * (stepper.f_top + stepper.f_bot)
            if f_mean > f_peak:
                f_peak = f_mean
                n_peak = n
                if f_mean > f_kept * (1.0 + PEAK_KEEP):
                    x_peak[:] = stepper.state.x
                    f_kept, n_kept = f_mean, n
            if n % every == 0 or n == n_max - 1:
                rec["step"].append(n)
                rec["disp_m"].append(d_now)
                rec["n_failed_pairs"].append(stepper.failed_pairs)
                for k, val in ledger().as_dict().items():
                    rec[k].append(val)
                try:
                    stepper.check()  # collective: every process stops at the same step
                except SimulationError as exc:
                    status, reason = "aborted", str(exc)
                    break
                for on_record in recorders:
                    on_record(stepper)
            if (p.stop_force_fraction > 0 and f_peak > 0 and n > n_peak
                    and f_mean < p.stop_force_fraction * f_peak):
                break
        wall = time.perf_counter() - t0
    return StepHistory(disp[:n_done], ftop[:n_done], fbot[:n_done], rec, x_peak, n_done, wall,
                       stepper.phase_report(timers), n_kept, f_kept, status, reason)


def run(stepper: Stepper, max_steps: int | None = None, hooks=()) -> CrushResult | None:
    """Run the time loop to the scene's stop criterion (or ``max_steps``); collective in a
    decomposed run. Returns the CrushResult on the root process (None elsewhere).

    Hooks: objects with optional ``on_start(stepper)``, ``on_record(stepper)`` (every
    ``output.record_every`` steps, on every process) and ``on_end(stepper, result)`` (on
    the root, with the result).
    """
    for h in hooks:
        getattr(h, "on_start", lambda s: None)(stepper)
    d = stepper.decomposition
    hist = run_steps(stepper, max_steps, stepper.global_ledger, hooks, d.barrier)
    stepper.aborted_reason = hist.reason  # known on every process (the check is collective)
    penetration = d.max(stepper.max_penetration)  # collective: before the root returns
    inputs = d.result_inputs(stepper, hist)
    if inputs is None:
        return None
    inputs["extra"].update(status=hist.status, reason=hist.reason,
                           von_mises_step=int(hist.n_x_peak),
                           von_mises_force_N=float(hist.f_x_peak),
                           max_platen_penetration_m=penetration,
                           first_failure=stepper.first_failure)
    res = crush_result(stepper, hist.disp, hist.ftop, hist.fbot, hist.rec, hist.n_done,
                       **inputs)
    for h in hooks:
        getattr(h, "on_end", lambda s, r: None)(stepper, res)
    return res


def _no_clock() -> float:
    return 0.0


@contextmanager
def phase_timers(stepper):
    """Per-phase wall clocks of ``stepper`` on, from zero, for the ``with`` block (a few
    clock reads per step: ~1 µs against a step of 0.1–20 ms); ``timing`` and ``clock``
    are restored after it, on an error too. Yields ``stepper.timers``."""
    was = stepper.timing, stepper.clock
    stepper.timing = True
    stepper.clock = time.perf_counter
    for k in stepper.timers:
        stepper.timers[k] = 0.0
    try:
        yield stepper.timers
    finally:
        stepper.timing, stepper.clock = was


def build_stepper(scene: Scene, mesh=None, comm=None,
                  partition: str = DEFAULT_PARTITION) -> Stepper:
    """Mesh → split topology → state → Stepper for ``scene``.

    ``comm`` None: the whole grain on this process. A communicator (any size, one rank
    included): collective; rank 0 prepares the mesh (a mesh error is raised on every
    rank), the tets are partitioned by ``partition`` (:mod:`hpcfdem.parallel.partition`)
    and each rank's Stepper holds its share in a
    :class:`~hpcfdem.fdem.decomposition.ranks.RankDecomposition`.
    """
    if comm is None:
        tm = prepare_mesh(scene, mesh)
        topo = split_for_cohesion(tm) if scene.cohesive.enabled else conforming_topology(tm)
        state = build_state(topo, scene.material, scene.cohesive, scene.platens)
        scale_pair_modes(state, scene)
        return Stepper(state, scene, tm)
    from .decomposition.ranks import RankDecomposition, decompose

    tm, err = None, None
    if comm.Get_rank() == 0:
        try:
            tm = prepare_mesh(scene, mesh)
        except HpcfdemError as exc:  # raised on every rank below, not left to hang them
            err = exc
    tm, err = comm.bcast((tm, err), root=0)
    if err is not None:
        raise err
    dom, stats = decompose(comm, scene, tm, partition)
    return Stepper(dom.state, scene, tm, RankDecomposition(comm, dom, stats))


def crush(scene: Scene, mesh=None, hooks=(), max_steps: int | None = None, comm=None,
          partition: str = DEFAULT_PARTITION, out_dir=None) -> CrushResult | None:
    """Crush one grain between platens: the API the campaign driver calls.

    Parameters
    ----------
    scene : Scene (see :mod:`hpcfdem.fdem.scene`)
    mesh : None (``scene.grain.mesh``), a file path, a Surface or a TetMesh
    hooks : measurement callbacks (see :func:`run`), e.g. output.SnapshotHook
    max_steps : cap on the number of steps (default: the scene's stop criterion)
    comm, partition : split the grain over the ranks of ``comm`` (see :func:`build_stepper`);
        collective, the result on rank 0 and None elsewhere
    out_dir : also write every output of the run there, as ``hpcfdem crush --out``
        (:func:`hpcfdem.fdem.output.write_crush_outputs`), aborted runs included
    """
    stepper = build_stepper(scene, mesh, comm, partition)
    try:
        result = run(stepper, max_steps=max_steps, hooks=hooks)
        if out_dir is not None:
            from .output import write_crush_outputs

            write_crush_outputs(result, stepper, out_dir, scene)
        return result
    finally:
        stepper.free()

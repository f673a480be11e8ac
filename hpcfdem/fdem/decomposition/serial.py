"""The trivial decomposition: the whole grain on one process.

Every hook of the step is a no-op or the identity: no halo, no messages, reductions of one
value, the local arrays are the global ones. :class:`~hpcfdem.fdem.solver.Stepper` holds
one of these unless it is given a :class:`~hpcfdem.fdem.decomposition.ranks.RankDecomposition`.

Public
------
SerialDecomposition(state)   the decomposition of a serial run
"""

from __future__ import annotations

import numpy as np

from ..energy import initial_energy
from ..fragments import fragment_labels
from ..inertia import serial_clusters
from ..timestep import inscribed_radii, stable_time_step

# what the summary reports as the time of each phase: the step's fine phases summed
# into the serial names (halo, gather and reduce are no-ops on one process)
SERIAL_PHASES = {"tets": ("tets",), "interfaces": ("interfaces",), "platens": ("platens",),
                 "contact": ("contact",), "integrate": ("integrate",)}


class SerialDecomposition:
    """One process holds every tet, node and interface (``nranks`` = 1).

    Global quantities come from the state itself: ``h_median`` (median regular-tet edge
    from the inscribed radii [m]), ``height`` (z extent of the reference [m]), ``volume``
    [m³], the global topology (``surface``, ``iface``, ... the state's own arrays).
    Interface lists: ``interior`` and ``computed`` None (every interface, by the
    streaming kernel), ``halo`` None (there is none).
    """

    nranks = 1
    rank = 0
    is_root = True
    interior = None
    halo = None
    computed = None
    phases = SERIAL_PHASES
    halo_bytes_per_step = 0

    def __init__(self, state):
        self.state = state
        r_in = inscribed_radii(state.X, state.tets, state.vol)
        self.h_median = float(np.median(r_in)) * 2.0 * np.sqrt(6.0)  # regular-tet edge
        self.height = float(state.X[:, 2].max() - state.X[:, 2].min())
        self.volume = float(state.vol.sum())
        self.n_tets, self.n_interfaces, self.n_nodes = (state.n_tets, state.n_interfaces,
                                                        state.n_nodes)
        self.n_owned_nodes = state.n_nodes
        # the global topology is the state's (contact rebuilds read these names)
        self.surface_global = state.surface
        self.surface_tet_global = state.surface_tet
        self.iface_global = state.iface
        self.iface_tets_global = state.iface_tets
        self.orig_global = state.orig
        self.X_global = state.X
        self.vol_global = state.vol
        # delivery of the slot kernels: every node direct, no slot has a row in F (so F
        # and the per-node flags are never read)
        self._frow: np.ndarray | None = None
        self._no_F = np.zeros((1, 3, 4))
        self._no_direct = np.zeros((1, 6), bool)
        self._no_remote = np.zeros((0, 3))

    # ---- set-up ---------------------------------------------------------------------
    def validate(self, scene) -> None:
        """Every scene runs on one process."""

    def stable_time_step(self, material, damping_ratio, safety, user_dt, contact_k):
        """The stable step of the grain (:func:`hpcfdem.fdem.timestep.stable_time_step`)."""
        return stable_time_step(self.state, material, damping_ratio, safety, user_dt,
                                contact_k)

    def initial_energy(self, lam: float, mu: float) -> float:
        """E_0 [J] of the state the run starts from (energy.initial_energy)."""
        return initial_energy(self.state, lam, mu)

    def delivery(self) -> tuple:
        """(frow, F, direct) of the slot kernels: every force goes straight into f."""
        if self._frow is None:
            self._frow = np.full(self.state.n_interfaces, -1, np.int32)
        return self._frow, self._no_F, self._no_direct

    # ---- the messages of a step: none -------------------------------------------------
    def post_receives(self) -> None:
        pass

    def send_positions(self, x) -> None:
        pass

    def wait_positions(self, x) -> None:
        pass

    def send_halo_forces(self) -> None:
        pass

    def gather_early(self, f) -> None:
        pass

    def wait_halo_forces(self) -> None:
        pass

    def gather_late(self, f) -> None:
        pass

    # ---- reductions: the identity -----------------------------------------------------
    def reduce_step(self, f_bot: float, f_top: float, newf: int) -> tuple[float, float, int]:
        """Platen forces [N] and newly failed pairs of the whole grain."""
        return f_bot, f_top, newf

    def sum_ledger(self, ledger):
        """The energy ledger of the whole grain."""
        return ledger

    def min(self, x: float) -> float:
        return x

    def max(self, x: float) -> float:
        return x

    def barrier(self) -> None:
        pass

    def free(self) -> None:
        pass

    # ---- mass-scaled vertex clusters (fdem.inertia) -------------------------------------
    def clusters(self):
        """Every scaled cluster, all its copies here."""
        return serial_clusters(self.state)

    def remote_copy_forces(self, f) -> np.ndarray:
        """(0, 3): no copy lives elsewhere."""
        return self._no_remote

    # ---- fragments and contact --------------------------------------------------------
    def failed_interfaces(self) -> np.ndarray:
        """Ascending ids of the interfaces with every pair failed."""
        return np.flatnonzero(np.all(self.state.dmg >= 1.0, axis=1))

    def fragment_labels_at(self, tets: np.ndarray) -> np.ndarray:
        """(t,) fragment label of every tet (union-find over the unfailed interfaces)."""
        s = self.state
        return fragment_labels(s.n_tets, s.iface_tets, s.dmg)

    def contact_view(self, faces: np.ndarray, cnodes: np.ndarray, dt: float):
        """The contact surface on the state's own arrays (nothing to copy)."""
        return _LocalContact(self.state, faces, cnodes)

    # ---- results ------------------------------------------------------------------------
    def gather_damage(self):
        return self.state.dmg

    def gather_tets(self, values: np.ndarray) -> np.ndarray:
        return values

    def gather_nodes(self, values: np.ndarray) -> np.ndarray:
        return values

    def gather_state(self):
        """The grain's arrays for the writers (the state itself)."""
        return self.state

    def open_h5(self, path, mode: str):
        """An HDF5 file for this process (h5py)."""
        import h5py

        return h5py.File(path, mode)

    def write_field_rows(self, ds: dict, x: np.ndarray, von_mises: np.ndarray) -> None:
        """Write every node and tet row into the datasets ``ds`` (nodes, tets, von_mises)."""
        ds["nodes"][:] = x
        ds["tets"][:] = self.state.tets
        ds["von_mises"][:] = von_mises

    def result_inputs(self, stepper, hist) -> dict:
        """The keyword arguments of :func:`~hpcfdem.fdem.solver.crush_result`."""
        from ..state import state_bytes

        st = self.state
        return dict(
            wall=hist.wall, counts=(st.n_tets, st.n_interfaces, st.n_nodes),
            iface_tets=st.iface_tets, dmg=st.dmg.copy(), vol=st.vol,
            von_mises_peak=stepper.von_mises(hist.x_peak), ledger=stepper.ledger,
            state_bytes_total=state_bytes(st), stiff=st.stiff,
            extra={"phase_s": hist.phase_s, "ranks": 1})


class _LocalContact:
    """Contact pairs computed on the state's x, v and f (node ids are the state's)."""

    counts_energy = True

    def __init__(self, state, faces, cnodes):
        self.x, self.v, self.f = state.x, state.v, state.f
        self.faces = np.ascontiguousarray(faces)
        self.nodes = cnodes

    def to_global(self, ids: np.ndarray) -> np.ndarray:
        return ids

    def set_pairs(self, cn, cf) -> None:
        pass

    def refresh(self) -> None:
        pass

    def clear(self) -> None:
        pass

    def deliver(self) -> None:
        pass

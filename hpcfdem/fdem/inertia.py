r"""Selective mass scaling of the vertex-copy modes: the stable step of the tets, not of
the cohesive penalty.

A split mesh gives every tet its own copy of each vertex; the copies of one vertex (a
*cluster*, the nodes with the same ``state.orig``) are held together by the penalty springs
of the interfaces around it. The highest frequencies of the grain are then the modes in
which copies move against each other, ω² ≈ K A/3 (1/m_a + 1/m_b), and they set dt
(6.7e-11 s against 3.0e-10 s for the tets alone on the 5120-triangle sphere).

Selective mass scaling (Olovsson, Simonsson & Unosson 2005, *Int. J. Numer. Meth. Eng.*
63:1436) adds inertia to those relative modes only. On a cluster c of copies with lumped
masses m_i, M = Σ m_i, the mass matrix becomes

    M_c = diag(m) + β_c (diag(m) − m mᵀ / M)

which leaves the cluster's total mass, momentum and rigid translation unchanged and
multiplies the inertia of every relative motion of its copies by 1 + β_c. Its inverse is
closed-form (Sherman–Morrison), so the scheme stays explicit: with F = Σ_c f_j,

    a_i = (f_i / m_i + β_c F / M) / (1 + β_c)

i.e. the leapfrog of :mod:`hpcfdem.fdem.kernels_integrate` on the modified force
f̃_i = (f_i + β_c m_i F / M) / (1 + β_c). Kinetic energy and mass-damping dissipation
use M_c: ½ vᵀ M_c v = ½ (1 + β_c) Σ m_i v_i² − ½ β_c |P|² / M with P = Σ m_i v_i (the
leapfrog weighs each node's term by (1 + β) m, the kernel adds the momentum term).

Stable step. Every interface spring joins two copies of the same vertex, so the
interface stiffness acts on relative motions only and its Rayleigh quotient against M_c
is at most ω²_if,i / (1 + β_c) at the node that bounds it (Gershgorin, as in
:mod:`hpcfdem.fdem.timestep`); the tets, platens and fragment contact are bounded against
diag(m) ≤ M_c. Hence

    ω²_max ≤ max_i (ω²_tet + ω²_platen + ω²_contact)_i + max_i ω²_if,i / (1 + β_c(i))

and β_c = max(0, max_{i∈c} ω²_if,i / (s · max_j (ω²_tet + K_c/M)_j) − 1) leaves the
interface modes a share s (``timestep.pair_mass_scaling``) of the bound of the tets and
platens: dt ≈ dt_rest / √(1 + s), with no more inertia added than that takes.

The penalties that act on each copy alone (the platens, fragment contact) are bounded
per cluster too (:func:`cluster_penalty_bound`): the cluster's K_c / M plus the
stiffest copy's k_i / m_i over 1 + β_c, not k_i / m_i of the lightest copy, which would
otherwise set dt once the pair modes are scaled. The penalties themselves are unchanged.

What it changes. The law, the strengths and the statics are untouched (the peak of a
quasi-static crush depends on stiffness, not inertia). The relative motion of copies —
the opening of a crack — has 1 + β_c times its inertia, on every copy of a scaled vertex
for the whole run: copies that a crack has separated stay coupled in inertia (not in
force). docs/physics.md compares crushes with and without it.

Public
------
cluster_penalty_bound(k, mass, orig, beta) -> (n,) ω² bound of a per-copy penalty
pair_mode_scaling(state, material, share) -> dict of the State's scaling arrays (n,)
scale_pair_modes(state, scene)   sets them from the scene
Clusters                     the CSR of the scaled clusters one process computes
serial_clusters(state) -> Clusters   those of a whole grain on one process
kinetic_masses(state) -> (n,) (1 + β) m, the leapfrog's kinetic weights (0: kinematic)
scaled_inertia_forces(...)   f → f̃ in place, and the momentum terms of the energies
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .timestep import interface_omega_sq, tet_node_omega_sq


def cluster_penalty_bound(k: np.ndarray, mass: np.ndarray, orig: np.ndarray,
                          beta: np.ndarray) -> np.ndarray:
    """Bound of ω² of a penalty k_i on each copy alone (platen, contact), per node (n,).

    Against M_c, the penalty energy Σ k_i u_i² of a cluster, split into its mean motion
    and the relative one, is at most (K_c/M + max_i (k_i/m_i)/(1 + β_c)) uᵀ M_c u
    (Cauchy–Schwarz on the cross term, weighted to balance the two): the cluster's mean
    stiffness plus the stiffest copy's, scaled. β = 0 gives back max_i k_i / m_i.
    """
    n_orig = int(orig.max()) + 1 if orig.size else 0
    kc = np.bincount(orig, k, n_orig) / np.bincount(orig, mass, n_orig)
    light = np.zeros(n_orig)
    np.maximum.at(light, orig, k / mass)
    scaled = beta > 0.0
    return np.where(scaled, kc[orig] + light[orig] / (1.0 + beta), k / mass)


def pair_mode_scaling(state, material, share: float) -> dict:
    """The State arrays of the pair-mode mass scaling (module docstring), per node (n,):
    ``beta`` β of the node's cluster, ``cmass`` its mass M [kg], ``w_platen`` the bound
    of the platen penalty [rad²/s²] and ``contact_inv_m`` that of a unit contact penalty
    [1/kg] (:func:`cluster_penalty_bound`).

    β_c = max(0, max_{i∈c} ω²_if,i / (share · max_j (ω²_tet + K_c/M)_j) − 1): the
    interface modes keep ``share`` of the bound of the tets and of the clusters' platen
    penalty. ``share`` ≤ 0 or no interfaces: β = 0 and the lumped bounds.
    """
    n = state.n_nodes
    orig = state.orig
    n_orig = int(orig.max()) + 1 if n else 0
    cmass = np.bincount(orig, state.mass, n_orig)
    beta = np.zeros(n)
    if share > 0.0 and state.n_interfaces and not state.shared:
        kc = (np.bincount(orig, state.kp, n_orig) / cmass)[orig]
        w_rest = float((tet_node_omega_sq(state, material) + kc).max())
        w_c = np.zeros(n_orig)
        np.maximum.at(w_c, orig, interface_omega_sq(state))
        beta = np.maximum(0.0, w_c / (share * w_rest) - 1.0)[orig]
    return {"beta": beta, "cmass": cmass[orig],
            "w_platen": cluster_penalty_bound(state.kp, state.mass, orig, beta),
            "contact_inv_m": cluster_penalty_bound(np.ones(n), state.mass, orig, beta)}


def scale_pair_modes(state, scene) -> None:
    """Set the State arrays of :func:`pair_mode_scaling` for
    ``scene.timestep.pair_mass_scaling``."""
    for name, a in pair_mode_scaling(state, scene.material,
                                     scene.timestep.pair_mass_scaling).items():
        setattr(state, name, a)


def kinetic_masses(state) -> np.ndarray:
    """(1 + β_i) m_i of every row whose 1/m > 0, 0 on kinematic rows (n,) [kg]: the
    weights of the leapfrog's kinetic energy and mass damping."""
    return np.where(state.inv_m > 0.0, (1.0 + state.beta) * state.mass, 0.0)


@dataclass
class Clusters:
    """The scaled clusters (β > 0) one process computes.

    node_cluster : (r,) int64 the cluster of each row of this process (−1: not scaled;
    r = the owned rows);  beta, mass : (c,) β_c [-] and M [kg];  counted : (c,) bool,
    this process counts the cluster's momentum term in the energies (exactly one does);
    momentum : (c, 3) P = Σ m_i v_i [kg m/s], carried step to step.
    Clusters with copies on other processes (``split``, (c,) bool) are summed from a
    CSR over every copy in ascending global node id, the order in which a single
    process sums them: ``ptr`` (s+1,), ``rows`` (e,) a local row if ≥ 0, else entry
    −1−r of the received buffer of remote copies' forces, ``split_ids`` (s,) their ids.
    n_scaled_nodes : copies with β > 0 on this process.
    """

    node_cluster: np.ndarray
    beta: np.ndarray
    mass: np.ndarray
    counted: np.ndarray
    momentum: np.ndarray
    split: np.ndarray
    split_ids: np.ndarray
    ptr: np.ndarray
    rows: np.ndarray
    n_scaled_nodes: int

    @property
    def n_clusters(self) -> int:
        return int(self.beta.shape[0])


def serial_clusters(state) -> Clusters:
    """The scaled clusters of a whole grain on one process (none split)."""
    scaled = state.beta > 0.0
    o = state.orig[scaled]
    ids, first = np.unique(o, return_index=True)
    node_cluster = np.full(state.n_nodes, -1, np.int64)
    node_cluster[scaled] = np.searchsorted(ids, o)
    rows = np.flatnonzero(scaled)[first]
    c = ids.size
    return Clusters(node_cluster, state.beta[rows].copy(), state.cmass[rows].copy(),
                    np.ones(c, bool), np.zeros((c, 3)), np.zeros(c, bool),
                    np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros(0, np.int64),
                    int(scaled.sum()))


@njit(cache=True, fastmath=True)
def scaled_inertia_forces(f, fr, mass, node_cluster, beta, cmass, counted, P, split,
                          split_ids, ptr, rows, F, dt, alpha):
    """Replace the force of every copy of a scaled cluster by f̃ (module docstring),
    carry the clusters' momenta over the step and return the momentum terms of the
    kinetic energy and mass damping (the leapfrog counts the (1 + β) m v⁻·v⁺ terms).

    Two streams over the rows in order (the cluster sums F stay in cache: 24 B per
    cluster): F_c = Σ f_i in ascending row order, then f̃_i. The split clusters are
    summed from their CSR instead, in global order, with the remote copies.

    Parameters
    ----------
    f : (3, r) C-contiguous forces of this process's rows [N] (in place)
    fr : (q, 3) forces of remote copies [N]
    mass : (r,) lumped masses [kg]
    node_cluster, beta, cmass, counted, P, split, split_ids, ptr, rows : the
        :class:`Clusters` arrays (P in place)
    F : (c, 3) work array (the cluster forces)
    dt : time step [s];  alpha : mass-proportional damping [1/s]

    Returns
    -------
    (ΔE_kin, ΔD) [J]: −½ β P⁻·P⁺/M and −α dt β |P̄|²/M over the counted clusters
    """
    n = node_cluster.shape[0]
    nc = beta.shape[0]
    for q in range(nc):
        F[q, 0] = 0.0
        F[q, 1] = 0.0
        F[q, 2] = 0.0
    f0, f1, f2 = f[0], f[1], f[2]
    for i in range(n):
        q = node_cluster[i]
        if q >= 0 and not split[q]:
            F[q, 0] += f0[i]
            F[q, 1] += f1[i]
            F[q, 2] += f2[i]
    for s in range(split_ids.shape[0]):
        q = split_ids[s]
        for e in range(ptr[s], ptr[s + 1]):
            r = rows[e]
            if r >= 0:
                F[q, 0] += f0[r]
                F[q, 1] += f1[r]
                F[q, 2] += f2[r]
            else:
                F[q, 0] += fr[-1 - r, 0]
                F[q, 1] += fr[-1 - r, 1]
                F[q, 2] += fr[-1 - r, 2]
    for i in range(n):
        q = node_cluster[i]
        if q >= 0:
            b = beta[q]
            gm = b / cmass[q] * mass[i]
            sc = 1.0 / (1.0 + b)
            f0[i] = (f0[i] + gm * F[q, 0]) * sc
            f1[i] = (f1[i] + gm * F[q, 1]) * sc
            f2[i] = (f2[i] + gm * F[q, 2]) * sc
    # the clusters' momenta: Σ m_i a_i = F, so P⁺ = (a P⁻ + dt F) c
    a = 1.0 - 0.5 * alpha * dt
    c = 1.0 / (1.0 + 0.5 * alpha * dt)
    dke = 0.0
    ddd = 0.0
    for q in range(nc):
        px, py, pz = P[q, 0], P[q, 1], P[q, 2]
        qx = (a * px + dt * F[q, 0]) * c
        qy = (a * py + dt * F[q, 1]) * c
        qz = (a * pz + dt * F[q, 2]) * c
        P[q, 0] = qx
        P[q, 1] = qy
        P[q, 2] = qz
        if counted[q]:
            g = beta[q] / cmass[q]
            dke -= 0.5 * g * (px * qx + py * qy + pz * qz)
            hx, hy, hz = 0.5 * (px + qx), 0.5 * (py + qy), 0.5 * (pz + qz)
            ddd -= alpha * g * (hx * hx + hy * hy + hz * hz) * dt
    return dke, ddd

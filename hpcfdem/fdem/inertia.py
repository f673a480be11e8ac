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
use M_c: ½ vᵀ M_c v = ½ (1 + β_c) Σ m_i v_i² − ½ β_c |P|² / M with P = Σ m_i v_i.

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
scaled_inertia_forces(...)   f → f̃ in place, and the kinetic and damping corrections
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


@dataclass
class Clusters:
    """The scaled clusters (β > 0) one process computes, as a CSR over their copies in
    ascending global node id (the summation order on any number of ranks).

    ptr : (c+1,) int64;  rows : (e,) int64 the copy of each entry: a local row of f if
    ≥ 0, else entry −1−r of the received buffer of remote copies' forces;
    beta, mass : (c,) β_c [-] and M [kg];  counted : (c,) bool, this process counts the
    cluster's momentum term in the energies (exactly one process does);
    momentum : (c, 3) P = Σ m_i v_i [kg m/s], carried step to step;
    n_scaled_nodes : copies with β > 0 on this process.
    """

    ptr: np.ndarray
    rows: np.ndarray
    beta: np.ndarray
    mass: np.ndarray
    counted: np.ndarray
    momentum: np.ndarray
    n_scaled_nodes: int

    @property
    def n_clusters(self) -> int:
        return int(self.beta.shape[0])


def serial_clusters(state) -> Clusters:
    """The scaled clusters of a whole grain on one process."""
    nodes = np.flatnonzero(state.beta > 0.0)
    order = np.argsort(state.orig[nodes], kind="stable")  # ascending node id within
    rows = nodes[order]
    key = state.orig[rows]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if rows.size else np.zeros(0,
                                                                                       int)
    ptr = np.r_[starts, rows.size].astype(np.int64)
    first = rows[starts]
    return Clusters(ptr, rows.astype(np.int64), state.beta[first].copy(),
                    state.cmass[first].copy(), np.ones(first.size, bool),
                    np.zeros((first.size, 3)), int(rows.size))


@njit(cache=True, fastmath=True)
def scaled_inertia_forces(f, v, mass, fr, ptr, rows, beta, cmass, counted, P, n_owned,
                          dt, alpha):
    """Replace the force of every copy of a scaled cluster by f̃ (module docstring) and
    carry the clusters' momenta over the step; return the corrections of the lumped
    kinetic energy and mass-damping dissipation that the leapfrog computes.

    Parameters
    ----------
    f, v : (3, n) C-contiguous forces [N] (in place) and velocities v⁻ [m/s]
    mass : (n,) lumped masses [kg];  fr : (r, 3) forces of remote copies [N]
    ptr, rows, beta, cmass, counted, P : the :class:`Clusters` arrays (P in place)
    n_owned : rows below it are this process's copies (the others are not updated)
    dt : time step [s];  alpha : mass-proportional damping [1/s]

    Returns
    -------
    (ΔE_kin, ΔD) [J]: ½ vᵀ(M_c − diag m)v at the integer step and the matching damping
    term α dt v̄ᵀ(M_c − diag m)v̄, over this process's copies (and its counted clusters'
    momentum terms)
    """
    a = 1.0 - 0.5 * alpha * dt
    c = 1.0 / (1.0 + 0.5 * alpha * dt)
    dke = 0.0
    ddd = 0.0
    for q in range(beta.shape[0]):
        b = beta[q]
        Fx = 0.0
        Fy = 0.0
        Fz = 0.0
        for e in range(ptr[q], ptr[q + 1]):
            r = rows[e]
            if r >= 0:
                Fx += f[0, r]
                Fy += f[1, r]
                Fz += f[2, r]
            else:
                Fx += fr[-1 - r, 0]
                Fy += fr[-1 - r, 1]
                Fz += fr[-1 - r, 2]
        g = b / cmass[q]
        s = 1.0 / (1.0 + b)
        for e in range(ptr[q], ptr[q + 1]):
            r = rows[e]
            if r < 0 or r >= n_owned:
                continue
            m = mass[r]
            fx = (f[0, r] + g * m * Fx) * s
            fy = (f[1, r] + g * m * Fy) * s
            fz = (f[2, r] + g * m * Fz) * s
            f[0, r] = fx
            f[1, r] = fy
            f[2, r] = fz
            # v⁺ as the leapfrog will compute it: the β m v⁻·v⁺ term of the kinetic energy
            vx, vy, vz = v[0, r], v[1, r], v[2, r]
            wx = (a * vx + dt * fx / m) * c
            wy = (a * vy + dt * fy / m) * c
            wz = (a * vz + dt * fz / m) * c
            dke += 0.5 * b * m * (vx * wx + vy * wy + vz * wz)
            hx, hy, hz = 0.5 * (vx + wx), 0.5 * (vy + wy), 0.5 * (vz + wz)
            ddd += alpha * b * m * (hx * hx + hy * hy + hz * hz) * dt
        # the cluster's momentum: Σ m_i a_i = F, so P⁺ = (a P⁻ + dt F) c
        px, py, pz = P[q, 0], P[q, 1], P[q, 2]
        qx = (a * px + dt * Fx) * c
        qy = (a * py + dt * Fy) * c
        qz = (a * pz + dt * Fz) * c
        P[q, 0] = qx
        P[q, 1] = qy
        P[q, 2] = qz
        if counted[q]:
            dke -= 0.5 * g * (px * qx + py * qy + pz * qz)
            hx, hy, hz = 0.5 * (px + qx), 0.5 * (py + qy), 0.5 * (pz + qz)
            ddd -= alpha * g * (hx * hx + hy * hy + hz * hz) * dt
    return dke, ddd

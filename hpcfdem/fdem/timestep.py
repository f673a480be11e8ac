r"""Stable time step of the explicit scheme, computed from the mesh and the penalties.

Nodal estimate of the highest frequency (each split node belongs to one tet)::

    ω²_i = max_tets∋i ω²_tet + Σ_springs k (1/m_i + 1/√(m_i m_j)) + k_platen,i / m_i + k_c / m_i
    ω_tet = C c_p / r_in,   c_p = √((λ + 2μ)/ρ),   r_in = 3V / Σ face areas
    C = 1.2 bounds the exact lumped-mass CST eigenvalue (measured max 1.01 on the
    bundled spheres; tests/fdem/test_timestep.py checks the bound on a mesh)
    interface springs: k = K A/3 per node pair (Gershgorin row sums)

dt_crit = 2/ω_max · (√(1 + ξ²) − ξ) for stiffness-proportional damping of ratio ξ at
ω_max (Belytschko et al., *Nonlinear finite elements*, 2000, §6.2), times the safety
factor. A user-given dt can only lower it.

Public
------
TimeStepInfo                        dt and the constraint that set it
stable_time_step(state, material, ...) -> TimeStepInfo
tet_omega(state, material) -> (t,) ω_tet bound [rad/s]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError

C_TET = 1.2


@dataclass(frozen=True)
class TimeStepInfo:
    """dt [s] used, the stable one before safety, and what limited it."""

    dt: float
    dt_stable: float
    constraint: str  # "tets", "interfaces", "platen contact", "fragment contact" or "user"
    omega_max: float
    components: dict


def wave_speed(material) -> float:
    """Dilatational wave speed c_p = √((λ + 2μ)/ρ) [m/s]."""
    E, nu, rho = material.E, material.nu, material.rho
    m = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
    return float(np.sqrt(m / rho))


def lame(material) -> tuple[float, float]:
    """Lamé parameters (λ, μ) [Pa]."""
    E, nu = material.E, material.nu
    return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))


def inscribed_radii(X: np.ndarray, tets: np.ndarray, vol: np.ndarray) -> np.ndarray:
    """Inscribed radius r = 3V / (sum of face areas) per tet (t,) [m]."""
    Xt = X[tets]
    area = np.zeros(vol.shape[0])
    for a, b, c in ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)):
        area += 0.5 * np.linalg.norm(np.cross(Xt[:, b] - Xt[:, a], Xt[:, c] - Xt[:, a]), axis=1)
    return 3.0 * vol / area


def tet_omega(state, material) -> np.ndarray:
    """Upper estimate of the highest frequency of each tet, C c_p / r_in [rad/s]."""
    return C_TET * wave_speed(material) / inscribed_radii(state.X, state.tets, state.vol)


def tet_node_omega_sq(state, material) -> np.ndarray:
    """The element bound at every node (n,) [rad²/s²]: a node's ω²_tet is the largest of
    its tets' (the assembled mass is at least the element's)."""
    w = np.zeros(state.n_nodes)
    np.maximum.at(w, state.tets.ravel(), np.repeat(tet_omega(state, material) ** 2, 4))
    return w


def interface_omega_sq(state) -> np.ndarray:
    """Gershgorin bound of the interface springs at every node (n,) [rad²/s²]:
    Σ k (1/m_i + 1/√(m_i m_j)) over the node pairs of node i, k = K A₀/3."""
    w = np.zeros(state.n_nodes)
    if state.n_interfaces:
        k = state.stiff * state.area / 3.0
        m = state.mass
        for j in range(3):
            a = state.iface[:, j]
            b = state.iface[:, 3 + j]
            np.add.at(w, a, k * (1.0 / m[a] + 1.0 / np.sqrt(m[a] * m[b])))
            np.add.at(w, b, k * (1.0 / m[b] + 1.0 / np.sqrt(m[a] * m[b])))
    return w


def highest_omega_sq(w_tet, w_if, w_pl, w_c, beta) -> tuple[float, dict]:
    """The bound of ω²_max from per-node parts (n,) each [rad²/s²], and the parts at it.

    Without mass scaling (β = 0 everywhere): max_i of the sum of the parts (the module
    docstring). With it (:mod:`hpcfdem.fdem.inertia`): the interface springs act on the
    relative motion of a vertex's copies only, whose inertia is (1 + β) times the lumped
    one, so ω²_max ≤ max_i (ω²_tet + ω²_platen + ω²_contact)_i + max_i ω²_if,i/(1 + β_i).
    """
    if w_tet.size == 0:
        return 0.0, {"tets": 0.0, "interfaces": 0.0, "platen contact": 0.0,
                     "fragment contact": 0.0}
    w_c = np.broadcast_to(w_c, w_tet.shape)
    if np.any(beta > 0.0):
        rest = w_tet + w_pl + w_c
        i = int(np.argmax(rest))
        w_s = w_if / (1.0 + beta)
        j = int(np.argmax(w_s))
        parts = {"tets": float(w_tet[i]), "interfaces": float(w_s[j]),
                 "platen contact": float(w_pl[i]), "fragment contact": float(w_c[i])}
    else:
        total = w_tet + w_if + w_pl + w_c
        i = int(np.argmax(total))
        parts = {"tets": float(w_tet[i]), "interfaces": float(w_if[i]),
                 "platen contact": float(w_pl[i]), "fragment contact": float(w_c[i])}
    return float(sum(parts.values())), parts


def scaling_figures(beta: np.ndarray, mass: np.ndarray) -> dict:
    """What the pair-mode mass scaling adds (:mod:`hpcfdem.fdem.inertia`): the largest
    β, the fraction of nodes scaled and the relative-mode mass added, Σ β m / Σ m."""
    if not np.any(beta > 0.0):
        return {"mass_scaling": "none"}
    return {"mass_scaling": "pairs", "beta_max": float(beta.max()),
            "scaled_node_fraction": float(np.mean(beta > 0.0)),
            "added_relative_mass_fraction": float((beta * mass).sum() / mass.sum())}


def stable_time_step(state, material, damping_ratio: float, safety: float,
                     user_dt: float = 0.0, contact_k: float = 0.0) -> TimeStepInfo:
    """The stable step of the scene (see the module docstring for the rule).

    Parameters
    ----------
    state : State;  material : Material
    damping_ratio : ξ of the stiffness-proportional damping at ω_max
    safety : factor in (0, 1];  user_dt : requested dt [s] (0: none), can only lower it
    contact_k : fragment contact penalty per node [N/m] (0 if no fragment contact)
    """
    w_tet = tet_node_omega_sq(state, material)
    w_if = interface_omega_sq(state)
    w_pl = state.w_platen  # every node may reach a platen (k_p/m, or fdem.inertia's bound)
    w_c = contact_k * state.contact_inv_m
    omega2, parts = highest_omega_sq(w_tet, w_if, w_pl, w_c, state.beta)
    omega = float(np.sqrt(omega2))
    if not np.isfinite(omega) or omega <= 0:
        raise SimulationError(f"time step: bad highest frequency {omega}")
    constraint = max(parts, key=parts.get)
    xi = damping_ratio
    dt_stable = 2.0 / omega * (np.sqrt(1.0 + xi * xi) - xi)
    dt = safety * dt_stable
    if user_dt > 0.0 and user_dt < dt:
        dt = user_dt
        constraint = "user"
    comp = {
        "dt_tets_s": float(2.0 / np.sqrt(w_tet.max())),
        "dt_interfaces_s": float(2.0 / np.sqrt(w_if.max())) if state.n_interfaces else None,
        "dt_platens_s": float(2.0 / np.sqrt(w_pl.max())) if w_pl.max() > 0 else None,
        "share_at_critical_node": {k_: float(v_ / omega2) for k_, v_ in parts.items()},
        **scaling_figures(state.beta, state.mass),
    }
    return TimeStepInfo(float(dt), float(dt_stable), constraint, omega, comp)

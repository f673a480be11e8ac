r"""Damping of the deformation velocity relative to each fragment's rigid motion.

Mass-proportional damping ``f = −α m v`` removes the rigid motion of a grain between a
fixed and a moving platen along with its vibration (it drags the grain). Here the damped
velocity is the part of v that is *not* a rigid motion of the node's fragment::

    per fragment:  M = Σ m,  x_c = Σ m x / M,  v_c = Σ m v / M,
                   L = Σ m r × v,  I = Σ m (|r|² 1 − r rᵀ),  ω = I⁻¹ L,   r = x − x_c
    v_rig,i = v_c + ω × r_i,     f_d,i = −c m_i (v_i − v_rig,i)

By construction Σ f_d = 0 and Σ r × f_d = 0 per fragment: the damping neither pushes nor
turns a fragment (a rigid motion, a fall, a rotation is undamped), it only damps the
fragment's deformation. With c = 2 ξ ω₁ (ω₁ the lowest elastic mode, estimated as
π √(E/ρ) / height like ``damping.mass_ratio``), ξ = ``damping.relative_ratio`` is the
damping ratio of that mode; stiffness-proportional element damping (``element_ratio``)
keeps damping the highest ones. This is the "dynamic relaxation" style mass damping
that does not act on the rigid field (cf. Underwood 1983; Munjiza 2004 §4.6 on damping
in FDEM).

Velocities at the force evaluation are v⁻ (half a step behind, as for the tet viscosity);
the kernel must run after every other force phase (f complete), because it books the
work of the damping force on the step exactly as the leapfrog integrates it::

    v⁺ = v⁻ + dt (f + f_d)/m,   dissipation = −Σ f_d · ½(v⁻ + v⁺) dt

(the same identity that makes the kinetic energy ½ m v⁻·v⁺ balance the work of f), so
the energy ledger stays exact. Explicit, stable for c dt < 2 (c dt ≈ 0.01 at the
defaults: the stable time step is not changed).

Public
------
relative_rigid_damping(v, x, f, mass, label, n_labels, c, dt) -> dissipation [J]
node_labels(n_nodes, tet_labels, split) -> (n,) fragment label per node
damping_coefficient(ratio, material, height) -> c [1/s]
"""

from __future__ import annotations

import numpy as np
from numba import njit


def damping_coefficient(ratio: float, material, height: float) -> float:
    """c = 2 ξ ω₁ [1/s], ω₁ = π √(E/ρ) / height the grain's first axial mode [rad/s]."""
    return float(2.0 * ratio * np.pi * np.sqrt(material.E / material.rho) / height)


def node_labels(n_nodes: int, tet_labels: np.ndarray | None, split: bool) -> np.ndarray:
    """Fragment label per node (n,) int64: the label of the node's tet on a split mesh
    (node j·t + k belongs to tet k); all zero without labels or on a conforming mesh."""
    if tet_labels is None or not split:
        return np.zeros(n_nodes, np.int64)
    labels = np.asarray(tet_labels, np.int64)
    return np.ascontiguousarray(labels[np.arange(n_nodes) % labels.shape[0]])


@njit(cache=True)
def _inv3(a, out):
    """Inverse of a symmetric positive 3×3 ``a`` into ``out``; False if singular."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    scale = a[0, 0] * a[1, 1] * a[2, 2]
    if not (abs(det) > 1e-12 * abs(scale)) or det == 0.0:
        return False
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv
    return True


@njit(cache=True)
def relative_rigid_damping(v, x, f, mass, label, n_labels, c, dt):
    """Add f_d = −c m (v − v_rig) into f (see the module docstring); return the dissipation.

    Parameters
    ----------
    v, x : (n, 3) velocities v⁻ [m/s] and positions [m];  f : (n, 3) forces [N], complete
        (every other phase done), f_d added in place
    mass : (n,) lumped masses [kg]; a node with mass ≤ 0 is skipped
    label : (n,) int64 fragment label per node in [0, n_labels)
    c : damping coefficient [1/s] (2 ξ ω₁);  dt : time step [s]

    Returns
    -------
    dissipation of the step −Σ f_d · ½(v⁻ + v⁺) dt [J] (≥ 0 up to O(c dt))
    """
    if c <= 0.0:
        return 0.0
    nl = n_labels
    M = np.zeros(nl)
    xc = np.zeros((nl, 3))
    vc = np.zeros((nl, 3))
    for i in range(x.shape[0]):
        m = mass[i]
        if m <= 0.0:
            continue
        g = label[i]
        M[g] += m
        for d in range(3):
            xc[g, d] += m * x[i, d]
            vc[g, d] += m * v[i, d]
    for g in range(nl):
        if M[g] > 0.0:
            for d in range(3):
                xc[g, d] /= M[g]
                vc[g, d] /= M[g]
    L = np.zeros((nl, 3))
    inertia = np.zeros((nl, 3, 3))
    for i in range(x.shape[0]):
        m = mass[i]
        if m <= 0.0:
            continue
        g = label[i]
        rx = x[i, 0] - xc[g, 0]
        ry = x[i, 1] - xc[g, 1]
        rz = x[i, 2] - xc[g, 2]
        ux = v[i, 0] - vc[g, 0]
        uy = v[i, 1] - vc[g, 1]
        uz = v[i, 2] - vc[g, 2]
        L[g, 0] += m * (ry * uz - rz * uy)
        L[g, 1] += m * (rz * ux - rx * uz)
        L[g, 2] += m * (rx * uy - ry * ux)
        r2 = rx * rx + ry * ry + rz * rz
        inertia[g, 0, 0] += m * (r2 - rx * rx)
        inertia[g, 1, 1] += m * (r2 - ry * ry)
        inertia[g, 2, 2] += m * (r2 - rz * rz)
        inertia[g, 0, 1] -= m * rx * ry
        inertia[g, 0, 2] -= m * rx * rz
        inertia[g, 1, 2] -= m * ry * rz
    om = np.zeros((nl, 3))
    inv = np.empty((3, 3))
    for g in range(nl):
        inertia[g, 1, 0] = inertia[g, 0, 1]
        inertia[g, 2, 0] = inertia[g, 0, 2]
        inertia[g, 2, 1] = inertia[g, 1, 2]
        if M[g] > 0.0 and _inv3(inertia[g], inv):
            for a in range(3):
                om[g, a] = inv[a, 0] * L[g, 0] + inv[a, 1] * L[g, 1] + inv[a, 2] * L[g, 2]
    diss = 0.0
    for i in range(x.shape[0]):
        m = mass[i]
        if m <= 0.0:
            continue
        g = label[i]
        rx = x[i, 0] - xc[g, 0]
        ry = x[i, 1] - xc[g, 1]
        rz = x[i, 2] - xc[g, 2]
        wx, wy, wz = om[g, 0], om[g, 1], om[g, 2]
        vr0 = vc[g, 0] + wy * rz - wz * ry
        vr1 = vc[g, 1] + wz * rx - wx * rz
        vr2 = vc[g, 2] + wx * ry - wy * rx
        fd0 = -c * m * (v[i, 0] - vr0)
        fd1 = -c * m * (v[i, 1] - vr1)
        fd2 = -c * m * (v[i, 2] - vr2)
        f[i, 0] += fd0
        f[i, 1] += fd1
        f[i, 2] += fd2
        # work of f_d over the leapfrog step, with v⁺ from the complete force
        h = 0.5 * dt / m
        diss -= dt * (fd0 * (v[i, 0] + h * f[i, 0]) + fd1 * (v[i, 1] + h * f[i, 1])
                      + fd2 * (v[i, 2] + h * f[i, 2]))
    return diss


def apply_relative_damping(stepper) -> float:
    """The damping phase of a :class:`~hpcfdem.fdem.solver.Stepper`: run it after
    ``contact_phase`` and before ``integrate`` (f complete). Adds f_d into
    ``stepper.state.f``, books the dissipation into ``stepper.ledger.damping`` and returns
    it [J]. ξ = ``scene.damping.relative_ratio`` (0: nothing done); the fragments are the
    stepper's labels of the last contact rebuild (one body before the first failure).
    """
    sc = stepper.scene
    ratio = sc.damping.relative_ratio
    if ratio <= 0.0:
        return 0.0
    s = stepper.state
    cache = getattr(stepper, "_rel_damping", None)
    frag = getattr(stepper, "_frag", None)
    if cache is None or cache[2] is not frag:
        height = float(s.X[:, 2].max() - s.X[:, 2].min())
        c = damping_coefficient(ratio, sc.material, height)
        lab = node_labels(s.n_nodes, frag, not s.shared)
        cache = (c, lab, frag, int(lab.max()) + 1 if lab.size else 1)
        stepper._rel_damping = cache
    c, lab, _, n_lab = cache
    d = relative_rigid_damping(s.v, s.x, s.f, s.mass, lab, n_lab, c, stepper.dt)
    stepper.ledger.damping += d
    return d

r"""Integration kernels: the central-difference (leapfrog) update of x and v.

    v⁺ = ((1 − α dt/2) v⁻ + dt f/m) / (1 + α dt/2),   x ← x + dt v⁺
    kinetic energy at the integer step: ½ m v⁻·v⁺;  mass-proportional damping α [1/s]
(Belytschko et al., *Nonlinear finite elements*, 2000, §6.2.)

``leapfrog_split`` streams x, v, f and 1/m once per step on component-major storage
(``x.T`` is (3, n) C-contiguous, see :mod:`hpcfdem.fdem.kernels_tets`), vectorised;
``leapfrog`` is the reference over (n, 3) rows in any layout. Rows with 1/m = 0 (the
ghost nodes of a decomposed rank) stay put.

Public
------
leapfrog_split(x, v, f, inv_m, kmass, dt, alpha) -> (kinetic energy, damping dissipation)
leapfrog(x, v, f, inv_m, dt, alpha) -> (kinetic energy, damping dissipation)
"""

from __future__ import annotations

from numba import njit

from .kernels_tets import _raise_alias_check_budget

_raise_alias_check_budget()  # the split update is compiled under the same LLVM budget


@njit(cache=True, fastmath=True)
def leapfrog_split(x, v, f, inv_m, kmass, dt, alpha):
    """Central-difference update in place on component-major storage (the equations in
    module docstring: v⁺ = ((1 − α dt/2) v⁻ + dt f/m) / (1 + α dt/2),
    x ← x + dt v⁺).

    Parameters
    ----------
    x, v, f : (3, n) C-contiguous positions [m], velocities (in: v⁻, out: v⁺) [m/s] and
        forces [N] (pass ``state.x.T``)
    inv_m : (n,) inverse lumped masses [1/kg]; 0 marks a kinematic node that keeps its
        prescribed velocity (ghost rows, platen-driven nodes)
    kmass : (n,) the mass each node's kinetic energy and damping are weighed by [kg]:
        m, or (1 + β) m on a mass-scaled node (:mod:`hpcfdem.fdem.inertia`); 0 on
        kinematic nodes
    dt : time step [s];  alpha : mass-proportional damping [1/s]

    Returns
    -------
    (kinetic energy ½ k v⁻·v⁺ [J], damping dissipation of the step α k |v̄|² dt [J],
    k = kmass)
    """
    a = 1.0 - 0.5 * alpha * dt
    c = 1.0 / (1.0 + 0.5 * alpha * dt)
    ke = 0.0
    dd = 0.0
    x0, x1, x2 = x[0], x[1], x[2]
    v0, v1, v2 = v[0], v[1], v[2]
    f0, f1, f2 = f[0], f[1], f[2]
    for i in range(inv_m.shape[0]):
        im = inv_m[i]
        free = im > 0.0
        m = kmass[i]
        ci = c if free else 1.0
        ai = a if free else 1.0
        vo0 = v0[i]
        vo1 = v1[i]
        vo2 = v2[i]
        vn0 = (ai * vo0 + dt * f0[i] * im) * ci
        vn1 = (ai * vo1 + dt * f1[i] * im) * ci
        vn2 = (ai * vo2 + dt * f2[i] * im) * ci
        v0[i] = vn0
        v1[i] = vn1
        v2[i] = vn2
        x0[i] += dt * vn0
        x1[i] += dt * vn1
        x2[i] += dt * vn2
        ke += 0.5 * m * (vo0 * vn0 + vo1 * vn1 + vo2 * vn2)
        h0 = 0.5 * (vo0 + vn0)
        h1 = 0.5 * (vo1 + vn1)
        h2 = 0.5 * (vo2 + vn2)
        dd += alpha * m * (h0 * h0 + h1 * h1 + h2 * h2) * dt
    return ke, dd


@njit(cache=True, fastmath=True)
def leapfrog(x, v, f, inv_m, dt, alpha):
    """Central-difference update in place, mass-proportional damping α [1/s] (the reference
    kernel over (n, 3) rows: verification tests and ``bench kernels``; the solver runs
    :func:`hpcfdem.fdem.kernels_tets.leapfrog_split` on the component-major storage).

    Parameters
    ----------
    x, v, f : (n, 3) positions, velocities (at the half step, in: v⁻, out: v⁺), forces
    inv_m : (n,) inverse lumped nodal masses [1/kg]; 0 marks a kinematic node that moves
        with its prescribed velocity v
    dt : time step [s];  alpha : mass-proportional damping [1/s]

    Returns
    -------
    (kinetic energy ½ m v⁻·v⁺ [J], damping dissipation of the step α m |v̄|² dt [J])
    """
    a = 1.0 - 0.5 * alpha * dt
    c = 1.0 / (1.0 + 0.5 * alpha * dt)
    ke = 0.0
    dd = 0.0
    n = x.shape[0]
    for i in range(n):
        im = inv_m[i]
        if im == 0.0:  # kinematic node: prescribed velocity, no energy counted
            for d in range(3):
                x[i, d] += dt * v[i, d]
            continue
        m = 1.0 / im
        for d in range(3):
            vo = v[i, d]
            vn = (a * vo + dt * f[i, d] * im) * c
            v[i, d] = vn
            x[i, d] += dt * vn
            ke += 0.5 * m * vo * vn
            vm = 0.5 * (vo + vn)
            dd += alpha * m * vm * vm * dt
    return ke, dd

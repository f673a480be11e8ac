"""Damping relative to the rigid motion (hpcfdem.fdem.damping): a rigid motion (translation
+ rotation) of each fragment is not damped, the damping forces carry no net force or
moment per fragment, the dissipation booked is the work of the force over the leapfrog
step, and a vibrating free sphere decays with the energy balance closed."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.damping import (
    damping_coefficient,
    node_labels,
    relative_rigid_damping,
)
from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import build_stepper


def _cloud(n=40, seed=1):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3)) * 1e-4
    m = rng.uniform(1e-9, 3e-9, n)
    return rng, x, m


def test_rigid_motion_is_not_damped():
    rng, x, m = _cloud()
    lab = np.repeat(np.arange(2), 20)
    v = np.empty_like(x)
    motions = (([1.0, -2.0, 0.5], [3e4, -1e4, 2e4]), ([0.0, 4.0, -1.0], [-5e3, 0.0, 7e4]))
    for g, (vc, om) in enumerate(motions):
        sel = lab == g
        v[sel] = np.asarray(vc) + np.cross(np.asarray(om), x[sel])
    f = np.zeros_like(x)
    d = relative_rigid_damping(v, x, f, m, lab, 2, 1e7, 1e-10)
    scale = 1e7 * m.max() * np.abs(v).max()
    assert np.abs(f).max() < 1e-10 * scale and abs(d) < 1e-10 * scale * 1e-10 * 3.0


def test_no_net_force_or_moment_and_exact_work():
    rng, x, m = _cloud()
    lab = np.repeat(np.arange(2), 20)
    v = rng.normal(size=x.shape)
    f_other = rng.normal(size=x.shape) * 1e-6
    f = f_other.copy()
    c, dt = 2e7, 1e-10
    d = relative_rigid_damping(v, x, f, m, lab, 2, c, dt)
    fd = f - f_other
    for g in range(2):
        sel = lab == g
        xc = (m[sel, None] * x[sel]).sum(0) / m[sel].sum()
        assert np.allclose(fd[sel].sum(0), 0.0, atol=1e-12 * np.abs(fd).max())
        mom = np.cross(x[sel] - xc, fd[sel]).sum(0)
        assert np.allclose(mom, 0.0, atol=1e-12 * np.abs(fd).max() * 1e-4)
    vplus = v + dt * f / m[:, None]
    assert np.isclose(d, -np.sum(fd * 0.5 * (v + vplus)) * dt, rtol=1e-12)
    assert d > 0
    assert relative_rigid_damping(v, x, f.copy(), m, lab, 2, 0.0, dt) == 0.0


def test_coefficient_and_labels():
    sc = load_scene(None, [])
    c = damping_coefficient(0.5, sc.material, 1e-3)
    assert np.isclose(c, np.pi * np.sqrt(sc.material.E / sc.material.rho) / 1e-3)
    assert node_labels(8, np.array([3, 5]), True).tolist() == [3, 5] * 4  # node j·t + k
    assert node_labels(5, None, True).tolist() == [0] * 5


@pytest.mark.parametrize("ratio", [0.0, 0.5])
def test_free_vibration_decays_and_the_balance_closes(repo_root, ratio):
    """Elastic 320 sphere, platens out of reach, a breathing-mode start (x stretched by
    1e-4) plus a rigid spin: with ξ = 0.5 the vibration decays within a few periods while
    the spin is kept; the dissipation closes the balance on E_0."""
    from hpcfdem.fdem.energy import initial_energy

    sc = load_scene(None, ["cohesive.enabled=false", "platens.velocity=1e-3",
                           f"damping.relative_ratio={ratio}"])
    base = build_stepper(sc, repo_root / "data/bench/sphere_320.msh")
    st = base  # Stepper.step runs the damping phase after contact_phase
    s = st.state
    s.x[:] = s.X * (1.0 + 1e-4)
    om = np.array([0.0, 0.0, 2e3])  # rad/s
    s.v[:] = np.cross(om, s.x)
    s.z_bot = float(s.x[:, 2].min()) - 1e-5
    s.z_top = float(s.x[:, 2].max()) + 1e-5
    e0 = initial_energy(s, st.lam, st.mu)
    st.ledger.initial = e0
    spin_ke = 0.5 * float(np.einsum("i,ij,ij->", s.mass, s.v, s.v))
    period = 2 * 1e-3 / np.sqrt(sc.material.E / sc.material.rho)
    n = int(6 * period / st.dt)
    last = []
    for k in range(n):
        st.step()
        if k >= n - int(period / st.dt):
            last.append(st.ledger.strain)
    led = st.ledger
    assert abs(led.balance()) < 2e-3 * e0
    elastic = float(np.mean(last))  # strain energy averaged over the last period
    if ratio > 0:
        assert elastic < 0.02 * (e0 - spin_ke)  # vibration damped out
        assert led.damping > 0.9 * (e0 - spin_ke)
        # the rigid spin survives (rotation is not damped): L_z kept to 1 %
        lz = np.sum(s.mass * (s.x[:, 0] * s.v[:, 1] - s.x[:, 1] * s.v[:, 0]))
        lz0 = np.sum(s.mass * (s.X[:, 0] ** 2 + s.X[:, 1] ** 2)) * (1 + 1e-4) ** 2 * om[2]
        assert abs(lz / lz0 - 1) < 0.01
    else:
        assert elastic > 0.2 * (e0 - spin_ke)  # undamped: still vibrating

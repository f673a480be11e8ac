"""Coulomb friction between fragments (contact_forces_friction): a node sliding on a face
feels μ N against its motion and dissipates μ N × slip; a sliding block stops after
m v₀² / (2 μ N); the reactions conserve momentum; μ = 0 is the frictionless kernel."""

from __future__ import annotations

import numpy as np

from hpcfdem.fdem.contact import carry_rows, contact_forces_friction

from .reference_kernels import contact_forces

KC = 1e6  # penalty [N/m]
FACE = np.array([[0, 1, 2]])


def _setup(depth):
    """Face (outward +z) z = 0 of nodes 0-2, node 3 ``depth`` behind it (inside)."""
    x = np.array([[-1.0, -1.0, 0.0], [3.0, -1.0, 0.0], [-1.0, 3.0, 0.0], [0.0, 0.0, -depth]])
    return x, np.zeros_like(x)


def _call(x, v, mu, dt, ut, armed=None):
    f = np.zeros_like(x)
    armed = np.ones(1, np.uint8) if armed is None else armed
    e, nact, dslip = contact_forces_friction(x, v, FACE, np.array([3]), np.array([0]), KC,
                                             np.array([0.5]), armed, 0.0, 0.0, mu, dt, ut, f)
    return f, e, nact, dslip


def test_prescribed_slide_gives_mu_n_and_dissipation_mu_n_s():
    mu, depth, dt, vx = 0.3, 1e-4, 1e-6, 2.0
    x, v = _setup(depth)
    v[3, 0] = vx
    ut = np.zeros((1, 3))
    n = 2000
    diss = 0.0
    work = 0.0
    for _ in range(n):
        f, e, nact, dslip = _call(x, v, mu, dt, ut)
        diss += dslip
        work += -f[3, 0] * vx * dt  # work done by the driver against friction
        x[3, 0] += vx * dt
    fn = KC * depth
    assert nact == 1 and np.isclose(f[3, 2], fn)
    assert np.isclose(-f[3, 0], mu * fn, rtol=1e-12)  # sliding: tangential force = μ N
    assert np.isclose(f[:, 0].sum(), 0.0) and np.isclose(f[:, 2].sum(), 0.0)  # reactions
    s = n * vx * dt
    cap = mu * fn / KC  # elastic part of the tangential spring
    assert np.isclose(diss, mu * fn * (s - cap), rtol=1e-9)
    assert diss / (mu * fn * s) > 0.99
    # the driver's work = dissipation + the energy left in the spring (to O(dt))
    assert np.isclose(work, diss + 0.5 * KC * cap**2, rtol=2e-2)
    assert np.isclose(e, 0.5 * KC * depth**2 + 0.5 * KC * cap**2)


def test_stick_below_the_cap_is_elastic():
    x, v = _setup(1e-4)
    v[3, 1] = 1e-3
    ut = np.zeros((1, 3))
    f, _, _, dslip = _call(x, v, 0.3, 1e-3, ut)  # u_t = 1e-6 < cap = 3e-5
    assert dslip == 0.0 and np.isclose(f[3, 1], -KC * 1e-6)


def test_sliding_block_stops_after_v0_squared_over_2_mu_g():
    """A node of mass m pressed by N onto a fixed face, launched at v₀: it decelerates at
    μ N / m and stops after s = m v₀² / (2 μ N); friction dissipates ½ m v₀²."""
    m, big_n, mu, v0 = 1e-3, 10.0, 0.4, 1.0
    dt = 0.05 * np.sqrt(m / KC)
    x, v = _setup(big_n / KC)  # at rest in the normal direction
    v[3, 0] = v0
    ut = np.zeros((1, 3))
    diss = 0.0
    x0 = x[3, 0]
    for _ in range(200000):
        f, _, _, dslip = _call(x, v, mu, dt, ut)
        diss += dslip
        a = (f[3] + np.array([0.0, 0.0, -big_n])) / m
        v[3] += dt * a  # leapfrog on node 3 only (the face is fixed)
        x[3] += dt * v[3]
        if v[3, 0] <= 0.0:
            break
    s = x[3, 0] - x0
    s_exact = m * v0**2 / (2 * mu * big_n)
    assert abs(s / s_exact - 1) < 0.01
    spring = 0.5 * KC * float(ut[0] @ ut[0])  # the stuck spring at the stop (≤ ½ k cap²)
    assert spring <= 0.5 * KC * (mu * big_n / KC) ** 2 * (1 + 1e-9)
    assert abs((diss + spring) / (0.5 * m * v0**2) - 1) < 0.01


def test_zero_friction_is_the_frictionless_kernel_and_clears_history():
    x, v = _setup(1e-4)
    v[3] = [1.0, 2.0, 0.5]
    ut = np.array([[1e-5, 0.0, 0.0]])
    f, e, nact, dslip = _call(x, v, 0.0, 1e-6, ut)
    f0 = np.zeros_like(x)
    e0, n0 = contact_forces(x, FACE, np.array([3]), np.array([0]), KC, np.array([0.5]),
                            np.ones(1, np.uint8), 0.0, f0)
    assert np.allclose(f, f0) and np.isclose(e, e0) and nact == n0 == 1
    assert dslip == 0.0 and np.all(ut == 0.0)
    # out of contact (in front of the face) the spring is cleared too
    ut[:] = 1e-6
    x[3, 2] = 1e-4
    _, _, nact, _ = _call(x, v, 0.3, 1e-6, ut)
    assert nact == 0 and np.all(ut == 0.0)


def test_unarmed_pair_neither_pushes_nor_rubs():
    x, v = _setup(1e-4)
    v[3, 0] = 1.0
    ut = np.zeros((1, 3))
    f, e, nact, dslip = _call(x, v, 0.3, 1e-6, ut, armed=np.zeros(1, np.uint8))
    assert nact == 0 and e == 0.0 and dslip == 0.0 and not f.any()


def test_carry_rows_keeps_history_of_surviving_pairs():
    old_keys = np.array([7, 3, 11])
    rows = np.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    out = carry_rows(old_keys, rows, np.array([11, 5, 3]))
    assert out[:, 0].tolist() == [3.0, 0.0, 2.0]
    assert carry_rows(np.zeros(0, np.int64), np.zeros((0, 3)), np.array([1])).shape == (1, 3)


class FrictionStepper:
    """The Stepper with the contact-phase edit proposed to the solver (a mixin here)."""

    def _rebuild_contact(self):
        old = getattr(self, "_keys", np.zeros(0, np.int64))
        ut = getattr(self, "_ut", np.zeros((0, 3)))
        super()._rebuild_contact()
        self._ut = carry_rows(old, ut, self._keys)

    def contact_phase(self):
        if not self.contact_on:
            return
        if (self.step_index - self.contact_step) % self.scene.contact.rebuild_every == 0:
            self._rebuild_contact()
        s = self.state
        cn, cf = self._cand
        e, _, dfc = contact_forces_friction(s.x, s.v, self._faces, cn, cf, self.kc, self._dmax,
                                            self._armed, self._arm_tol, self._side_tol,
                                            self.scene.contact.friction, self.dt, self._ut, s.f)
        self.ledger.contact_penalty = e
        self.ledger.friction += dfc
        self.contact_friction = getattr(self, "contact_friction", 0.0) + dfc


def test_brittle_crush_with_fragment_friction_closes_the_balance(repo_root):
    """G_c = 2 J/m² on sphere_320: fragments form, rub with μ = 0.3 and the balance closes."""
    from hpcfdem.fdem.scene import load_scene
    from hpcfdem.fdem.solver import Stepper, prepare_mesh, run
    from hpcfdem.fdem.state import build_state
    from hpcfdem.meshing.cohesive import split_for_cohesion

    # the study's law with friction on damaged faces: it breaks into pieces within 4 µm
    sc = load_scene(repo_root / "jobs/sphere_crush.toml",
                    ["cohesive.gc=2.0", "platens.max_displacement=4e-6", "output.snapshots=0",
                     "contact.friction=0.3", "cohesive.law=study", "cohesive.friction=0.3"])
    tm = prepare_mesh(sc, repo_root / "data/bench/sphere_320.msh")
    cls = type("S", (FrictionStepper, Stepper), {})
    st = cls(build_state(split_for_cohesion(tm), sc.material, sc.cohesive, sc.platens), sc, tm)
    res = run(st)
    s = res.summary
    assert s["n_fragments"] >= 2 and s["contact_on_step"] >= 0
    assert st._cand[0].size > 0 and hasattr(st, "contact_friction")  # the phase ran
    assert abs(s["energy_balance_error"]) < 0.01


def test_stepper_phase_books_fragment_friction(repo_root):
    """Every interface of sphere_320 failed (each tet a fragment): a node of a far tet
    pressed into a surface face of another while sliding gets μ N tangentially, the
    reaction goes to the face, and the slip is booked in the ledger's friction term."""
    from hpcfdem.fdem.scene import load_scene
    from hpcfdem.fdem.solver import Stepper, prepare_mesh
    from hpcfdem.fdem.state import build_state
    from hpcfdem.meshing.cohesive import split_for_cohesion

    sc = load_scene(None, ["contact.friction=0.5"])
    tm = prepare_mesh(sc, repo_root / "data/bench/sphere_320.msh")
    cls = type("S", (FrictionStepper, Stepper), {})
    st = cls(build_state(split_for_cohesion(tm), sc.material, sc.cohesive, sc.platens), sc, tm)
    s = st.state
    s.dmg[:] = 1.0
    st.contact_on, st.contact_step, st.step_index = True, 0, 0
    fi = 0
    face = s.surface[fi]
    cent = s.X[s.tets].mean(axis=1)
    b = int(np.argmax(np.linalg.norm(cent - cent[int(s.surface_tet[fi])], axis=1)))
    p = int(s.tets[b, 0])
    nrm = np.cross(s.x[face[1]] - s.x[face[0]], s.x[face[2]] - s.x[face[0]])
    nrm /= np.linalg.norm(nrm)
    tang = np.cross(nrm, [0.0, 0.0, 1.0] if abs(nrm[2]) < 0.9 else [1.0, 0.0, 0.0])
    tang /= np.linalg.norm(tang)
    s.x[p] = s.x[face].mean(axis=0) + 1e-9 * nrm  # in front: armed at the rebuild
    s.f[:] = 0.0
    st.contact_phase()
    assert st._armed.any()
    s.x[p] -= 1.1e-8 * nrm  # now 1e-8 m deep, sliding along tang
    s.v[p] = 5.0 * tang
    total = 0.0
    for k in range(1, 40):
        st.step_index = k
        s.f[:] = 0.0
        f0 = st.ledger.friction
        st.contact_phase()
        total += st.ledger.friction - f0
        s.x[p] += st.dt * s.v[p]
    fn = st.kc * 1e-8
    ft = s.f[p] - (s.f[p] @ nrm) * nrm
    assert np.isclose(np.linalg.norm(ft), 0.5 * fn, rtol=1e-3)
    assert ft @ tang < 0  # against the sliding
    assert np.allclose(s.f[face].sum(axis=0), -s.f[p], rtol=1e-6, atol=1e-12 * fn)
    slid = 39 * st.dt * 5.0
    assert np.isclose(total, 0.5 * fn * (slid - 0.5 * fn / st.kc), rtol=1e-3)

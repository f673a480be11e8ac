"""The two interface laws on one interface against their closed forms.

One unit-area interface in the z = 0 plane (three node pairs of weight 1/3), side B moved
along a fixed path: the energy dissipated to failure is G in every mode mix, damage is
irreversible with secant unloading, the law does not change under a rigid rotation, a
renumbering of the face's nodes or a swap of its sides, and the Mohr–Coulomb law initiates
at the tension cut-off in opening and at c + tan φ p in shear under a pressure p.
"""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.cohesive_law import mohr_coulomb_law, study_law
from hpcfdem.fdem.kernels_interfaces import interface_forces
from hpcfdem.fdem.state import frame_weights

K = 1e16  # [Pa/m]
SN, T1, T2, GC = 25.3e6, 12.6e6, 8.7e6, 100.0
C, PHI, GC2 = 10.65e6, 48.0, 200.0
LAWS = {"study": study_law(SN, T1, T2, GC, 0.0),
        "mohr_coulomb": mohr_coulomb_law(SN, C, PHI, GC, GC2, 0.0)}
TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]) * np.sqrt(2.0)
IFACE = np.array([[0, 1, 2, 3, 4, 5]])


class Interface:
    """The interface, its damage and slip history, and one call of the kernel."""

    def __init__(self, law, tri=TRI, iface=IFACE):
        self.law = law
        self.tri = tri
        self.iface = iface
        self.dmg = np.zeros((1, 3))
        self.slip = np.zeros((1, 3, 3))
        self.w = frame_weights(np.concatenate([tri, tri]), iface)  # the reference

    def load(self, opening, rotation=None):
        """Side B displaced by ``opening`` (3,) [m], the pair rotated rigidly by
        ``rotation``; returns (traction on side B [Pa] (3,), fracture dissipation [J])."""
        rotation = np.eye(3) if rotation is None else rotation
        x = np.concatenate([self.tri, self.tri + opening]) @ rotation.T
        f = np.zeros_like(x)
        _, d_frac, _, _ = interface_forces(x, self.iface, np.array([0]), np.array([1.0]),
                                           np.array([K]), self.w, self.law, self.dmg,
                                           self.slip, f)
        return f[3:].sum(axis=0) @ rotation, d_frac


def _dissipated_to_failure(law, direction, n=40000):
    """Energy dissipated along the straight opening path ``direction`` until D = 1 [J]."""
    it = Interface(law)
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    total = 0.0
    for d in np.linspace(0.0, 1.5 * 2.0 * max(GC, GC2) / T2, n):
        total += it.load(d * u)[1]
    assert np.all(it.dmg == 1.0)
    return total


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0])
@pytest.mark.parametrize("name", ["study", "mohr_coulomb"])
def test_the_energy_to_failure_is_g_in_every_mode_mix(name, theta):
    t = np.radians(theta)
    # opening in the (n, t1) plane: n = +z, t1 = global x (the face's reference frame)
    w = _dissipated_to_failure(LAWS[name], [np.sin(t), 0.0, np.cos(t)])
    beta = np.sin(t) ** 2  # the shear fraction of δ²
    g = GC if name == "study" else GC + (GC2 - GC) * beta
    # G × A (A = 1 m²); the kernel books ½ K δ² ΔD at the end of each increment, a right
    # Riemann sum of ∫ ½ K δ² dD that the fine path makes exact to a few 1e-3
    assert w == pytest.approx(g * 1.0, rel=3e-3)


@pytest.mark.parametrize("name", ["study", "mohr_coulomb"])
def test_damage_is_irreversible_and_unloading_is_secant(name):
    it = Interface(LAWS[name])
    d0 = SN / K  # the initiation opening in mode I [m]
    it.load(np.array([0.0, 0.0, 3.0 * d0]))
    d1 = it.dmg.copy()
    assert 0.0 < d1.min() <= d1.max() < 1.0
    t, w = it.load(np.array([0.0, 0.0, 1.5 * d0]))  # unload half-way
    np.testing.assert_array_equal(it.dmg, d1)
    assert w == 0.0
    assert -t[2] == pytest.approx((1.0 - d1[0, 0]) * K * 1.5 * d0, rel=1e-12)  # secant
    it.load(np.zeros(3))
    np.testing.assert_array_equal(it.dmg, d1)
    it.load(np.array([0.0, 0.0, 3.0 * d0]))  # reload to the earlier maximum: no growth
    np.testing.assert_allclose(it.dmg, d1, rtol=0, atol=1e-14)
    it.load(np.array([0.0, 0.0, 4.0 * d0]))
    assert np.all(it.dmg > d1)


def _rotation(axis, degrees):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


@pytest.mark.parametrize("name", ["study", "mohr_coulomb"])
def test_a_rigid_rotation_changes_nothing(name):
    # sheared at 12 MPa along a direction between t1 and t2 (the study's strengths differ)
    # a face of grain size (10 µm edges): nm openings of positions of that size keep 12
    # digits, where a 1 m face would keep 7
    small = 1e-5 * TRI
    shear = 12e6 / K * np.array([np.cos(1.2), np.sin(1.2), 0.0])
    ref = Interface(LAWS[name], small)
    t_ref, _ = ref.load(shear)
    assert ref.dmg.max() > 0.05
    for axis, deg in (([0, 0, 1], 90.0), ([1, 0, 0], 90.0), ([1, 1, 1], 120.0),
                      ([0.3, -0.5, 0.8], 37.0)):
        rot = Interface(LAWS[name], small)
        t_rot, _ = rot.load(shear, _rotation(axis, deg))
        np.testing.assert_allclose(rot.dmg, ref.dmg, rtol=0, atol=1e-12)
        np.testing.assert_allclose(t_rot, t_ref, rtol=0, atol=1e-9 * np.abs(t_ref).max())


@pytest.mark.parametrize("name", ["study", "mohr_coulomb"])
def test_node_order_and_sides_change_nothing(name):
    shear = 12e6 / K * np.array([np.cos(1.2), np.sin(1.2), 0.0])
    ref = Interface(LAWS[name])
    ref.load(shear)
    assert ref.dmg.max() > 0.05
    for perm in ([1, 2, 0], [2, 1, 0]):
        it = Interface(LAWS[name], TRI[perm])
        it.load(shear)
        np.testing.assert_allclose(np.sort(it.dmg), np.sort(ref.dmg), rtol=0, atol=1e-12)
    # side A and B swapped: B is the fixed face, A moves by −opening
    sw = Interface(LAWS[name], iface=np.array([[3, 4, 5, 0, 1, 2]]))
    sw.load(shear)
    np.testing.assert_allclose(sw.dmg, ref.dmg, rtol=0, atol=1e-12)


def _initiation_traction(law, normal_opening, shear_dir, n=20000, top=200e6):
    """The shear traction [Pa] at the first increment that damages, along a shear path at
    the fixed normal opening ``normal_opening`` [m]."""
    it = Interface(law)
    prev = 0.0
    for s in np.linspace(0.0, top / K, n):
        t, _ = it.load(np.array([0.0, 0.0, normal_opening]) + s * np.asarray(shear_dir))
        if it.dmg.max() > 0.0:
            return prev
        prev = float(np.hypot(t[0], t[1]))
    raise AssertionError("no initiation")


@pytest.mark.parametrize("pressure", [0.0, 20e6, 100e6])
def test_mohr_coulomb_shear_strength_grows_with_pressure(pressure):
    tau = _initiation_traction(LAWS["mohr_coulomb"], -pressure / K, [0.6, 0.8, 0.0])
    expected = C + np.tan(np.radians(PHI)) * pressure
    assert tau == pytest.approx(expected, rel=3e-3)  # increments of 1e4 Pa


def test_the_study_law_ignores_pressure():
    free = _initiation_traction(LAWS["study"], 0.0, [1.0, 0.0, 0.0])
    pressed = _initiation_traction(LAWS["study"], -100e6 / K, [1.0, 0.0, 0.0])
    assert free == pytest.approx(T1, rel=2e-3) and pressed == pytest.approx(T1, rel=2e-3)


def test_mohr_coulomb_tension_cut_off():
    it = Interface(LAWS["mohr_coulomb"])
    d0 = SN / K
    for frac in np.linspace(0.9, 1.1, 201):
        # mode I with a small shear that alone is far below the cohesion
        t, _ = it.load(np.array([0.05 * d0, 0.0, frac * d0]))
        if it.dmg.max() > 0.0:
            break
    assert frac == pytest.approx(1.0, abs=2e-3)

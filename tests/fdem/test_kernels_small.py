"""Small known-answer checks of the cohesive law, the platens, contact and fragments."""

from __future__ import annotations

import numpy as np

from hpcfdem.fdem.cohesive_law import study_law
from hpcfdem.fdem.contact import build_candidates, platen_forces
from hpcfdem.fdem.fragments import fragment_labels, fragment_volumes
from hpcfdem.fdem.kernels_interfaces import interface_forces
from hpcfdem.fdem.state import frame_weights

from .reference_kernels import contact_forces

K = 1e16
SN, T1, T2, GC = 25.3e6, 12.6e6, 8.7e6, 100.0


def _one_interface(opening):
    """One unit-area interface in the z = 0 plane, side B displaced by ``opening``."""
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]) * np.sqrt(2.0)
    x = np.concatenate([tri, tri + opening])
    iface = np.array([[0, 1, 2, 3, 4, 5]])
    return x, iface


def _call(x, iface, dmg, mu=0.0, slip=None):
    f = np.zeros_like(x)
    slip = np.zeros((1, 3, 3)) if slip is None else slip
    # the face is the z = 0 plane: t1 = global x, t2 = global y
    out = interface_forces(x, iface, np.array([0]), np.array([1.0]), np.array([K]),
                           frame_weights(x, iface), study_law(SN, T1, T2, GC, mu), dmg, slip,
                           f)
    return out, f


def test_elastic_normal_opening_gives_k_delta():
    d = 0.5 * SN / K
    x, iface = _one_interface(np.array([0.0, 0.0, d]))
    dmg = np.zeros((1, 3))
    (e, frac, fr, nf), f = _call(x, iface, dmg)
    assert np.isclose(f[3:, 2].sum(), -K * d * 1.0)  # pulls B back
    assert np.isclose(e, 0.5 * K * d * d) and frac == 0 and nf == 0 and not dmg.any()


def test_shear_strengths_per_direction():
    # along t2 (y) the weaker strength 8.7 MPa initiates damage, along t1 (x) it does not
    d = 10e6 / K
    for direction, damaged in (([d, 0, 0], False), ([0, d, 0], True)):
        x, iface = _one_interface(np.array(direction))
        dmg = np.zeros((1, 3))
        _call(x, iface, dmg)
        assert bool(dmg.any()) is damaged


def test_compression_never_damages():
    x, iface = _one_interface(np.array([0.0, 0.0, -1e3 * SN / K]))
    dmg = np.zeros((1, 3))
    (e, frac, _, _), f = _call(x, iface, dmg)
    assert not dmg.any() and frac == 0
    assert np.isclose(f[3:, 2].sum(), 1e3 * SN)  # full penalty in compression


def test_damage_is_irreversible_and_failure_counts():
    dmg = np.zeros((1, 3))
    x, iface = _one_interface(np.array([0.0, 0.0, 0.5 * 2 * GC / SN]))  # half way
    _call(x, iface, dmg)
    d_half = dmg.copy()
    assert np.all((d_half > 0.9) & (d_half < 1.0))  # D = δf(δ−δ0)/(δ(δf−δ0)) ≈ 1 − δ0/δ
    x, iface = _one_interface(np.array([0.0, 0.0, 0.0]))  # closed again
    _call(x, iface, dmg)
    assert np.array_equal(dmg, d_half)
    x, iface = _one_interface(np.array([0.0, 0.0, 2.0 * GC / SN * 1.01]))
    (_, _, _, nf), f = _call(x, iface, dmg)
    assert nf == 3 and np.all(dmg == 1.0) and np.abs(f).max() == 0.0


def test_failed_interface_in_compression_carries_coulomb_friction():
    dmg = np.ones((1, 3))
    slip = np.zeros((1, 3, 3))
    dn = -1e-3 * SN / K
    x, iface = _one_interface(np.array([1e-6, 0.0, dn]))  # large slip along x
    (e, _, fric, _), f = _call(x, iface, dmg, mu=0.5, slip=slip)
    fn = -K * dn
    assert np.isclose(f[3:, 2].sum(), fn)
    assert np.isclose(-f[3:, 0].sum(), 0.5 * fn)  # at the Coulomb cap
    assert fric > 0


def test_platen_penalty_and_reaction():
    x = np.array([[0.0, 0.0, -1e-9], [0.0, 0.0, 0.5], [0.0, 0.0, 1.0 + 2e-9]])
    v = np.zeros_like(x)
    f = np.zeros_like(x)
    ut = np.zeros((3, 2))
    fb, ft, e, _, gmax = platen_forces(x, v, np.arange(3), np.full(3, 1e6), 0.0, 1.0, 0.3,
                                       1e-9, ut, f)
    assert np.isclose(fb, 1e-3) and np.isclose(ft, 2e-3) and np.isclose(gmax, 2e-9)
    assert np.isclose(f[0, 2], 1e-3) and np.isclose(f[2, 2], -2e-3) and f[1, 2] == 0
    assert np.isclose(e, 0.5 * 1e6 * (1e-18 + 4e-18))


def test_node_to_face_contact_pushes_out():
    # face (outward +z) of fragment 0 at z = 0, node of fragment 1 slightly below it
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.2, 0.2, -1e-3]])
    faces = np.array([[0, 1, 2]])
    cn, cf = build_candidates(x, faces, faces.copy(), np.array([0]), np.array([3]),
                              np.array([3]), np.array([1]), 1.5, 0.01)
    assert cn.tolist() == [3] and cf.tolist() == [0]
    f = np.zeros_like(x)
    armed = np.ones(1, np.uint8)  # an armed pair (it came from outside)
    e, nact = contact_forces(x, faces, cn, cf, 1e6, np.array([0.1]), armed, 0.0, f)
    assert nact == 1 and np.isclose(f[3, 2], 1e3) and np.isclose(f[:3, 2].sum(), -1e3)
    # same fragment: no candidate
    cn, _ = build_candidates(x, faces, faces.copy(), np.array([1]), np.array([3]),
                             np.array([3]), np.array([1]), 1.5, 0.01)
    assert cn.size == 0


def test_fragments_split_where_interfaces_failed():
    # a chain of 4 tets 0-1-2-3 joined by 3 interfaces; the middle one has failed
    iface_tets = np.array([[0, 1], [1, 2], [2, 3]])
    dmg = np.array([[0.5, 0.5, 0.5], [1.0, 1.0, 1.0], [0.0, 1.0, 0.0]])
    vol = np.array([1.0, 1.0, 3.0, 1.0])
    lab = fragment_labels(4, iface_tets, dmg, vol)
    assert lab[0] == lab[1] and lab[2] == lab[3] and lab[0] != lab[2]
    assert lab[2] == 0  # the larger fragment first
    assert fragment_volumes(lab, vol).tolist() == [4.0, 2.0]


def test_damage_is_the_bilinear_softening_within_a_few_ulps():
    # D = δmf (δm − δm0) / (δm (δmf − δm0)), δm0 = δm / r, δmf = 2 G_c / (K δm0), evaluated
    # exactly (fractions) from the doubles the kernel forms: the z = 0 face has the frame
    # n = z, t1 = x, t2 = y exactly, and pair 0 sits at the origin, so its (δn, δ1, δ2)
    # are the opening's components (the other pairs' openings are rounded by x_a + Δ)
    import math
    from fractions import Fraction as Fr

    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2])  # opening or shear, never pressed
        direction /= np.linalg.norm(direction)
        d1, d2, dn = direction * np.exp(rng.uniform(np.log(3e-9), np.log(7e-6)))
        # r as the kernel forms it (inverse strengths, then the largest ratio times K)
        r = max(dn * (1.0 / SN), abs(d1) * (1.0 / T1), abs(d2) * (1.0 / T2)) * K
        if r <= 1.0:
            continue
        dmg = np.zeros((1, 3))
        _call(*_one_interface(np.array([d1, d2, dn])), dmg)
        sq = dn * dn + d1 * d1 + d2 * d2
        dm2 = Fr(sq)  # δm² exactly; δm itself cancels out of the definition
        rr, kk, g = Fr(r), Fr(K), Fr(GC)
        # δm0 = δm/r, δmf = 2 g r/(K δm): D = 2 g r (r − 1)/(2 g r² − K δm²)
        exact = min(2 * g * rr * (rr - 1) / (2 * g * rr * rr - kk * dm2), Fr(1))
        worst = max(worst, abs(dmg[0, 0] - float(exact)) / math.ulp(float(exact)))
    assert worst <= 4.0

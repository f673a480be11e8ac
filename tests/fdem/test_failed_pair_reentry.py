"""A failed interface pair's compression penalty switches on only from in front.

A failed pair (D = 1) carries its compression penalty only while it faces its partner
(sliding and opening below the face size). A pair that comes back into that range
already behind its partner must not be pushed: its penalty energy ½ K δn² A₀/3 would
appear from nothing (a shattered grain without fragment contact was stopped by the
energy alarm after such a switch-on, 22 mJ in one step)."""

from __future__ import annotations

import numpy as np

from hpcfdem.fdem.cohesive_law import study_law
from hpcfdem.fdem.kernels_interfaces import interface_forces
from hpcfdem.fdem.state import frame_weights

K = 1e16  # interface penalty [Pa/m]


def _failed_pair_step(opening, dmg, slip):
    """The full law of one failed unit-area interface in the z = 0 plane (t1 = x), its
    side B displaced by ``opening`` [m]: (elastic energy [J], z force on side B [N])."""
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]) * np.sqrt(2.0)
    x = np.concatenate([tri, tri + np.asarray(opening)])
    iface = np.array([[0, 1, 2, 3, 4, 5]])
    f = np.zeros_like(x)
    e, _, _, _ = interface_forces(x, iface, np.array([0]), np.array([1.0]), np.array([K]),
                                  frame_weights(x, iface), study_law(25.3e6, 1e9, 1e9, 100.0,
                                                                     0.0), dmg, slip, f)
    return e, f[3:, 2].sum()


def test_failed_pair_back_in_range_behind_its_partner_does_not_push():
    dmg = np.ones((1, 3))
    slip = np.zeros((1, 3, 3))
    dn = -1e-4
    e, fz = _failed_pair_step([0.5, 0.0, dn], dmg, slip)  # facing its partner: pushed
    assert np.isclose(fz, -K * dn) and np.isclose(e, 0.5 * K * dn * dn)
    e, fz = _failed_pair_step([1.2, 0.0, dn], dmg, slip)  # slid beyond the face size
    assert e == 0.0 and fz == 0.0
    # back in range, still behind: it did not close through the face, so no penalty
    # (½ K δn² from nothing otherwise)
    e, fz = _failed_pair_step([0.8, 0.0, dn], dmg, slip)
    assert e == 0.0 and fz == 0.0
    e, fz = _failed_pair_step([0.8, 0.0, 1e-9], dmg, slip)  # in front: faces its partner
    assert e == 0.0 and fz == 0.0
    e, fz = _failed_pair_step([0.8, 0.0, dn], dmg, slip)  # closes through the face: pushed
    assert np.isclose(fz, -K * dn) and np.isclose(e, 0.5 * K * dn * dn)


def test_failed_pair_opened_wide_closes_again_with_its_penalty():
    dmg = np.ones((1, 3))
    slip = np.zeros((1, 3, 3))
    _failed_pair_step([0.0, 0.0, 1.5], dmg, slip)  # opened beyond the face size
    e, fz = _failed_pair_step([0.0, 0.0, 0.1], dmg, slip)  # back, in front
    assert e == 0.0 and fz == 0.0
    e, fz = _failed_pair_step([0.0, 0.0, -1e-4], dmg, slip)
    assert np.isclose(fz, K * 1e-4)

"""The static reference solver (hpcfdem.fdem.static_reference) against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.static_reference import (
    platen_forces_static,
    quadratic_tets,
    stiffness_matrix,
)
from hpcfdem.meshing.tets import box_mesh

E, NU = 94.4e9, 0.118
L, H = 2e-4, 3e-4


@pytest.mark.parametrize("order", [1, 2])
def test_box_between_frictionless_platens_is_uniaxial_stress(order):
    """A box squeezed by frictionless platens is in uniaxial stress: F = E A D / H
    exactly for both elements (the linear field lies in both spaces)."""
    m = box_mesh((3, 3, 4), (L, L, H))
    pts, tets = m.points, m.tets
    if order == 2:
        pts, tets = quadratic_tets(pts, tets)
    d = np.array([1e-7, 3e-7])
    f, nc = platen_forces_static(pts, tets, E, NU, d)
    np.testing.assert_allclose(f, E * L * L * d / H, rtol=1e-6)
    n_face = int(np.sum(np.isclose(pts[:, 2], H)))
    assert nc.tolist() == [[n_face, n_face]] * 2


@pytest.mark.parametrize("order", [1, 2])
def test_stiffness_has_six_rigid_body_modes(order):
    m = box_mesh((2, 2, 2), (L, L, H))
    pts, tets = m.points, m.tets
    if order == 2:
        pts, tets = quadratic_tets(pts, tets)
    K = stiffness_matrix(pts, tets, E, NU)
    assert abs(K - K.T).max() < 1e-9 * abs(K).max()
    x, y, z = pts.T
    one, zero = np.ones_like(x), np.zeros_like(x)
    for mode in ((one, zero, zero), (-y, x, zero), (zero, -z, y)):
        u = np.stack(mode, axis=1).ravel()
        assert np.abs(K @ u).max() < 1e-9 * abs(K).max() * np.abs(u).max()
    ev = np.linalg.eigvalsh(K.toarray())
    assert np.sum(ev < 1e-9 * ev.max()) == 6


def test_quadratic_tets_project_surface_midsides_to_the_radius():
    """Midside nodes of surface edges sit on the sphere through their end nodes; interior
    ones stay at the edge midpoints."""
    m = box_mesh((2, 2, 2), (2.0, 2.0, 2.0), origin=(-1.0, -1.0, -1.0))
    pts, tets = quadratic_tets(m.points, m.tets, m.boundary, project_radius=True)
    ends = np.sort(np.stack([tets[:, 0], tets[:, 1]], axis=1), axis=1)
    mid = tets[:, 4]
    r_mid = np.linalg.norm(pts[mid], axis=1)
    r_end = 0.5 * np.linalg.norm(pts[ends], axis=2).sum(axis=1)
    surf = set(map(tuple, np.sort(m.boundary[:, :2], axis=1).tolist()))
    surf |= set(map(tuple, np.sort(m.boundary[:, 1:], axis=1).tolist()))
    surf |= set(map(tuple, np.sort(m.boundary[:, [0, 2]], axis=1).tolist()))
    on = np.array([tuple(e) in surf for e in ends.tolist()])
    assert on.any() and (~on).any()
    np.testing.assert_allclose(r_mid[on], r_end[on], rtol=1e-12)
    np.testing.assert_allclose(pts[mid[~on]], 0.5 * pts[ends[~on]].sum(axis=1), rtol=1e-12)
    assert pts.shape[0] == m.points.shape[0] + np.unique(np.concatenate(
        [np.sort(m.tets[:, list(p)], axis=1) for p in ((0, 1), (1, 2), (0, 2), (0, 3),
                                                       (1, 3), (2, 3))]), axis=0).shape[0]

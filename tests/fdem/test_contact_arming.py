"""Fragment contact accepts no penetration at detection: a node found deep behind a face
of another fragment when the pair first appears injects no energy (it used to get the
penalty ½ k d² at once, up to d = half an element); a node that approaches from outside
is pushed, and keeps being pushed across candidate rebuilds."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.contact import carry_armed, pair_keys
from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import build_stepper

from .reference_kernels import contact_forces


def _unit_normal(x, face):
    n = np.cross(x[face[1]] - x[face[0]], x[face[2]] - x[face[0]])
    return n / np.linalg.norm(n)


@pytest.fixture()
def shattered(repo_root):
    """The 320 sphere with every interface failed: each tet is its own fragment."""
    st = build_stepper(load_scene(None, []), repo_root / "data/bench/sphere_320.msh")
    s = st.state
    s.dmg[:] = 1.0
    st.contact_on = True
    st.contact_step = 0
    st.step_index = 0
    # a surface face F of tet A and a node p of the tet farthest from A
    fi = 0
    a = int(s.surface_tet[fi])
    cent = s.X[s.tets].mean(axis=1)
    b = int(np.argmax(np.linalg.norm(cent - cent[a], axis=1)))
    p = int(s.tets[b, 0])
    assert s.orig[p] not in s.orig[s.surface[fi]]
    return st, fi, p


def _place(st, fi, p, depth):
    """Put node p at the centroid of surface face fi, ``depth`` [m] in front (+) of it."""
    s = st.state
    face = s.surface[fi]
    s.x[p] = s.x[face].mean(axis=0) + depth * _unit_normal(s.x, face)


def _contact(st):
    st.state.f[:] = 0.0
    st.contact_phase()
    return st.ledger.contact_penalty, st.state.f.copy()


def test_pair_deep_at_detection_injects_no_energy(shattered):
    st, fi, p = shattered
    st._rebuild_contact()  # face depth limits d_max of this surface
    dmax = float(st._dmax[fi])
    _place(st, fi, p, -0.5 * dmax)  # deep behind a non-partner face at detection
    e, f = _contact(st)  # step 0: a rebuild step
    cn, cf = st._cand
    assert np.any((cn == p) & (cf == fi))  # the broad phase found the pair ...
    assert np.all(f[p] == 0.0)  # ... and the narrow phase does not push it
    # the old rule booked ½ k (d_max/2)² here at once
    assert e < 1e-6 * 0.5 * st.kc * (0.5 * dmax) ** 2


def test_pair_from_outside_is_pushed_and_stays_armed_over_rebuilds(shattered):
    st, fi, p = shattered
    st._rebuild_contact()
    dmax = float(st._dmax[fi])
    _place(st, fi, p, 0.01 * dmax)  # in front of the face when the pair is found
    e, f = _contact(st)
    assert np.all(f[p] == 0.0)
    st.step_index = 1  # not a rebuild step: the pair approaches and penetrates
    depth = 0.2 * dmax
    _place(st, fi, p, -depth)
    e, f = _contact(st)
    n = _unit_normal(st.state.x, st.state.surface[fi])
    assert np.isclose(f[p] @ n, st.kc * depth, rtol=1e-9)
    assert e >= 0.5 * st.kc * depth**2 * (1 - 1e-9)
    st.step_index = st.scene.contact.rebuild_every  # a rebuild keeps the pair armed
    e2, f2 = _contact(st)
    assert np.isclose(f2[p] @ n, st.kc * depth, rtol=1e-9)
    assert np.isclose(e2, e, rtol=1e-12)


def test_armed_flags_follow_the_pair_when_face_indices_shift():
    # 2 surface faces; failed interfaces [7] then [3, 7]: the faces of 7 move by 2 slots
    keys0 = pair_keys(np.array([5, 6, 9]), np.array([1, 2, 3]), 2, np.array([7]), 10)
    keys1 = pair_keys(np.array([9, 5, 6, 8]), np.array([5, 1, 3, 2]), 2, np.array([3, 7]),
                      10)
    armed = carry_armed(keys0, np.array([1, 0, 1], np.uint8), keys1)
    # (9, side 1 of 7), (5, surface 1), (6, side 0 of 7), (8, side 0 of 3: new)
    assert armed.tolist() == [1, 1, 0, 0]


def test_unarmed_kernel_pair_arms_in_front_of_the_plane():
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.2, 0.2, -0.3]])
    faces = np.array([[0, 1, 2]])
    cn, cf = np.array([3]), np.array([0])
    armed = np.zeros(1, np.uint8)
    f = np.zeros_like(x)
    e, nact = contact_forces(x, faces, cn, cf, 1e6, np.array([0.5]), armed, 1e-3, f)
    assert e == 0.0 and nact == 0 and armed[0] == 0 and not f.any()
    x[3, 2] = 1e-2  # back in front: armed, no force
    e, nact = contact_forces(x, faces, cn, cf, 1e6, np.array([0.5]), armed, 1e-3, f)
    assert armed[0] == 1 and nact == 0
    x[3, 2] = -0.1
    e, nact = contact_forces(x, faces, cn, cf, 1e6, np.array([0.5]), armed, 1e-3, f)
    assert nact == 1 and np.isclose(e, 0.5 * 1e6 * 0.01) and np.isclose(f[3, 2], 1e5)


def test_pair_that_went_beyond_d_max_does_not_push_on_its_way_back():
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.2, 0.2, 1e-2]])
    faces = np.array([[0, 1, 2]])
    cn, cf = np.array([3]), np.array([0])
    armed = np.zeros(1, np.uint8)
    f = np.zeros_like(x)
    dmax = np.array([0.5])
    contact_forces(x, faces, cn, cf, 1e6, dmax, armed, 1e-3, f)  # in front: armed
    x[3, 2] = -0.2  # pushed
    e, nact = contact_forces(x, faces, cn, cf, 1e6, dmax, armed, 1e-3, f)
    assert nact == 1
    x[3, 2] = -0.6  # through the face's depth: let go, and disarmed
    e, nact = contact_forces(x, faces, cn, cf, 1e6, dmax, armed, 1e-3, f)
    assert nact == 0 and armed[0] == 0
    x[3, 2] = -0.3  # back within d_max from behind: no energy from nothing
    f[:] = 0.0
    e, nact = contact_forces(x, faces, cn, cf, 1e6, dmax, armed, 1e-3, f)
    assert e == 0.0 and nact == 0 and not f.any()
    x[3, 2] = 1e-2  # only in front of the face again does it re-arm
    contact_forces(x, faces, cn, cf, 1e6, dmax, armed, 1e-3, f)
    assert armed[0] == 1

"""A contact penalty switches on only where the node crosses the face.

A node–face contact pair pushes only while the node is over the face. A node that comes
over the face across its edge, already behind the face's plane, must not be pushed: its
penalty energy ½ k d² would appear from nothing (a shattered grain was stopped by the
energy alarm after such a switch-on kicked a fragment away)."""

from __future__ import annotations

import numpy as np

from .reference_kernels import contact_forces

KC = 1e6  # contact penalty [N/m]


def _contact_step(node, armed, dmax=0.5, tol=1e-3):
    """Node 3 at ``node`` against the face z = 0 (outward +z) of nodes 0–2:
    (penalty energy [J], active pairs, z force on the node [N])."""
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], node])
    f = np.zeros_like(x)
    e, nact = contact_forces(x, np.array([[0, 1, 2]]), np.array([3]), np.array([0]), KC,
                             np.array([dmax]), armed, tol, f)
    return e, nact, f[3, 2]


def test_node_entering_a_face_from_beside_it_at_depth_is_not_pushed():
    armed = np.zeros(1, np.uint8)
    _contact_step([1.0, 1.0, 0.01], armed)  # in front of the plane, beside the face
    assert armed[0] == 1
    # behind the plane but beside the face (it passed the face's edge, not the face) ...
    e, nact, _ = _contact_step([1.0, 1.0, -0.2], armed)
    assert nact == 0
    # ... then over the face at that depth: ½ k d² from nothing if it were pushed
    e, nact, fz = _contact_step([0.2, 0.2, -0.2], armed)
    assert e == 0.0 and nact == 0 and fz == 0.0
    _contact_step([0.2, 0.2, 0.01], armed)  # in front of the face again: armed
    e, nact, fz = _contact_step([0.2, 0.2, -0.2], armed)  # through the face: pushed
    assert nact == 1 and np.isclose(fz, KC * 0.2)


def test_node_sliding_onto_a_neighbour_face_keeps_being_pushed():
    # a node held just behind the plane slides from beside the face onto it: the
    # hand-over between neighbouring faces of a surface, at the depth a contact holds
    armed = np.ones(1, np.uint8)
    depth = 1e-4  # below the side tolerance (10 × tol here)
    e, nact, _ = _contact_step([1.0, 1.0, -depth], armed)
    assert nact == 0 and armed[0] == 1
    e, nact, fz = _contact_step([0.2, 0.2, -depth], armed)
    assert nact == 1 and np.isclose(fz, KC * depth)

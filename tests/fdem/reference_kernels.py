"""Reference kernels that only the tests call.

contact_forces(x, faces, cand_node, cand_face, kc, d_max, armed, arm_tol, f)
    the frictionless node-to-face penalty: :func:`hpcfdem.fdem.contact.
    contact_forces_friction` with μ = 0 (the step calls that kernel directly)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hpcfdem.fdem.contact import ARM_TOLERANCE, SIDE_TOLERANCE, contact_forces_friction

_SIDE_PER_ARM = SIDE_TOLERANCE / ARM_TOLERANCE


@njit(cache=True, fastmath=True)
def contact_forces(x, faces, cand_node, cand_face, kc, d_max, armed, arm_tol, f):
    """Narrow phase: frictionless node-to-face penalty on the candidate pairs: the
    normal part of :func:`contact_forces_friction` (μ = 0; velocities not read). A
    reference entry for the tests (it allocates the unused spring history).

    Parameters
    ----------
    x, f : (n, 3) positions [m], forces (accumulated) [N]
    faces : (m, 3) contact faces (outward);  cand_node, cand_face : (k,) candidate pairs
    kc : penalty stiffness per contact [N/m]
    d_max : (m,) deepest penetration treated per face [m] (half its tet's height)
    armed : (k,) uint8 per pair, 1 once the pair was seen with d ≥ −arm_tol (updated in
        place; an unarmed pair never pushes: no penetration is accepted at detection)
    arm_tol : arming tolerance [m] (``ARM_TOLERANCE`` × the broad-phase margin); the
        side tolerance is taken in the step's ratio, SIDE_TOLERANCE / ARM_TOLERANCE × arm_tol

    Returns
    -------
    (penalty energy [J], number of active contacts)
    """
    ut = np.zeros((cand_node.shape[0], 3))
    e, nact, _ = contact_forces_friction(x, x, faces, cand_node, cand_face, kc, d_max, armed,
                                         arm_tol, _SIDE_PER_ARM * arm_tol, 0.0, 0.0, ut, f)
    return e, nact

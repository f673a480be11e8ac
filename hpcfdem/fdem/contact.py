r"""Contact: rigid platens against surface nodes, and fragment–fragment contact.

Platens (planes z = z_bot facing +z, z = z_top facing −z), penalty per surface node::

    g = z_bot − z_i (> 0: penetration of the bottom platen),  f_z = k_i g
    friction (Coulomb, stick–slip spring with history, Cundall & Strack 1979):
        u_t += v_t dt,  f_t = −k_i u_t,  |f_t| ≤ μ f_n (slip resets u_t to the cap)

Fragment contact, switched on by the solver at the first failure (no search before):

* contact surface = the grain's boundary faces + both faces of every fully failed
  interface; contact nodes = their nodes;
* broad phase (``build_candidates``): a uniform cell list (cell ≥ the largest face box +
  margin) over the contact nodes; every face gathers the nodes of the cells its box
  (grown by the margin) overlaps and keeps those of *another fragment* whose original
  (unsplit) node is not a vertex of the face — the pairs of a failed interface are left
  to the interface kernel, which already acts as their contact;
* narrow phase (``contact_forces_friction``): node-to-face penalty: signed distance d to the face
  plane, contact if −d_max < d < 0 (d_max = half the height of the face's tet, so a node
  beyond a thin tet is never pulled through it) and the projection falls inside the triangle
  (barycentric weights ≥ 0); the reaction is spread to the face nodes by those weights.
  Candidates are rebuilt every ``rebuild_every`` steps with a margin larger than the
  relative motion in that time. Self-contact inside one fragment is not detected.
* arming (no penetration accepted at detection): a pair only pushes once it has been
  *armed*, i.e. seen with d ≥ −tol (tol = ``ARM_TOLERANCE`` × the broad-phase margin) in a
  step where it is a candidate. A pair that approaches from outside is armed at the rebuild
  that finds it (it was farther than the margin at the previous rebuild, so it is still in
  front of the face); a pair that is already deep behind a face when it first appears (a
  node next to a kinked crack, a face that just became a contact face) is not, and never
  pushes unless its node comes back in front of the plane. The armed flag of a pair is
  carried over rebuilds by a stable key (:func:`pair_keys`, :func:`carry_armed`).
  Without this rule a newly found pair could start at a depth of up to d_max, and its
  penalty energy ½ k d² appeared in one step (the G_c ÷ 100 case of the stability bench).
  The tolerance is a thousandth of the margin: at a tenth (a few µm on the bundled
  spheres, more than the depth limit of their thinnest tets) a pair found that deep was
  armed at once and booked ½ k d² in one step. A node that goes
  deeper than d_max disarms its pair: the penalty let go of it there (its energy left the
  ledger), so coming back within d_max from behind must not switch it on at depth again.
  So does a node that is behind the face's plane while its projection falls outside the
  face, deeper than ``SIDE_TOLERANCE`` × the margin: it went past the face's edge, beside
  the face, not through it, and sliding over the face from there it would switch the
  penalty on at its depth (a node 29 µm behind a face's plane, armed long before in front
  of it, entered the face's prism from the side and kicked a fragment away with
  ½ k d² = 6.7 mJ in one step). Shallower than that, a node beside a face is one held by a
  neighbouring face of the same surface, and it is pushed on as it slides onto this one.
* friction (``contact_forces_friction``, ``contact.friction``): Coulomb with a tangential
  penalty spring per pair (Cundall–Strack stick–slip with history, as at the platens; a
  history-free velocity-regularised law is unstable in explicit time at these masses),
  the history carried over rebuilds with the pair keys (:func:`carry_rows`), the slip
  dissipation returned for the friction term of the ledger. With μ = 0 it is the
  frictionless penalty (the tests keep a frictionless reference entry,
  ``tests/fdem/reference_kernels.contact_forces``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# a new pair is armed if d ≥ −ARM_TOLERANCE × margin (see above): arming at depth d books
# ½ k d² at once, so the tolerance only absorbs round-off at coincident crack faces
ARM_TOLERANCE = 1e-3
# an armed node behind the plane but beside the face deeper than SIDE_TOLERANCE × margin
# disarms its pair: shallower, it is a node held by a neighbouring face of the same
# surface (k d at that depth: a few N on the bundled spheres), which it may slide onto
SIDE_TOLERANCE = 1e-2


@njit(cache=True, fastmath=True)
def platen_forces(x, v, nodes, kp, z_bot, z_top, mu, dt, ut, f):
    """Penalty + stick–slip friction of the two platens on ``nodes``, added into f.

    Friction is a Cundall tangential spring with history: u_t += v_t dt, f_t = −k u_t,
    capped at μ f_n (slip; the spring is reset to the cap). The tangential stiffness is
    the normal penalty k. Leaving the platen clears the history.

    Parameters
    ----------
    x, v : (n, 3) positions [m], velocities [m/s];  nodes : (s,) the candidate node ids
        (every node near a platen: :func:`platen_candidates`)
    kp : (n,) penalty stiffness of every node [N/m];  z_bot, z_top : platen planes [m]
    mu : friction coefficient;  dt : time step [s]
    ut : (n, 2) tangential spring extension of every node [m] (history, updated in place)
    f : (n, 3) forces, accumulated [N]

    Returns
    -------
    (F_bot [N] ≥ 0 (+z on the grain), F_top [N] ≥ 0 (−z on the grain),
     penalty energy (normal + tangential springs) [J], slip dissipation of the step [J],
     the deepest penetration of a node into a platen [m])
    """
    fb = 0.0
    ft = 0.0
    e = 0.0
    dslip = 0.0
    gmax = 0.0
    for q in range(nodes.shape[0]):
        i = nodes[q]
        z = x[i, 2]
        g = 0.0
        sign = 0.0
        if z < z_bot:
            g = z_bot - z
            sign = 1.0
        elif z > z_top:
            g = z - z_top
            sign = -1.0
        if g <= 0.0:
            ut[i, 0] = 0.0
            ut[i, 1] = 0.0
            continue
        gmax = g if g > gmax else gmax
        k = kp[i]
        fn = k * g
        e += 0.5 * fn * g
        f[i, 2] += sign * fn
        if sign > 0.0:
            fb += fn
        else:
            ft += fn
        if mu > 0.0:
            ux = ut[i, 0] + v[i, 0] * dt
            uy = ut[i, 1] + v[i, 1] * dt
            un = math.sqrt(ux * ux + uy * uy)
            cap = mu * fn / k
            if un > cap:
                dslip += mu * fn * (un - cap)
                ux *= cap / un
                uy *= cap / un
            ut[i, 0] = ux
            ut[i, 1] = uy
            f[i, 0] -= k * ux
            f[i, 1] -= k * uy
            e += 0.5 * k * (ux * ux + uy * uy)
        else:
            ut[i, 0] = 0.0
            ut[i, 1] = 0.0
    return fb, ft, e, dslip, gmax


def platen_candidates(x: np.ndarray, n: int, z_bot: float, z_top: float,
                      margin: float) -> np.ndarray:
    """Ascending ids among nodes 0..n−1 within ``margin`` [m] of a platen plane or past it:
    the nodes :func:`platen_forces` tests until the next rebuild (x (≥ n, 3) [m])."""
    z = x[:n, 2]
    return np.flatnonzero((z >= z_top - margin) | (z <= z_bot + margin)).astype(np.int64)


@njit(cache=True)
def build_candidates(x, faces, face_orig, face_frag, cnodes, node_orig, node_frag, cell,
                     margin):
    """Broad phase: (node, face) candidate pairs from a uniform cell list.

    Parameters
    ----------
    x : (n, 3) positions;  faces : (m, 3) node ids of the contact faces (outward)
    face_orig : (m, 3) original (unsplit) node ids of the face vertices
    face_frag : (m,) fragment label of each face;  cnodes : (c,) contact node ids
    node_orig, node_frag : (c,) original id and fragment label of each contact node
    cell : cell size [m] (≥ largest face box + 2 margin);  margin : search margin [m]

    Returns
    -------
    (cand_node (k,), cand_face (k,)) int64 arrays
    """
    nc = cnodes.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = np.inf
        hi[d] = -np.inf
    for q in range(nc):
        for d in range(3):
            val = x[cnodes[q], d]
            lo[d] = min(lo[d], val)
            hi[d] = max(hi[d], val)
    dims = np.empty(3, np.int64)
    for d in range(3):
        lo[d] -= cell
        dims[d] = int((hi[d] + cell - lo[d]) / cell) + 1
    ncell = dims[0] * dims[1] * dims[2]
    key = np.empty(nc, np.int64)
    for q in range(nc):
        ix = int((x[cnodes[q], 0] - lo[0]) / cell)
        iy = int((x[cnodes[q], 1] - lo[1]) / cell)
        iz = int((x[cnodes[q], 2] - lo[2]) / cell)
        key[q] = (iz * dims[1] + iy) * dims[0] + ix
    order = np.argsort(key)
    start = np.zeros(ncell + 1, np.int64)
    for q in range(nc):
        start[key[q] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    m = faces.shape[0]
    out_n = np.empty(0, np.int64)
    out_f = np.empty(0, np.int64)
    for rnd in range(2):  # pass 0 counts, pass 1 fills
        cnt = 0
        for fi in range(m):
            bl = np.empty(3)
            bh = np.empty(3)
            for d in range(3):
                a = x[faces[fi, 0], d]
                b = x[faces[fi, 1], d]
                c = x[faces[fi, 2], d]
                bl[d] = min(a, min(b, c)) - margin
                bh[d] = max(a, max(b, c)) + margin
            i0 = max(int((bl[0] - lo[0]) / cell), 0)
            i1 = min(int((bh[0] - lo[0]) / cell), dims[0] - 1)
            j0 = max(int((bl[1] - lo[1]) / cell), 0)
            j1 = min(int((bh[1] - lo[1]) / cell), dims[1] - 1)
            k0 = max(int((bl[2] - lo[2]) / cell), 0)
            k1 = min(int((bh[2] - lo[2]) / cell), dims[2] - 1)
            for kk in range(k0, k1 + 1):
                for jj in range(j0, j1 + 1):
                    for ii in range(i0, i1 + 1):
                        c = (kk * dims[1] + jj) * dims[0] + ii
                        for s in range(start[c], start[c + 1]):
                            q = order[s]
                            if node_frag[q] == face_frag[fi]:
                                continue
                            o = node_orig[q]
                            if o == face_orig[fi, 0] or o == face_orig[fi, 1] or \
                                    o == face_orig[fi, 2]:
                                continue
                            p = cnodes[q]
                            inside = True
                            for d in range(3):
                                if x[p, d] < bl[d] or x[p, d] > bh[d]:
                                    inside = False
                            if not inside:
                                continue
                            if rnd == 1:
                                out_n[cnt] = p
                                out_f[cnt] = fi
                            cnt += 1
        if rnd == 0:
            out_n = np.empty(cnt, np.int64)
            out_f = np.empty(cnt, np.int64)
    return out_n, out_f


@njit(cache=True, fastmath=True)
def contact_forces_friction(x, v, faces, cand_node, cand_face, kc, d_max, armed, arm_tol,
                            side_tol, mu, dt, ut, f):
    """Narrow phase with Coulomb friction: node-to-face penalty + stick–slip spring.

    The normal part is the frictionless penalty (same test, arming, weights). Friction is a
    Cundall–Strack tangential spring per pair with history ``ut`` (the 3-D elastic
    tangential displacement of the node against the face point it touches)::

        v_rel = v_s − (w_a v_a + w_b v_b + w_c v_c),   v_t = v_rel − (v_rel·n) n
        u_t ← (u_t − (u_t·n) n) + v_t dt          (kept in the current tangent plane)
        f_t = −k u_t,   |f_t| ≤ μ f_n             (slip: u_t scaled back to the cap)

    k = kc (the normal penalty; the tangential spring acts ⟂ the normal one, so the stable
    time step computed with kc holds). The slip increment of the step dissipates
    μ f_n (|u_t,trial| − μ f_n/k) (returned), the spring stores ½ k |u_t|² (in the penalty
    energy). A pair out of contact has its spring cleared. Reactions spread to the face
    nodes with the barycentric weights (momentum conserved).

    Parameters
    ----------
    x, v, f : (n, 3) positions [m], velocities [m/s], forces [N] (accumulated)
    faces : (m, 3) contact faces (outward);  cand_node, cand_face : (k,) candidate pairs
    kc : penalty stiffness per contact [N/m]
    d_max : (m,) deepest penetration treated per face [m] (half its tet's height)
    armed : (k,) uint8 per pair, 1 once the pair was seen with d ≥ −arm_tol, 0 again
        once seen with d < −d_max, or with d < −side_tol while its node is not over the
        face (updated in place; an unarmed pair never pushes: no penetration is accepted
        at detection, on the way back from beyond d_max, or from beside the face)
    arm_tol : arming tolerance [m] (``ARM_TOLERANCE`` × the broad-phase margin)
    side_tol : depth [m] below which a node beside the face disarms its pair
        (``SIDE_TOLERANCE`` × the broad-phase margin)
    mu : Coulomb coefficient (0: frictionless)
    dt : time step [s];  ut : (k, 3) tangential spring per pair [m], updated in place
        (carry it over rebuilds with :func:`carry_rows` and :func:`pair_keys`)

    Returns
    -------
    (penalty energy, normal + tangential [J], active contacts, slip dissipation [J])
    """
    e = 0.0
    nact = 0
    dslip = 0.0
    for q in range(cand_node.shape[0]):
        s = cand_node[q]
        fi = cand_face[q]
        i0, i1, i2 = faces[fi, 0], faces[fi, 1], faces[fi, 2]
        e1x = x[i1, 0] - x[i0, 0]
        e1y = x[i1, 1] - x[i0, 1]
        e1z = x[i1, 2] - x[i0, 2]
        e2x = x[i2, 0] - x[i0, 0]
        e2y = x[i2, 1] - x[i0, 1]
        e2z = x[i2, 2] - x[i0, 2]
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        if nn == 0.0:
            ut[q, 0] = 0.0
            ut[q, 1] = 0.0
            ut[q, 2] = 0.0
            continue
        nx /= nn
        ny /= nn
        nz /= nn
        rx = x[s, 0] - x[i0, 0]
        ry = x[s, 1] - x[i0, 1]
        rz = x[s, 2] - x[i0, 2]
        d = rx * nx + ry * ny + rz * nz
        if d >= -arm_tol:
            armed[q] = 1
        elif d < -d_max[fi]:
            armed[q] = 0  # let go beyond d_max: re-armed only from in front of the face
        # armed and behind the plane (so within d_max): pushed if over the face
        inside = armed[q] != 0 and d < 0.0
        wa = 0.0
        wb = 0.0
        wc = 0.0
        if inside:
            px = rx - d * nx
            py = ry - d * ny
            pz = rz - d * nz
            d00 = e1x * e1x + e1y * e1y + e1z * e1z
            d01 = e1x * e2x + e1y * e2y + e1z * e2z
            d11 = e2x * e2x + e2y * e2y + e2z * e2z
            d20 = px * e1x + py * e1y + pz * e1z
            d21 = px * e2x + py * e2y + pz * e2z
            den = d00 * d11 - d01 * d01
            wb = (d11 * d20 - d01 * d21) / den
            wc = (d00 * d21 - d01 * d20) / den
            wa = 1.0 - wb - wc
            inside = wa >= 0.0 and wb >= 0.0 and wc >= 0.0
            if not inside and d < -side_tol:
                # behind the plane beside the face: the node passed the face's edge, not
                # the face; over the face later it must not switch the penalty on at depth
                armed[q] = 0
        if not inside:
            ut[q, 0] = 0.0
            ut[q, 1] = 0.0
            ut[q, 2] = 0.0
            continue
        nact += 1
        fn = -kc * d  # > 0
        e += 0.5 * kc * d * d
        fx = fn * nx
        fy = fn * ny
        fz = fn * nz
        if mu > 0.0:
            vx = v[s, 0] - (wa * v[i0, 0] + wb * v[i1, 0] + wc * v[i2, 0])
            vy = v[s, 1] - (wa * v[i0, 1] + wb * v[i1, 1] + wc * v[i2, 1])
            vz = v[s, 2] - (wa * v[i0, 2] + wb * v[i1, 2] + wc * v[i2, 2])
            vn = vx * nx + vy * ny + vz * nz
            un = ut[q, 0] * nx + ut[q, 1] * ny + ut[q, 2] * nz
            ux = ut[q, 0] - un * nx + (vx - vn * nx) * dt
            uy = ut[q, 1] - un * ny + (vy - vn * ny) * dt
            uz = ut[q, 2] - un * nz + (vz - vn * nz) * dt
            ul = math.sqrt(ux * ux + uy * uy + uz * uz)
            cap = mu * fn / kc
            if ul > cap:
                dslip += mu * fn * (ul - cap)
                sc = cap / ul
                ux *= sc
                uy *= sc
                uz *= sc
            ut[q, 0] = ux
            ut[q, 1] = uy
            ut[q, 2] = uz
            e += 0.5 * kc * (ux * ux + uy * uy + uz * uz)
            fx -= kc * ux
            fy -= kc * uy
            fz -= kc * uz
        else:
            ut[q, 0] = 0.0
            ut[q, 1] = 0.0
            ut[q, 2] = 0.0
        f[s, 0] += fx
        f[s, 1] += fy
        f[s, 2] += fz
        f[i0, 0] -= wa * fx
        f[i0, 1] -= wa * fy
        f[i0, 2] -= wa * fz
        f[i1, 0] -= wb * fx
        f[i1, 1] -= wb * fy
        f[i1, 2] -= wb * fz
        f[i2, 0] -= wc * fx
        f[i2, 1] -= wc * fy
        f[i2, 2] -= wc * fz
    return e, nact, dslip


def carry_rows(old_keys, old_rows, new_keys):
    """(k, …) float history rows of the new candidate pairs: a pair keeps the row it had
    before the rebuild (matched by :func:`pair_keys`), a new pair starts at zero (e.g. the
    friction springs ``ut`` of :func:`contact_forces_friction`)."""
    out = np.zeros((new_keys.shape[0],) + old_rows.shape[1:], old_rows.dtype)
    if old_keys.shape[0] == 0 or new_keys.shape[0] == 0:
        return out
    order = np.argsort(old_keys)
    sk = old_keys[order]
    pos = np.minimum(np.searchsorted(sk, new_keys), sk.shape[0] - 1)
    hit = sk[pos] == new_keys
    out[hit] = old_rows[order[pos[hit]]]
    return out


def pair_keys(cand_node, cand_face, n_surface, failed, n_interfaces):
    """Stable int64 key of each (node, face) candidate pair, the same across rebuilds.

    The contact faces are ``surface faces ++ side-0 faces ++ side-1 faces`` of the failed
    interfaces (in the order of ``failed``); a face's key is its surface index, or
    ``n_surface + 2 × interface id + side``; the pair's key is
    ``node × (n_surface + 2 n_interfaces) + face key``.

    Parameters
    ----------
    cand_node : (k,) global node ids;  cand_face : (k,) indices into the contact faces
    n_surface : number of surface faces;  failed : (q,) failed interface ids (face order)
    n_interfaces : number of interfaces of the grain
    """
    cf = np.asarray(cand_face, np.int64)
    failed = np.asarray(failed, np.int64)
    nq = failed.shape[0]
    fk = cf.copy()
    j = cf - n_surface
    iface = j >= 0
    jj = j[iface]
    fk[iface] = n_surface + 2 * failed[jj % max(nq, 1)] + (jj >= nq)
    return np.asarray(cand_node, np.int64) * (n_surface + 2 * n_interfaces) + fk


def carry_armed(old_keys, old_armed, new_keys):
    """(k,) uint8 armed flags of the new pairs: a pair keeps the flag it had before the
    rebuild (matched by :func:`pair_keys`); a new pair starts unarmed (0)."""
    out = np.zeros(new_keys.shape[0], np.uint8)
    if old_keys.shape[0] == 0 or new_keys.shape[0] == 0:
        return out
    order = np.argsort(old_keys)
    sk = old_keys[order]
    pos = np.minimum(np.searchsorted(sk, new_keys), sk.shape[0] - 1)
    hit = sk[pos] == new_keys
    out[hit] = old_armed[order[pos[hit]]]
    return out

"""Reference kernels that only the benchmarks and the tests call.

The step runs their successors; these stay as the "before" of ``hpcfdem bench kernels``
and as the reference the tests compare the step's kernels against. Their arithmetic is
unchanged from when the step ran them.

Public
------
interface_forces_slots(x, iface, slots, area, stiff, frame_w, law, dmg, slip, frow, F,
                       direct, f, cat)
    the full cohesive law per interface (scalar, with the serial kernel's per-interface
    fast path), delivering like the split phase's slot kernels; the step runs it in
    blocks (:func:`hpcfdem.fdem.kernels_slots.interface_forces_blocks`)
"""

from __future__ import annotations

from numba import njit

from ..fdem.kernels_slots import _deliver, _deliver_nothing, _fast_bounds
from ..fdem.pair_law import intact_stays_elastic, law_scalars, pair_law, shear_frame


@njit(cache=True, fastmath=True)
def interface_forces_slots(x, iface, slots, area, stiff, frame_w, law, dmg, slip, frow, F,
                           direct, f, cat):
    """Cohesive forces of the interfaces in ``slots``: scattered into f for the nodes flagged
    ``direct``, kept in F for the others; damage and slip updated in place.

    Parameters
    ----------
    x : (n, 3) node positions [m] (owned rows, then ghosts)
    iface : (q, 6) int local node ids [a0, a1, a2, b0, b1, b2] per slot
    slots : (k,) int slots to compute (interior or halo-compute list)
    area : (q,) reference face area A₀ [m²];  stiff : (q,) penalty K [Pa/m]
    frame_w : (q, 2) frame weights of each face (:func:`hpcfdem.fdem.pair_law.convected_frame`)
    law : the law's constants (:func:`hpcfdem.fdem.cohesive_law.law_constants`)
    dmg : (q, 3) damage per node pair, updated in place (irreversible)
    slip : (q, 3, 3) history per node pair, in place: tangential slip (t1, t2) [m] and
        the left flag of a failed pair (:func:`hpcfdem.fdem.pair_law.pair_law_values`)
    frow : (q,) int32, the row of F that holds the slot's entries, or −1 where every node
        of the slot is direct (plain scatter; the serial step passes all −1, and then F
        and direct are never read: (1, 3, c) / (1, 6) will do)
    F : (r, 3, 4) output, one row per slot that has a gathered node (a rank's boundary
        slots: a few thousand rows, which stay in cache, where one row per slot took
        4 MB): F[frow[slot], k, :3] force on side A's node k [N] (side B: −F) and
        F[frow[slot], k, 3] its category, written unless both nodes of pair k are direct
    direct : (q, 6) bool, node column c of the slot takes its force straight into f (all of
        that node's interfaces are in one ascending list computed here; see
        :func:`hpcfdem.fdem.decomposition.domain.direct_scatter_mask`)
    f : (n, 3) nodal forces, accumulated for direct nodes [N]
    cat : category of the entries written into F (1.0: active interfaces)

    Returns
    -------
    (elastic energy [J], fracture dissipation of this call [J], friction dissipation of
     this call [J], number of node pairs that reached D = 1 in this call)
    """
    e_el = 0.0
    d_frac = 0.0
    d_fric = 0.0
    n_new_failed = 0
    lc = law_scalars(law)
    sig_n, smin2, tau_min2 = _fast_bounds(law)
    for q in range(slots.shape[0]):
        i = slots[q]
        a0, a1, a2 = iface[i, 0], iface[i, 1], iface[i, 2]
        b0, b1, b2 = iface[i, 3], iface[i, 4], iface[i, 5]
        K = stiff[i]
        w = area[i] * (1.0 / 3.0)
        if (dmg[i, 0] == 0.0 and dmg[i, 1] == 0.0 and dmg[i, 2] == 0.0
                and intact_stays_elastic(x, a0, a1, a2, b0, b1, b2, K, smin2, sig_n,
                                         tau_min2)):
            # fast path of the serial kernel: an intact interface that cannot initiate
            # carries K Δ at every pair
            wk = w * K
            for k in range(3):
                na = iface[i, k]
                nb = iface[i, 3 + k]
                dx = x[nb, 0] - x[na, 0]
                dy = x[nb, 1] - x[na, 1]
                dz = x[nb, 2] - x[na, 2]
                e_el += 0.5 * wk * (dx * dx + dy * dy + dz * dz)
                _deliver(f, F, direct, frow, i, k, na, nb, wk * dx, wk * dy, wk * dz, cat)
            continue
        nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z = shear_frame(x, a0, a1, a2, b0, b1, b2,
                                                               frame_w[i, 0], frame_w[i, 1])
        for k in range(3):
            na = iface[i, k]
            nb = iface[i, 3 + k]
            carries, tx, ty, tz, e, dfr, dfc, nf = pair_law(
                x, na, nb, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area[i], lc, dmg,
                slip, i, k)
            e_el += e
            d_frac += dfr
            d_fric += dfc
            n_new_failed += nf
            if carries:
                _deliver(f, F, direct, frow, i, k, na, nb, w * tx, w * ty, w * tz, cat)
            else:
                _deliver_nothing(F, direct, frow, i, k, cat)
    return e_el, d_frac, d_fric, n_new_failed

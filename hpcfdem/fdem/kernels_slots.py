r"""Interface forces kept per interface, then gathered per node in a fixed order.

The serial kernel (:func:`hpcfdem.fdem.kernels_interfaces.interface_forces`) scatters each
interface's forces straight into ``f``. For a domain-decomposed step the forces are kept
*per interface* instead::

    F[slot, k, :] = (A₀/3) t_k      force on side A's node k of the interface in ``slot``;
                                    side B's node k gets −F[slot, k, :]

and each owned node at a partition boundary then *gathers* its entries through the CSR
of the halo plan (:class:`hpcfdem.parallel.halo_plan.HaloPlan`, ``gather_ptr / slot / k /
sign``)::

    f[n] += Σ_e sign_e F[slot_e, k_e]        entries in ascending global interface id

(the step's F holds a row only for the slots that have a gathered node, ``F[frow[slot]]``:
a few thousand rows per rank that stay in cache, where a row per slot spanned 4 MB).

A node whose interfaces are all interior takes its forces straight into ``f`` inside the
kernel (``direct``), as the serial scatter does, in the same ascending order: the F store
and the gather pass (a full F would add 12 MB of traffic per step on the 42 k-tet sphere)
remain only for the few boundary nodes, and one rank runs at the serial speed.

The same kernel runs on the interior list and, once the ghosts have arrived, on the halo
list; a halo-receive interface's F arrives as the 9 doubles its owner computed. The gather
order is the global interface order on any number of ranks, so every rank count produces
the same nodal forces bit for bit (the gather is compiled *without* fastmath so the
accumulation chain is never reassociated).

The physics is the one of ``interface_forces``: both call the same inlined pair law
(:mod:`hpcfdem.fdem.pair_law`: bilinear intrinsic law, max-nominal-stress
initiation, linear softening with mode-independent G_c, compression penalty and stick–slip
friction with slip history on damaged points; Camanho & Dávila, NASA/TM-2002-211737;
Alfano & Sacco 2006); only the destination of the forces differs.
``tests/parallel/test_domain.py`` checks the two kernels against each other on a
deformed, damaged state.

Public
------
pack_rows / unpack_rows, pack_slots / unpack_slots     message buffers of ghosts and forces
zero_rows(f, rows), add_mapped(f, src, dst, src_rows)  row helpers of the contact exchange
linear_pair_forces_slots, pair_list_forces_slots,
gather_forces_by_category, compact_gather    the split interface phase on slots
interface_forces_blocks(...)                 the step's full law in blocks of LAW_BLOCK
                                             interfaces (gather into a dense buffer, the
                                             branch-free law vectorised, scatter in slot
                                             order); its scalar per-interface reference is
                                             hpcfdem.bench.reference_kernels.
                                             interface_forces_slots
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .pair_law import (
    add_pair_force,
    convected_frame,
    law_scalars,
    linear_pairs_cm,
    pair_law,
    pair_law_values,
    pair_opening_cm,
    pressed_intact_stays_elastic,
    pressed_pairs_cm,
    shear_frame,
)
from .prefetch import AHEAD, prefetch_face_rows, prefetch_linear_side_b, prefetch_read


@njit(cache=True, inline="always")
def _deliver_nothing(F, direct, frow, i, k, cat):
    """Pair k of slot i carries no force: its entry of F = 0, of category ``cat``, where a
    node gathers it."""
    r = frow[i]
    if r >= 0 and not (direct[i, k] and direct[i, 3 + k]):
        F[r, k, 0] = 0.0
        F[r, k, 1] = 0.0
        F[r, k, 2] = 0.0
        F[r, k, 3] = cat


@njit(cache=True, fastmath=True, inline="always")
def _deliver(f, F, direct, frow, i, k, na, nb, wx, wy, wz, cat):
    """Force (wx, wy, wz) on side A's node na of pair k of slot i, its opposite on nb:
    straight into f where the whole slot is direct (``frow[i] < 0``, the common case: no
    per-pair test) or the node is direct (the serial scatter), into row frow[i] of F
    otherwise, with the entry's category ``cat`` (see "the split interface phase")."""
    r = frow[i]
    if r < 0:
        add_pair_force(f, na, nb, wx, wy, wz)
    else:
        _deliver_row_cm(f.T, F, direct, r, i, k, na, nb, wx, wy, wz, cat)


@njit(cache=True, fastmath=True, inline="always")
def _deliver_row_cm(ft, F, direct, r, i, k, na, nb, wx, wy, wz, cat):
    """The force of pair k of slot i, which has row r ≥ 0 of F: into the component-major
    (3, n) ft at each direct node, into F[r, k] with category ``cat`` unless both nodes
    are direct."""
    da = direct[i, k]
    db = direct[i, 3 + k]
    if da:
        ft[0, na] += wx
        ft[1, na] += wy
        ft[2, na] += wz
    if db:
        ft[0, nb] -= wx
        ft[1, nb] -= wy
        ft[2, nb] -= wz
    if not (da and db):
        F[r, k, 0] = wx
        F[r, k, 1] = wy
        F[r, k, 2] = wz
        F[r, k, 3] = cat


@njit(cache=True, inline="always")
def _fast_bounds(law):
    """(σt [Pa], σ_min² [Pa²], τ_min² [Pa²]) of the fast-path test of intact interfaces
    (the law array of :func:`hpcfdem.fdem.cohesive_law.law_constants`: entries 9-11)."""
    return law[9], law[10] * law[10], law[11] * law[11]


@njit(cache=True)
def pack_rows(a, rows, buf):
    """buf[q] = a[rows[q]] for an (n, 3) array: the message of ghost or contact positions."""
    for q in range(rows.shape[0]):
        r = rows[q]
        buf[q, 0] = a[r, 0]
        buf[q, 1] = a[r, 1]
        buf[q, 2] = a[r, 2]


@njit(cache=True)
def unpack_rows(buf, a, rows):
    """a[rows[q]] = buf[q] (inverse of :func:`pack_rows`)."""
    for q in range(rows.shape[0]):
        r = rows[q]
        a[r, 0] = buf[q, 0]
        a[r, 1] = buf[q, 1]
        a[r, 2] = buf[q, 2]


@njit(cache=True)
def pack_slots(F, rows, buf):
    """buf[q] = F[rows[q]] for (r, 3, c) per-interface forces (c = 4 in the split phase:
    the category column; the step passes the rows of its slots, ``frow[slots]``)."""
    for q in range(rows.shape[0]):
        s = rows[q]
        for a in range(3):
            for b in range(F.shape[2]):
                buf[q, a, b] = F[s, a, b]


@njit(cache=True)
def unpack_slots(buf, F, rows):
    """F[rows[q]] = buf[q] (inverse of :func:`pack_slots`)."""
    for q in range(rows.shape[0]):
        s = rows[q]
        for a in range(3):
            for b in range(F.shape[2]):
                F[s, a, b] = buf[q, a, b]


@njit(cache=True)
def zero_rows(f, rows):
    """f[rows] = 0 for an (n, 3) array."""
    for q in range(rows.shape[0]):
        r = rows[q]
        f[r, 0] = 0.0
        f[r, 1] = 0.0
        f[r, 2] = 0.0


@njit(cache=True)
def add_mapped(f, src, dst_rows, src_rows):
    """f[dst_rows[q]] += src[src_rows[q]] for (n, 3) and (c, 3) arrays (no fastmath)."""
    for q in range(dst_rows.shape[0]):
        r = dst_rows[q]
        s = src_rows[q]
        f[r, 0] += src[s, 0]
        f[r, 1] += src[s, 1]
        f[r, 2] += src[s, 2]


# ---- the split interface phase on slots -----------------------------------------------
# The serial step sums the interface forces of a node category by category: linear pairs
# (0), then active interfaces (1), then pairs handed over to the full law in this step (2),
# each in ascending interface order. Every kernel delivers with the category in
# F[frow[slot], k, 3] (the full law's kernels take it as an argument), and the gather
# adds a node's entries category by category, so a node's sum has that order on every
# number of ranks (2 ranks equal 1 rank bit for bit).


@njit(cache=True, fastmath=True)
def _pressed_pairs_slots(x, nodes, i, bits, w, K, sig_n, tau_min2, frow, F, direct, f):
    """:func:`hpcfdem.fdem.pair_law.pressed_pairs_cm` for slot i of a rank,
    delivering with category 0; x, f : (n, 3). Returns the energy [J], or −1."""
    if not pressed_intact_stays_elastic(x, nodes[i, 0], nodes[i, 1], nodes[i, 2],
                                        nodes[i, 3], nodes[i, 4], nodes[i, 5], K, sig_n,
                                        tau_min2):
        return -1.0
    e = 0.0
    for k in range(3):  # one pair per node: each node's order is kept
        if (bits >> k) & 1:
            a, b, dx, dy, dz = pair_opening_cm(x.T, nodes, i, k)
            e += 0.5 * w * (dx * dx + dy * dy + dz * dz)
            _deliver(f, F, direct, frow, i, k, a, b, w * dx, w * dy, w * dz, 0.0)
    return e


@njit(cache=True, fastmath=True, inline="always")
def _linear_pairs_delivered(xt, ft, nodes, i, w, lq, r, F, direct, e):
    """:func:`hpcfdem.fdem.pair_law.linear_pairs_cm` for slot i, which has row r of F
    (:func:`_deliver_row_cm`, category 0); xt, ft : (3, n)."""
    bits = 0
    for k in range(3):
        a, b, dx, dy, dz = pair_opening_cm(xt, nodes, i, k)
        s2 = dx * dx + dy * dy + dz * dz
        if s2 <= lq:
            e += 0.5 * w * s2
            _deliver_row_cm(ft, F, direct, r, i, k, a, b, w * dx, w * dy, w * dz, 0.0)
        else:
            bits |= 1 << k
    return e, bits


@njit(cache=True, inline="always")
def _flag_or_add(ep, viol, i, bits, e, nv):
    """After the pressed-face test of slot i (``ep``: the energy of its pairs ``bits``, or
    −1 when the test failed): (e + ep, nv), or the slot flagged for the full law
    (viol[i] = bits) and (e, nv + 1)."""
    if ep < 0.0:
        viol[i] = bits
        return e, nv + 1
    return e + ep, nv


@njit(cache=True, fastmath=True)
def linear_pair_forces_slots(x, nodes, wk, lim, stiff, sig_n, tau_min2, slots, frow, F,
                             direct, f, viol, ahead=AHEAD):
    """:func:`hpcfdem.fdem.kernels_interfaces.linear_pair_forces` on the slots ``slots`` of a
    rank, delivering like :func:`interface_forces_blocks` (category 0).

    x : (n, 3) positions [m] (owned rows, then ghosts); nodes : (q, 6) uint32 local node
    ids (side A, then side B); slots : uint32;
    wk : (q,) A₀/3·K [N/m]; lim : (q,) (σ_min/K)² [m²] or −1 (active); stiff : (q,) K
    [Pa/m], sig_n [Pa], tau_min2 [Pa²]: the normal-based test; frow : (q,) int32 row of
    the slot in F, −1 where all 6 nodes of the slot are direct (the common case: a plain
    scatter, no per-pair test of where the force goes); F : (r, 3, 4);
    direct : (q, 6) bool; f : (n, 3) [N]; viol : (q,) uint8 bit masks (set, not cleared);
    ahead : side B's nodes of the slot ``ahead`` positions on are prefetched (0: none).

    Returns (elastic energy [J], number of slots flagged).
    """
    e = 0.0
    nv = 0
    # component-major views of the Fortran-ordered (n, 3) arrays: numba types them as
    # C-contiguous (3, n), whose indexing is cheaper than the (n, 3) 'F'-ordered one
    xt = x.T
    ft = f.T
    m = slots.shape[0]
    q = 0
    # The list is walked as alternating runs of plain slots and of slots with a row in F,
    # each run in its own inner loop, in list order (every node keeps the serial order):
    # - frow is read once per slot, before the stores into f: read per pair, LLVM must
    #   reload it after every store, since f may alias it.
    # - the two paths are in separate loops: in one loop body the row path's code slows
    #   the plain slots it never runs on, and called out of line it pays a call per row
    #   slot, which the halo list (every slot with a row) feels most.
    # - the plain runs test pressed faces with the serial kernel's function on 3 arrays
    #   (``pressed_pairs_cm``), called out of line here although the serial kernel
    #   inlines it: inlined into this larger loop it slows the loop; the F-delivering
    #   copy on 6 arrays would be slower still on a loaded grain, where thousands of
    #   interfaces take this path in every step.
    # - the two loops' heads (prefetch, lim) stay written out: moved into an inlined
    #   helper returning lim[i], they stop LLVM from keeping the run loops tight.
    while q < m:
        while q < m:  # a run of plain slots: the serial scatter
            i = slots[q]
            if frow[i] >= 0:
                break
            if ahead > 0 and q + ahead < m:
                prefetch_linear_side_b(xt, ft, nodes, lim, slots[q + ahead])
            q += 1
            lq = lim[i]
            if lq < 0.0:
                continue
            e, bits = linear_pairs_cm(xt, ft, nodes, i, wk[i], lq, e)
            if bits:  # every node direct: the serial kernel's test and scatter
                ep = pressed_pairs_cm(xt, nodes, i, bits, wk[i], stiff[i], sig_n, tau_min2,
                                      ft)
                e, nv = _flag_or_add(ep, viol, i, bits, e, nv)
        while q < m:  # a run of slots with a row in F
            i = slots[q]
            r = frow[i]
            if r < 0:
                break
            if ahead > 0 and q + ahead < m:
                prefetch_linear_side_b(xt, ft, nodes, lim, slots[q + ahead])
            q += 1
            lq = lim[i]
            if lq < 0.0:
                continue
            e, bits = _linear_pairs_delivered(xt, ft, nodes, i, wk[i], lq, r, F, direct, e)
            if bits:
                ep = _pressed_pairs_slots(x, nodes, i, bits, wk[i], stiff[i], sig_n,
                                          tau_min2, frow, F, direct, f)
                e, nv = _flag_or_add(ep, viol, i, bits, e, nv)
    return e, nv


@njit(cache=True, error_model="numpy")
def pair_list_forces_slots(x, iface, pairs, area, stiff, frame_w, law, dmg, slip, frow, F,
                           direct, f):
    """Full cohesive law of single node pairs ``pairs`` (pair p is pair p mod 3 of slot
    p div 3): the pairs a step hands over from the linear kernel to the full law, the
    other pairs of their interfaces having been computed linearly in the same step.
    Delivers like :func:`interface_forces_blocks` (category 2); the serial step calls it
    with every node direct (F is then never touched). IEEE arithmetic like the block law
    (no fastmath): a pair gives the same doubles here as in a block.

    Returns (elastic energy [J], fracture dissipation [J], friction dissipation [J], pairs
    that reached D = 1).
    """
    e_el = 0.0
    d_frac = 0.0
    d_fric = 0.0
    n_new_failed = 0
    lc = law_scalars(law)
    for p in range(pairs.shape[0]):
        i = pairs[p] // 3
        k = pairs[p] - 3 * i
        K = stiff[i]
        w = area[i] * (1.0 / 3.0)
        nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z = shear_frame(
            x, iface[i, 0], iface[i, 1], iface[i, 2], iface[i, 3], iface[i, 4], iface[i, 5],
            frame_w[i, 0], frame_w[i, 1])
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
            _deliver(f, F, direct, frow, i, k, na, nb, w * tx, w * ty, w * tz, 2.0)
        else:
            _deliver_nothing(F, direct, frow, i, k, 2.0)
    return e_el, d_frac, d_fric, n_new_failed


@njit(cache=True)
def gather_forces_by_category(F, ptr, row, k, sign, f, nodes):
    """The gather of the split phase, category by category: f[n] += Σ sign·F[row, k] over
    the entries of category 0, then 1, then 2 (F[row, k, 3]), each in ascending global
    interface id: the order in which the split kernels add into f on one rank.
    No fastmath (the order is the point).

    A compact list (:func:`compact_gather`): the entries of nodes[q] are ptr[q]:ptr[q + 1]
    of row, k, sign, with row the node's slots' rows in F. Compact because the plan's CSR
    spans every owned node and a row of F per slot would span megabytes: the compact
    lists and the few F rows they touch stay in cache. Category 0 is summed in the pass
    that finds whether a node has entries of the other two, which most nodes have not:
    one pass over a node's entries instead of three for most nodes (the order of the sum
    is unchanged)."""
    for q in range(nodes.shape[0]):
        n = nodes[q]
        fx = f[n, 0]
        fy = f[n, 1]
        fz = f[n, 2]
        # category 0 (the linear kernel's) in the pass that finds whether the node has
        # entries of the other two at all: most nodes have none, one pass, not three
        later = False
        for cat in range(3):
            if cat > 0 and not later:
                break
            for e in range(ptr[q], ptr[q + 1]):
                s = row[e]
                j = k[e]
                c = F[s, j, 3]
                if c == cat:
                    g = sign[e]
                    fx += g * F[s, j, 0]
                    fy += g * F[s, j, 1]
                    fz += g * F[s, j, 2]
                elif cat == 0:
                    later = True
        f[n, 0] = fx
        f[n, 1] = fy
        f[n, 2] = fz


def compact_gather(ptr, slot, k, sign, frow, nodes):
    """The gather entries of ``nodes`` in their own compact lists, for
    :func:`gather_forces_by_category`.

    Parameters
    ----------
    ptr : (n_owned + 1,) CSR pointers over the owned nodes (the halo plan's gather_ptr)
    slot, k, sign : (e,) the plan's entries: slot, node pair index 0..2, ±1.0
    frow : (q,) int32 row of each slot in F (≥ 0 for every slot of a gathered node)
    nodes : (m,) owned nodes to gather

    Returns
    -------
    (ptr (m + 1,) int64, row (e_m,) int32, k (e_m,) int8, sign (e_m,) float64): the
    entries of nodes[q] are ptr[q]:ptr[q + 1], in the plan's order
    """
    nodes = np.asarray(nodes, np.int64)
    cnt = ptr[nodes + 1] - ptr[nodes]
    cptr = np.zeros(nodes.size + 1, np.int64)
    np.cumsum(cnt, out=cptr[1:])
    ent = np.repeat(ptr[nodes] - cptr[:-1], cnt) + np.arange(cptr[-1])
    row = frow[slot[ent]]
    if row.size and row.min() < 0:
        raise ValueError("compact_gather: a gathered entry's slot has no row in F")
    return (cptr, np.ascontiguousarray(row, np.int32), np.ascontiguousarray(k[ent], np.int8),
            np.ascontiguousarray(sign[ent], np.float64))


# ---- the full law in blocks: gather, a branch-free law LLVM vectorises, scatter ---------
# The scalar law branches per pair and cannot vectorise; gathered into a dense block, the
# branch-free law runs over the block's columns in vector lanes, and the gather and the
# scatter keep the irregular accesses in their own loops. What lets the law loop
# vectorise: error_model="numpy" (the default zero-division checks are branches, and the
# loop then stays scalar), unsigned row offsets (below), and the pair law pasted three
# times instead of a loop over k (LLVM vectorises innermost loops only).
# Rows of the per-block input buffer (one column per interface of the block).
_IN_E, _IN_G, _IN_D, _IN_K, _IN_W, _IN_AREA, _IN_DMG, _IN_SLIP, _IN_FW = (
    0, 3, 6, 15, 16, 17, 18, 21, 30)
_N_IN = 32
# Rows of the per-block output buffer.
_OUT_F, _OUT_CAR, _OUT_DMG, _OUT_SLIP, _OUT_E, _OUT_FR, _OUT_FC, _OUT_NF = (
    0, 9, 12, 15, 24, 27, 30, 33)
_N_OUT = 36
LAW_BLOCK = 512  # interfaces per block: the buffer (280 kB) stays in L2
# row offsets as unsigned constants: an unsigned index needs no negative-index
# wraparound, and the constant distances between rows let LLVM vectorise the law loop
# without run-time alias checks ("cannot identify array bounds" with signed offsets)
# rows LAW_BLOCK + 8 doubles apart: with a 4096-byte row stride every row of a column
# falls in the same L1 set and the 68 rows evict each other
_STRIDE = LAW_BLOCK + 8
_ROW = np.arange(_N_IN + _N_OUT, dtype=np.uint64) * np.uint64(_STRIDE)


@njit(cache=True)
def _gather_block(x, iface, slots, q0, nq, area, stiff, frame_w, dmg, slip, buf, ahead):
    """Copy what the law reads of slots[q0 : q0 + nq] into the columns of buf (_N_IN, B):
    the mid-plane edge vectors e, g (the same sums as ``shear_frame``), the three
    openings Δ_k = x[b_k] − x[a_k], K, A₀/3, A₀, damage, slip and the frame weights. The
    6 nodes, damage and slip of the slot ``ahead`` positions on (into the next block too)
    are prefetched: the active subset is sparse, so both sides are gathers."""
    B = _STRIDE
    m = slots.shape[0]
    for c in range(nq):
        if ahead > 0 and q0 + c + ahead < m:
            j = slots[q0 + c + ahead]
            prefetch_face_rows(x, iface, j, False)
            prefetch_read(dmg, j, 0)
            prefetch_read(slip[j], 0, 0)
        i = slots[q0 + c]
        a0, a1, a2 = iface[i, 0], iface[i, 1], iface[i, 2]
        b0, b1, b2 = iface[i, 3], iface[i, 4], iface[i, 5]
        for d in range(3):
            xa0 = x[a0, d]
            xa1 = x[a1, d]
            xa2 = x[a2, d]
            xb0 = x[b0, d]
            xb1 = x[b1, d]
            xb2 = x[b2, d]
            buf[(_IN_E + d) * B + c] = 0.5 * (xa1 + xb1 - xa0 - xb0)
            buf[(_IN_G + d) * B + c] = 0.5 * (xa2 + xb2 - xa0 - xb0)
            buf[(_IN_D + d) * B + c] = xb0 - xa0
            buf[(_IN_D + 3 + d) * B + c] = xb1 - xa1
            buf[(_IN_D + 6 + d) * B + c] = xb2 - xa2
        for k in range(3):
            buf[(_IN_DMG + k) * B + c] = dmg[i, k]
            buf[(_IN_SLIP + 3 * k) * B + c] = slip[i, k, 0]
            buf[(_IN_SLIP + 3 * k + 1) * B + c] = slip[i, k, 1]
            buf[(_IN_SLIP + 3 * k + 2) * B + c] = slip[i, k, 2]
        ai = area[i]
        buf[_IN_FW * B + c] = frame_w[i, 0]
        buf[(_IN_FW + 1) * B + c] = frame_w[i, 1]
        buf[_IN_K * B + c] = stiff[i]
        buf[_IN_W * B + c] = ai * (1.0 / 3.0)
        buf[_IN_AREA * B + c] = ai


@njit(cache=True, error_model="numpy", inline="always")
def _fast_terms(buf, c, k, nx, ny, nz, K, K2, smin2, sig_n, tau_min2):
    """Pair k's part of the fast-path test (pair_law.intact_stays_elastic):
    (intact, beyond K|Δ| ≤ σ_min, within the normal-based bound)."""
    dx = buf[_ROW[_IN_D + 3 * k] + c]
    dy = buf[_ROW[_IN_D + 3 * k + 1] + c]
    dz = buf[_ROW[_IN_D + 3 * k + 2] + c]
    s2 = dx * dx + dy * dy + dz * dz
    dn = dx * nx + dy * ny + dz * nz
    intact_k = (buf[_ROW[_IN_DMG + k] + c] == 0.0)
    far_k = (K2 * s2 > smin2)
    ok_k = (K * dn <= sig_n) & (K2 * (s2 - dn * dn) <= tau_min2)
    return intact_k, far_k, ok_k


@njit(cache=True, error_model="numpy", inline="always")
def _pair_block(buf, c, k, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i, wk, fast,
                lc):
    """Pair k of block column c: the law (:func:`pair_law_values`), or K Δ on the fast
    path, written into the output rows. Inlined three times per interface: LLVM
    vectorises innermost loops only, and a loop over k of this size is not unrolled."""
    dx = buf[_ROW[_IN_D + 3 * k] + c]
    dy = buf[_ROW[_IN_D + 3 * k + 1] + c]
    dz = buf[_ROW[_IN_D + 3 * k + 2] + c]
    D = buf[_ROW[_IN_DMG + k] + c]
    s0 = buf[_ROW[_IN_SLIP + 3 * k] + c]
    s1 = buf[_ROW[_IN_SLIP + 3 * k + 1] + c]
    lf = buf[_ROW[_IN_SLIP + 3 * k + 2] + c]
    carries, tx, ty, tz, e, dfr, dfc, nf, Dn, n0, n1, ln = pair_law_values(
        dx, dy, dz, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i, lc, D, s0, s1, lf)
    # the fast path: K Δ, energy ½ w K |Δ|², history untouched
    s2 = dx * dx + dy * dy + dz * dz
    buf[_ROW[_N_IN + _OUT_F + 3 * k] + c] = wk * dx if fast else w * tx
    buf[_ROW[_N_IN + _OUT_F + 3 * k + 1] + c] = wk * dy if fast else w * ty
    buf[_ROW[_N_IN + _OUT_F + 3 * k + 2] + c] = wk * dz if fast else w * tz
    buf[_ROW[_N_IN + _OUT_CAR + k] + c] = 1.0 if fast | carries else 0.0
    buf[_ROW[_N_IN + _OUT_DMG + k] + c] = D if fast else Dn
    buf[_ROW[_N_IN + _OUT_SLIP + 3 * k] + c] = s0 if fast else n0
    buf[_ROW[_N_IN + _OUT_SLIP + 3 * k + 1] + c] = s1 if fast else n1
    buf[_ROW[_N_IN + _OUT_SLIP + 3 * k + 2] + c] = lf if fast else ln
    buf[_ROW[_N_IN + _OUT_E + k] + c] = 0.5 * wk * s2 if fast else e
    buf[_ROW[_N_IN + _OUT_FR + k] + c] = 0.0 if fast else dfr
    buf[_ROW[_N_IN + _OUT_FC + k] + c] = 0.0 if fast else dfc
    buf[_ROW[_N_IN + _OUT_NF + k] + c] = 0.0 if fast else nf


@njit(cache=True, error_model="numpy")
def _law_block(nq, buf, lc, sig_n, smin2, tau_min2):
    """The pair law (:func:`hpcfdem.fdem.pair_law.pair_law_values`) and the fast path
    of intact interfaces that cannot initiate, on the columns 0..nq−1 (nq unsigned) of a
    gathered block. Branch-free, so LLVM vectorises the loop over interfaces; IEEE
    arithmetic (no fastmath): a column gives the same doubles in a vector lane as in the
    scalar tail, which keeps 1 rank and 2 ranks bit-identical. Writes per pair: the force
    on side A [N] (w·t, or w·K·Δ on the fast path), carries (1/0), the new damage and
    slip, elastic energy, fracture and friction dissipation [J], failed (1/0).
    """
    for c in range(nq):
        # mid-plane normal and shear frame (pair_law.convected_frame)
        ex, ey, ez = buf[_ROW[_IN_E] + c], buf[_ROW[_IN_E + 1] + c], buf[_ROW[_IN_E + 2] + c]
        gx, gy, gz = buf[_ROW[_IN_G] + c], buf[_ROW[_IN_G + 1] + c], buf[_ROW[_IN_G + 2] + c]
        nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z = convected_frame(
            ex, ey, ez, gx, gy, gz, buf[_ROW[_IN_FW] + c], buf[_ROW[_IN_FW + 1] + c])
        K = buf[_ROW[_IN_K] + c]
        w = buf[_ROW[_IN_W] + c]
        area_i = buf[_ROW[_IN_AREA] + c]
        wk = w * K
        K2 = K * K
        i0, f0, o0 = _fast_terms(buf, c, 0, nx, ny, nz, K, K2, smin2, sig_n, tau_min2)
        i1, f1, o1 = _fast_terms(buf, c, 1, nx, ny, nz, K, K2, smin2, sig_n, tau_min2)
        i2, f2, o2 = _fast_terms(buf, c, 2, nx, ny, nz, K, K2, smin2, sig_n, tau_min2)
        fast = i0 & i1 & i2 & ((o0 & o1 & o2) | (not (f0 | f1 | f2)))
        _pair_block(buf, c, 0, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i, wk, fast,
                    lc)
        _pair_block(buf, c, 1, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i, wk, fast,
                    lc)
        _pair_block(buf, c, 2, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i, wk, fast,
                    lc)


@njit(cache=True)
def _deliver_slot(iface, i, c, o, buf, frow, F, direct, f, cat):
    """The forces of slot i (column c of a computed block) through F or f, pair by pair:
    the slot has a row in F. Out of line (not inlined) on purpose: inlined into the
    scatter loop, this rare path slows the plain slots it never runs on."""
    B = _STRIDE
    for k in range(3):
        na = iface[i, k]
        nb = iface[i, 3 + k]
        if buf[o + (_OUT_CAR + k) * B + c] != 0.0:
            _deliver(f, F, direct, frow, i, k, na, nb, buf[o + (_OUT_F + 3 * k) * B + c],
                     buf[o + (_OUT_F + 3 * k + 1) * B + c],
                     buf[o + (_OUT_F + 3 * k + 2) * B + c], cat)
        else:
            _deliver_nothing(F, direct, frow, i, k, cat)


@njit(cache=True)
def _scatter_block(iface, slots, q0, nq, buf, dmg, slip, frow, F, direct, f, cat, ahead):
    """Deliver the forces of a computed block in slot order (the serial scatter order),
    store damage and slip; returns the block's (elastic energy, fracture, friction
    dissipation [J], failed pairs) summed in that order. The 6 nodes' f of the slot
    ``ahead`` positions on in the block are prefetched for writing."""
    B = _STRIDE
    o = _N_IN * B
    e = 0.0
    fr = 0.0
    fc = 0.0
    nf = 0.0
    for c in range(nq):
        if ahead > 0 and c + ahead < nq:
            prefetch_face_rows(f, iface, slots[q0 + c + ahead], True)
        i = slots[q0 + c]
        if frow[i] < 0:  # every node of the slot direct: a plain scatter (read once per slot)
            for k in range(3):
                if buf[o + (_OUT_CAR + k) * B + c] != 0.0:
                    add_pair_force(f, iface[i, k], iface[i, 3 + k],
                                   buf[o + (_OUT_F + 3 * k) * B + c],
                                   buf[o + (_OUT_F + 3 * k + 1) * B + c],
                                   buf[o + (_OUT_F + 3 * k + 2) * B + c])
        else:
            _deliver_slot(iface, i, c, o, buf, frow, F, direct, f, cat)
        for k in range(3):
            dmg[i, k] = buf[o + (_OUT_DMG + k) * B + c]
            slip[i, k, 0] = buf[o + (_OUT_SLIP + 3 * k) * B + c]
            slip[i, k, 1] = buf[o + (_OUT_SLIP + 3 * k + 1) * B + c]
            slip[i, k, 2] = buf[o + (_OUT_SLIP + 3 * k + 2) * B + c]
            e += buf[o + (_OUT_E + k) * B + c]
            fr += buf[o + (_OUT_FR + k) * B + c]
            fc += buf[o + (_OUT_FC + k) * B + c]
            nf += buf[o + (_OUT_NF + k) * B + c]
    return e, fr, fc, nf


@njit(cache=True)
def interface_forces_blocks(x, iface, slots, area, stiff, frame_w, law, dmg, slip, frow, F,
                            direct, f, cat, ahead=AHEAD):
    """Cohesive forces of the interfaces in ``slots`` in blocks of LAW_BLOCK interfaces:
    gather each block's inputs into a dense buffer, run the branch-free law over it
    (vectorised), deliver in slot order: scattered into f for the nodes flagged
    ``direct``, kept in F for the others; damage and slip updated in place. The same
    forces, damage and slip as the scalar per-interface reference
    (:func:`hpcfdem.bench.reference_kernels.interface_forces_slots`) to round-off (the
    law without fastmath here; bits of the last place).

    Parameters
    ----------
    x : (n, 3) node positions [m] (owned rows, then ghosts)
    iface : (q, 6) int local node ids [a0, a1, a2, b0, b1, b2] per slot
    slots : (k,) int slots to compute (interior or halo-compute list)
    area : (q,) reference face area A₀ [m²];  stiff : (q,) penalty K [Pa/m]
    frame_w : (q, 2) frame weights of each face (:func:`hpcfdem.fdem.pair_law.convected_frame`)
    law : the law's constants (:func:`hpcfdem.fdem.cohesive_law.law_constants`)
    dmg : (q, 3) damage per node pair, updated in place (irreversible)
    slip : (q, 3, 3) history per node pair, in place: accumulated tangential slip (t1, t2)
        [m] and 1.0 where a failed pair has left its partner (pair_law.pair_law_values)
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
    ahead : the prefetch distance of the gather and the scatter, in slots (0: none; no
        effect on the result)

    Returns
    -------
    (elastic energy [J], fracture dissipation of this call [J], friction dissipation of
     this call [J], number of node pairs that reached D = 1 in this call)
    """
    buf = np.empty((_N_IN + _N_OUT) * _STRIDE)
    e_el = 0.0
    d_frac = 0.0
    d_fric = 0.0
    n_failed = 0.0
    lc = law_scalars(law)
    sig_n, smin2, tau_min2 = _fast_bounds(law)
    m = slots.shape[0]
    for q0 in range(0, m, LAW_BLOCK):
        nq = min(LAW_BLOCK, m - q0)
        _gather_block(x, iface, slots, q0, nq, area, stiff, frame_w, dmg, slip, buf, ahead)
        _law_block(np.uint64(nq), buf, lc, sig_n, smin2, tau_min2)
        e, fr, fc, nf = _scatter_block(iface, slots, q0, nq, buf, dmg, slip, frow, F, direct, f,
                                       cat, ahead)
        e_el += e
        d_frac += fr
        d_fric += fc
        n_failed += nf
    return e_el, d_frac, d_fric, int(n_failed)

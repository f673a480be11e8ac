r"""Interface forces kept per interface, then gathered per node in a fixed order.

The serial kernel (:func:`hpcfdem.fdem.kernels_cohesive.interface_forces`) scatters each
interface's forces straight into ``f``. For a domain-decomposed step the forces are kept
*per interface* instead::

    F[slot, k, :] = (A₀/3) t_k      force on side A's node k of the interface in ``slot``;
                                    side B's node k gets −F[slot, k, :]

and each owned node at a partition boundary then *gathers* its entries through the CSR
of the halo plan (:class:`hpcfdem.parallel.halo_plan.HaloPlan`, ``gather_ptr / slot / k /
sign``)::

    f[n] += Σ_e sign_e F[slot_e, k_e]        entries in ascending global interface id

A node whose interfaces are all interior takes its forces straight into ``f`` inside the
kernel (``direct``), as the serial scatter does, in the same ascending order: the F store
and the gather pass (12 MB of traffic per step on the 42 k-tet sphere, 2–3 ms measured
here) remain only for the few boundary nodes, and one rank runs at the serial speed.

The same kernel runs on the interior list and, once the ghosts have arrived, on the halo
list; a halo-receive interface's F arrives as the 9 doubles its owner computed. The gather
order is the global interface order on any number of ranks, so every rank count produces
the same nodal forces bit for bit (the gather is compiled *without* fastmath so the
accumulation chain is never reassociated).

The physics is the one of ``interface_forces``: both call the same inlined pair law
(:mod:`hpcfdem.fdem.cohesive_pair`: bilinear intrinsic law, max-nominal-stress
initiation, linear softening with mode-independent G_c, compression penalty and stick–slip
friction with slip history on damaged points; Camanho & Dávila, NASA/TM-2002-211737;
Alfano & Sacco 2006); only the destination of the forces differs.
``tests/parallel/test_domain.py`` checks the two kernels against each other on a
deformed, damaged state.

Public
------
interface_forces_slots(x, iface, slots, area, stiff, frame_cs, sig_n, tau_1, tau_2, gc,
                       mu_f, dmg, slip, F)            per-interface forces of ``slots``
gather_interface_forces(F, ptr, slot, k, sign, f, nodes)   f[n] += Σ sign·F[slot, k]
add_rows(f, src, rows)                                f[rows] += src[rows]
pack_rows / unpack_rows, pack_slots / unpack_slots     message buffers of ghosts and forces
zero_rows(f, rows), add_mapped(f, src, dst, src_rows)  row helpers of the contact exchange
linear_pair_forces_slots, pair_list_forces_slots, set_category,
gather_interface_forces_by_category          the split interface phase on slots (issue 10)
"""

from __future__ import annotations

from numba import njit

from .cohesive_pair import add_pair_force, intact_stays_elastic, pair_law, shear_frame


@njit(cache=True, inline="always")
def _deliver_nothing(F, direct, alldir, i, k):
    """Pair k of slot i carries no force: F[i, k] = 0 where a node gathers it."""
    if not alldir[i] and not (direct[i, k] and direct[i, 3 + k]):
        F[i, k, 0] = 0.0
        F[i, k, 1] = 0.0
        F[i, k, 2] = 0.0


@njit(cache=True, fastmath=True, inline="always")
def _deliver(f, F, direct, alldir, i, k, na, nb, wx, wy, wz):
    """Force (wx, wy, wz) on side A's node na of pair k of slot i, its opposite on nb:
    straight into f where the whole slot is direct (``alldir``, the common case: no
    per-pair test) or the node is direct (the serial scatter), into F otherwise."""
    if alldir[i]:
        add_pair_force(f, na, nb, wx, wy, wz)
    else:
        da = direct[i, k]
        db = direct[i, 3 + k]
        if da:
            f[na, 0] += wx
            f[na, 1] += wy
            f[na, 2] += wz
        if db:
            f[nb, 0] -= wx
            f[nb, 1] -= wy
            f[nb, 2] -= wz
        if not (da and db):
            F[i, k, 0] = wx
            F[i, k, 1] = wy
            F[i, k, 2] = wz


@njit(cache=True, fastmath=True)
def interface_forces_slots(x, iface, slots, area, stiff, frame_cs, sig_n, tau_1, tau_2, gc,
                           mu_f, dmg, slip, alldir, F, direct, f):
    """Cohesive forces of the interfaces in ``slots``: scattered into f for the nodes flagged
    ``direct``, kept in F for the others; damage and slip updated in place.

    Parameters
    ----------
    x : (n, 3) node positions [m] (owned rows, then ghosts)
    iface : (q, 6) int local node ids [a0, a1, a2, b0, b1, b2] per slot
    slots : (k,) int slots to compute (interior or halo-compute list)
    area : (q,) reference face area A₀ [m²];  stiff : (q,) penalty K [Pa/m]
    frame_cs : (q, 2) unused (the shear frame is a function of n, as in the serial kernel)
    sig_n, tau_1, tau_2 : strengths [Pa];  gc : fracture energy [J/m²]
    mu_f : friction coefficient on damaged points in compression
    dmg : (q, 3) damage per node pair, updated in place (irreversible)
    slip : (q, 3, 2) accumulated tangential slip per node pair [m] (history, in place)
    alldir : (q,) bool, every node of the slot is direct (plain scatter; the serial step
        passes all True, and then F and direct are never read: (1, 3, c) / (1, 6) will do)
    F : (q, 3, c) output: F[slot, k, :3] force on side A's node k [N] (side B: −F),
        written unless both nodes of pair k are direct
    direct : (q, 6) bool, node column c of the slot takes its force straight into f (all of
        that node's interfaces are in one ascending list computed here; see
        :func:`hpcfdem.parallel.domain.direct_scatter_mask`)
    f : (n, 3) nodal forces, accumulated for direct nodes [N]

    Returns
    -------
    (elastic energy [J], fracture dissipation of this call [J], friction dissipation of
     this call [J], number of node pairs that reached D = 1 in this call)
    """
    e_el = 0.0
    d_frac = 0.0
    d_fric = 0.0
    n_new_failed = 0
    inv_sn = 1.0 / sig_n
    inv_t1 = 1.0 / tau_1
    inv_t2 = 1.0 / tau_2
    smin = min(sig_n, min(tau_1, tau_2))
    smin2 = smin * smin
    tau_min2 = min(tau_1, tau_2) ** 2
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
                _deliver(f, F, direct, alldir, i, k, na, nb, wk * dx, wk * dy, wk * dz)
            continue
        nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z = shear_frame(x, a0, a1, a2, b0, b1, b2)
        for k in range(3):
            na = iface[i, k]
            nb = iface[i, 3 + k]
            carries, tx, ty, tz, e, dfr, dfc, nf = pair_law(
                x, na, nb, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area[i],
                inv_sn, inv_t1, inv_t2, gc, mu_f, dmg, slip, i, k)
            e_el += e
            d_frac += dfr
            d_fric += dfc
            n_new_failed += nf
            if carries:
                _deliver(f, F, direct, alldir, i, k, na, nb, w * tx, w * ty, w * tz)
            else:
                _deliver_nothing(F, direct, alldir, i, k)
    return e_el, d_frac, d_fric, n_new_failed


@njit(cache=True)
def gather_interface_forces(F, ptr, slot, k, sign, f, nodes):
    """Add the interface forces of the owned nodes ``nodes``: f[n] += Σ sign·F[slot, k].

    Parameters
    ----------
    F : (q, 3, 3) per-interface forces [N] (see :func:`interface_forces_slots`)
    ptr : (n_owned + 1,) CSR row pointers over owned nodes
    slot, k : (e,) int entries: slot of the interface and node pair index (0..2)
    sign : (e,) +1.0 (node on side A) or −1.0 (side B)
    f : (n, 3) nodal forces, rows ``nodes`` accumulated in entry order [N]
    nodes : (m,) int owned nodes to gather (all of them, or a subset: the nodes whose
        entries are all available yet)

    No fastmath: the accumulation order per node (ascending global interface id) is what
    makes the parallel sum equal the serial one bit for bit.
    """
    for q in range(nodes.shape[0]):
        n = nodes[q]
        fx = f[n, 0]
        fy = f[n, 1]
        fz = f[n, 2]
        for e in range(ptr[n], ptr[n + 1]):
            s = slot[e]
            j = k[e]
            g = sign[e]
            fx += g * F[s, j, 0]
            fy += g * F[s, j, 1]
            fz += g * F[s, j, 2]
        f[n, 0] = fx
        f[n, 1] = fy
        f[n, 2] = fz


@njit(cache=True)
def add_rows(f, src, rows):
    """f[r] += src[r] for the rows ``rows`` (s,) of two (n, 3) arrays (no fastmath)."""
    for q in range(rows.shape[0]):
        r = rows[q]
        f[r, 0] += src[r, 0]
        f[r, 1] += src[r, 1]
        f[r, 2] += src[r, 2]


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
def pack_slots(F, slots, buf):
    """buf[q] = F[slots[q]] for (q, 3, c) per-interface forces (c = 3, or 4 with the
    category column of the split phase)."""
    for q in range(slots.shape[0]):
        s = slots[q]
        for a in range(3):
            for b in range(F.shape[2]):
                buf[q, a, b] = F[s, a, b]


@njit(cache=True)
def unpack_slots(buf, F, slots):
    """F[slots[q]] = buf[q] (inverse of :func:`pack_slots`)."""
    for q in range(slots.shape[0]):
        s = slots[q]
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


# ---- the split interface phase on slots (issue 10) ------------------------------------
# The serial step sums the interface forces of a node category by category: linear pairs
# (0), then active interfaces (1), then pairs handed over to the full law in this step (2),
# each in ascending interface order. The kernels below deliver with the category in
# F[slot, k, 3], and the gather adds a node's entries category by category, so a node's
# sum has that order on every number of ranks (2 ranks equal 1 rank bit for bit).


@njit(cache=True, inline="always")
def _deliver_cat(f, F, direct, alldir, i, k, na, nb, wx, wy, wz, cat):
    """:func:`_deliver` with the category of the entry stored in F[i, k, 3] (where F is
    written: a pair whose two nodes are direct touches F not at all)."""
    _deliver(f, F, direct, alldir, i, k, na, nb, wx, wy, wz)
    if not alldir[i] and not (direct[i, k] and direct[i, 3 + k]):
        F[i, k, 3] = cat


@njit(cache=True, fastmath=True)
def linear_pair_forces_slots(x, ia, ib, wk, lim, slots, alldir, F, direct, f, viol):
    """:func:`hpcfdem.fdem.kernels_cohesive.linear_pair_forces` on the slots ``slots`` of a
    rank, delivering like :func:`interface_forces_slots` (category 0).

    x : (n, 3) positions [m] (owned rows, then ghosts); ia, ib : (q, 3) local node ids;
    wk : (q,) A₀/3·K [N/m]; lim : (q,) (σ_min/K)² [m²] or −1 (active); alldir : (q,) bool,
    all 6 nodes of the slot direct (the common case: a plain scatter, no per-pair test;
    halves the kernel's time on one rank); F : (q, 3, 4); direct : (q, 6) bool;
    f : (n, 3) [N]; viol : (q,) uint8 bit masks (set, not cleared).

    Returns (elastic energy [J], number of slots flagged).
    """
    e = 0.0
    nv = 0
    for q in range(slots.shape[0]):
        i = slots[q]
        lq = lim[i]
        if lq < 0.0:
            continue
        w = wk[i]
        bits = 0
        for k in range(3):
            a = ia[i, k]
            b = ib[i, k]
            dx = x[b, 0] - x[a, 0]
            dy = x[b, 1] - x[a, 1]
            dz = x[b, 2] - x[a, 2]
            s2 = dx * dx + dy * dy + dz * dz
            if s2 <= lq:
                e += 0.5 * w * s2
                _deliver_cat(f, F, direct, alldir, i, k, a, b, w * dx, w * dy, w * dz, 0.0)
            else:
                bits |= 1 << k
        if bits:
            viol[i] = bits
            nv += 1
    return e, nv


@njit(cache=True, fastmath=True)
def pair_list_forces_slots(x, iface, pairs, area, stiff, sig_n, tau_1, tau_2, gc, mu_f, dmg,
                           slip, alldir, F, direct, f):
    """Full cohesive law of single node pairs ``pairs`` (pair p is pair p mod 3 of slot
    p div 3): the pairs a step hands over from the linear kernel to the full law, the
    other pairs of their interfaces having been computed linearly in the same step.
    Delivers like :func:`interface_forces_slots` (category 2); the serial step calls it
    with every node direct (F is then never touched).

    Returns (elastic energy [J], fracture dissipation [J], friction dissipation [J], pairs
    that reached D = 1).
    """
    e_el = 0.0
    d_frac = 0.0
    d_fric = 0.0
    n_new_failed = 0
    inv_sn = 1.0 / sig_n
    inv_t1 = 1.0 / tau_1
    inv_t2 = 1.0 / tau_2
    for p in range(pairs.shape[0]):
        i = pairs[p] // 3
        k = pairs[p] - 3 * i
        K = stiff[i]
        w = area[i] * (1.0 / 3.0)
        nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z = shear_frame(
            x, iface[i, 0], iface[i, 1], iface[i, 2], iface[i, 3], iface[i, 4], iface[i, 5])
        na = iface[i, k]
        nb = iface[i, 3 + k]
        carries, tx, ty, tz, e, dfr, dfc, nf = pair_law(
            x, na, nb, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area[i],
            inv_sn, inv_t1, inv_t2, gc, mu_f, dmg, slip, i, k)
        e_el += e
        d_frac += dfr
        d_fric += dfc
        n_new_failed += nf
        if carries:
            _deliver_cat(f, F, direct, alldir, i, k, na, nb, w * tx, w * ty, w * tz, 2.0)
        else:
            _deliver_nothing(F, direct, alldir, i, k)
            if not alldir[i] and not (direct[i, k] and direct[i, 3 + k]):
                F[i, k, 3] = 2.0
    return e_el, d_frac, d_fric, n_new_failed


@njit(cache=True)
def set_category(F, slots, cat):
    """F[slots, :, 3] = cat (the category of every entry of the slots ``slots``)."""
    for q in range(slots.shape[0]):
        for k in range(3):
            F[slots[q], k, 3] = cat


@njit(cache=True)
def gather_interface_forces_by_category(F, ptr, slot, k, sign, f, nodes):
    """:func:`gather_interface_forces` category by category: f[n] += Σ sign·F[slot, k] over
    the entries of category 0, then 1, then 2 (F[slot, k, 3]), each in ascending global
    interface id: the order in which the split kernels add into f on one rank.
    No fastmath (the order is the point)."""
    for q in range(nodes.shape[0]):
        n = nodes[q]
        fx = f[n, 0]
        fy = f[n, 1]
        fz = f[n, 2]
        for cat in range(3):
            for e in range(ptr[n], ptr[n + 1]):
                s = slot[e]
                j = k[e]
                if F[s, j, 3] == cat:
                    g = sign[e]
                    fx += g * F[s, j, 0]
                    fy += g * F[s, j, 1]
                    fz += g * F[s, j, 2]
        f[n, 0] = fx
        f[n, 1] = fy
        f[n, 2] = fz

r"""The bilinear cohesive law of one node pair, as inlined numba functions.

Two initiation criteria, one softening and friction (docs/physics.md): ``study``, the
max-nominal-stress criterion with three strengths in the face's frame, as the study states
it, and ``mohr_coulomb``, a tension cut-off with a shear strength that grows with the
pressure on the face (the Y lineage of FDEM codes). One definition of the physics for every
interface kernel: the serial scatter
(:mod:`hpcfdem.fdem.kernels_interfaces`), the per-slot kernel of the domain-decomposed step
(:mod:`hpcfdem.fdem.kernels_slots`) and the per-pair kernel of newly active pairs
(:func:`hpcfdem.fdem.kernels_slots.pair_list_forces_slots`). ``inline="always"`` makes numba
paste them into each caller at its IR level (a plain numba call of this size is not
inlined by LLVM). The law is documented in :mod:`hpcfdem.fdem.kernels_interfaces`.

Public
------
convected_frame(e, g, w1, w2) -> (nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z)   on values
shear_frame(x, a0, a1, a2, b0, b1, b2, w1, w2) -> the same from node positions
law_scalars(law) -> lc    the constants the law reads (cohesive_law.law_constants)
pair_law_values(dx, dy, dz, frame..., K, w, area_i, lc, D, s0, s1, lf)
    -> (carries, tx, ty, tz, e_el, d_frac, d_fric, failed, D, s0, s1, lf)   branch-free, on values
pair_law(x, na, nb, frame..., K, w, area_i, lc, dmg, slip, i, k)
    -> (carries, tx, ty, tz, e_el, d_frac, d_fric, n_failed)   the same on arrays
add_pair_force(f, na, nb, fx, fy, fz)   f[na] += (fx, fy, fz), f[nb] −= the same
add_pair_force_cm(f, na, nb, fx, fy, fz)   the same on a component-major (3, n) array
pair_opening_cm(x, nodes, i, k) -> (a, b, dx, dy, dz)   Δ of pair k of interface i
linear_pairs_cm(x, f, nodes, i, w, lq, e) -> (e, bits)  K Δ of the pairs in range
mid_plane_edges(x, a0, a1, a2, b0, b1, b2) -> (e, g)   the current mid-plane's edges
mid_plane_normal(x, a0, a1, a2, b0, b1, b2) -> (nx, ny, nz)
intact_stays_elastic(x, a0, a1, a2, b0, b1, b2, K, smin2, sig_n, tau_min2) -> bool
pressed_intact_stays_elastic(x, a0, a1, a2, b0, b1, b2, K, sig_n, tau_min2) -> bool
pressed_pairs_cm(x, nodes, i, bits, w, K, sig_n, tau_min2, f) -> energy or −1
    the flagged pairs of a pressed intact interface, out of line (the DD plain slots);
    pressed_pairs_inline is the same function inlined (the serial linear kernel)
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def mid_plane_edges(x, a0, a1, a2, b0, b1, b2):
    """Edges e = m1 − m0, g = m2 − m0 [m] of the current mid-plane m_k = ½(a_k + b_k)."""
    ex = 0.5 * (x[a1, 0] + x[b1, 0] - x[a0, 0] - x[b0, 0])
    ey = 0.5 * (x[a1, 1] + x[b1, 1] - x[a0, 1] - x[b0, 1])
    ez = 0.5 * (x[a1, 2] + x[b1, 2] - x[a0, 2] - x[b0, 2])
    gx = 0.5 * (x[a2, 0] + x[b2, 0] - x[a0, 0] - x[b0, 0])
    gy = 0.5 * (x[a2, 1] + x[b2, 1] - x[a0, 1] - x[b0, 1])
    gz = 0.5 * (x[a2, 2] + x[b2, 2] - x[a0, 2] - x[b0, 2])
    return ex, ey, ez, gx, gy, gz


@njit(cache=True, fastmath=True, inline="always")
def mid_plane_normal(x, a0, a1, a2, b0, b1, b2):
    """Unit normal n (A → B) of the current mid-plane m_k = ½(a_k + b_k) [-]."""
    ex, ey, ez, gx, gy, gz = mid_plane_edges(x, a0, a1, a2, b0, b1, b2)
    nx = ey * gz - ez * gy
    ny = ez * gx - ex * gz
    nz = ex * gy - ey * gx
    inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
    return nx * inv, ny * inv, nz * inv


@njit(cache=True, error_model="numpy", inline="always")
def convected_frame(ex, ey, ez, gx, gy, gz, w1, w2):
    """Unit normal n = e×g/|e×g| and the shear frame (t1, t2) of a face from its current
    mid-plane edges e = m1 − m0, g = m2 − m0 [m] and its frame weights (w1, w2) [-].

    t1 is the current image of the face's reference direction T1 (global x projected on
    the face, global z where |n·x| ≥ 0.99): T1 = w1 E + w2 G in the reference edges, so
    t1 ∝ w1 e + w2 g projected on the current plane, and t2 = n × t1. The frame rotates
    with the face (objective), and since w1 e + w2 g is the face's linear map applied to
    T1, the same vector for every numbering of its nodes; swapping sides A and B flips n
    and t2 only, and the law uses |δ2|.
    """
    nx = ey * gz - ez * gy
    ny = ez * gx - ex * gz
    nz = ex * gy - ey * gx
    inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    ux = w1 * ex + w2 * gx
    uy = w1 * ey + w2 * gy
    uz = w1 * ez + w2 * gz
    un = ux * nx + uy * ny + uz * nz
    ux -= un * nx
    uy -= un * ny
    uz -= un * nz
    iu = 1.0 / math.sqrt(ux * ux + uy * uy + uz * uz)
    t1x, t1y, t1z = ux * iu, uy * iu, uz * iu
    t2x = ny * t1z - nz * t1y
    t2y = nz * t1x - nx * t1z
    t2z = nx * t1y - ny * t1x
    return nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z


@njit(cache=True, error_model="numpy", inline="always")
def shear_frame(x, a0, a1, a2, b0, b1, b2, w1, w2):
    """Unit normal n (A → B) of the current mid-plane and the shear frame (t1, t2) of
    the face with frame weights (w1, w2) (:func:`convected_frame`); x : (n, 3) [m]."""
    ex, ey, ez, gx, gy, gz = mid_plane_edges(x, a0, a1, a2, b0, b1, b2)
    return convected_frame(ex, ey, ez, gx, gy, gz, w1, w2)


@njit(cache=True, inline="always")
def law_scalars(law):
    """The constants the pair law reads, from the law array of
    :func:`hpcfdem.fdem.cohesive_law.law_constants`: (mohr_coulomb 1.0 / study 0.0,
    1/σt, 1/τ1, 1/τ2 [1/Pa], cohesion c [Pa], tan φ, G_I, G_II [J/m²], μ)."""
    return (law[0], 1.0 / law[1], 1.0 / law[2], 1.0 / law[3], law[4], law[5], law[6],
            law[7], law[8])


@njit(cache=True, error_model="numpy", inline="always")
def pair_law_values(dx, dy, dz, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i,
                    lc, D, s0, s1, lf):
    """The law of one node pair on values, without branches (both sides of every test are
    computed and a select keeps one), so that the block kernel
    (:func:`hpcfdem.fdem.kernels_slots.interface_forces_blocks`) vectorises it over
    interfaces; :func:`pair_law` is this on arrays.

    Δ = (dx, dy, dz) = x[nb] − x[na] [m]; n, t1, t2 the frame; K [Pa/m]; w = A₀/3 [m²];
    area_i = A₀ [m²]; lc the law's constants (:func:`law_scalars`); D the pair's damage,
    (s0, s1) its accumulated slip [m], lf 1.0 if it is a failed pair that has left its
    partner (else 0.0).

    A failed pair (D = 1) faces its partner while its sliding and opening stay below the
    face size (δT², δn² ≤ A₀); beyond, it has left (lf = 1) and carries nothing. It comes
    back only in front of its partner (δn ≥ 0): back in range behind it (δn < 0, a pair
    that slid or turned around the face's edge) it stays left, since its compression
    penalty would switch on at the depth δn with the energy ½ K δn² from nothing.

    Returns
    -------
    (carries, tx, ty, tz [Pa] on side A (zero where it does not carry), elastic energy
     [J], fracture dissipation [J], friction dissipation [J], 1.0 if the pair reached
     D = 1 now else 0.0, new D, new s0, new s1, new lf)
    """
    mc, inv_sn, inv_t1, inv_t2, coh, tanphi, gc, gc2, mu_f = lc
    dn = dx * nx + dy * ny + dz * nz
    d1 = dx * t1x + dy * t1y + dz * t1z
    d2 = dx * t2x + dy * t2y + dz * t2z
    dnp = dn if dn > 0.0 else 0.0
    a1r = abs(d1)
    a2r = abs(d2)
    # study (max nominal stress): r = K max(⟨δn⟩/σn, |δ1|/τ1, |δ2|/τ2)
    r = dnp * inv_sn
    r = a1r * inv_t1 if a1r * inv_t1 > r else r
    r = a2r * inv_t2 if a2r * inv_t2 > r else r
    r *= K
    # Mohr–Coulomb: r = max(K⟨δn⟩/σt, K|δT| / (c + tan φ ⟨−K δn⟩)) (tension cut-off and a
    # shear strength that grows with the pressure on the face)
    st = d1 * d1 + d2 * d2
    ts = coh + tanphi * (-K * dn if dn < 0.0 else 0.0)
    r_mc = K * math.sqrt(st) / ts
    r_t = K * dnp * inv_sn
    r_mc = r_t if r_t > r_mc else r_mc
    r = r_mc if mc > 0.0 else r
    sq = dnp * dnp + st
    # mode-mix fracture energy: G_I in pure opening, G_II in pure shear, linear between
    # (β = δT²/δ²; G_II = G_I makes the law mode independent, the study's)
    beta = st / (sq if sq > 0.0 else 1.0)
    g_mix = gc + (gc2 - gc) * beta
    # initiation at r = 1 and linear softening along the current direction:
    # δ0 = δ/r, δf = 2 G_c/(K δ0), D = δf (δ − δ0)/(δ (δf − δ0)) = 2 G_c r (r − 1)/(2 G_c r² − K δ²)
    # (δ² = sq): no root and one division instead of a root and three, the dependent
    # operations the law is bound by. A strength so high that δf ≤ δ0 (a face pressed
    # hard under Mohr–Coulomb) leaves no softening branch: the pair fails at once.
    init = (D < 1.0) & (r > 1.0)
    g2r = 2.0 * g_mix * r
    den = g2r * r - K * sq
    snap = init & (den <= 0.0)
    Dt = g2r * (r - 1.0) / (den if init & (den > 0.0) else 1.0)  # safe in discarded lanes
    Dt = 1.0 if (Dt > 1.0) | snap else Dt
    grow = init & (Dt > D)
    d_frac = w * 0.5 * K * sq * (Dt - D) if grow else 0.0
    nf = 1.0 if grow & (Dt >= 1.0) else 0.0
    D = Dt if grow else D
    # a failed pair that slid or flew further apart than the face size no longer faces its
    # partner: no force, fragment contact (node-to-face) takes over; it faces it again
    # only from in front (δn ≥ 0), so its compression penalty starts from zero overlap
    far = (D >= 1.0) & ((d1 * d1 + d2 * d2 > area_i) | (dn * dn > area_i))
    gone = far | ((lf > 0.0) & (dn < 0.0))
    soft = (1.0 - D) * K
    tn = soft * dn if dn > 0.0 else K * dn
    t1 = soft * d1
    t2 = soft * d2
    tx = tn * nx + t1 * t1x + t2 * t2x
    ty = tn * ny + t1 * t1y + t2 * t2y
    tz = tn * nz + t1 * t1z + t2 * t2z
    # friction on the damaged fraction D in compression: a tangential spring K about the
    # accumulated slip, capped at μ|tn| (Alfano & Sacco 2006)
    fric = (dn < 0.0) & (D > 0.0) & (mu_f > 0.0)
    g1 = d1 - s0
    g2 = d2 - s1
    cap = mu_f * (-tn)
    gm = math.sqrt(g1 * g1 + g2 * g2)
    mag = K * gm
    slips = fric & (mag > cap)
    sc = cap / (mag if slips else 1.0)
    # D w cap (mag − cap)/K, written without the division by K
    d_fric = D * w * cap * gm * (1.0 - sc) if slips & (not gone) else 0.0
    g1 = g1 * sc if slips else g1
    g2 = g2 * sc if slips else g2
    fx = tx + D * K * (g1 * t1x + g2 * t2x)
    fy = ty + D * K * (g1 * t1y + g2 * t2y)
    fz = tz + D * K * (g1 * t1z + g2 * t2z)
    e_fr = w * 0.5 * (K * dn * dn + soft * (d1 * d1 + d2 * d2) + D * K * (g1 * g1 + g2 * g2))
    e_cl = w * 0.5 * (K * dn * dn + soft * (d1 * d1 + d2 * d2))
    e_op = w * 0.5 * soft * sq
    e = e_fr if fric else (e_cl if dn < 0.0 else e_op)
    # slip history: the slid position where the spring slips, the opening where the
    # spring is unstretched (open or frictionless damaged pair) or the pair has left
    n0 = d1 - g1 if slips else s0
    n1 = d2 - g2 if slips else s1
    reset = ((not fric) & (D > 0.0)) | gone
    n0 = d1 if reset else n0
    n1 = d2 if reset else n1
    carries = not gone
    return (carries, (fx if fric else tx) if carries else 0.0,
            (fy if fric else ty) if carries else 0.0, (fz if fric else tz) if carries else 0.0,
            e if carries else 0.0, d_frac, d_fric, nf, D, n0, n1, 1.0 if gone else 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def pair_law(x, na, nb, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, K, w, area_i, lc, dmg,
             slip, i, k):
    """Traction of node pair k of interface i (nodes na on side A, nb on side B) at the
    opening Δ = x[nb] − x[na] [m]; x : (n, 3) positions [m]: :func:`pair_law_values` on
    arrays.

    K penalty [Pa/m]; w = A₀/3 the pair's area weight [m²]; area_i = A₀ [m²]; lc the
    law's constants (:func:`law_scalars`); dmg (i, 3) and the pair history slip (i, 3, 3)
    (slip s0, s1 [m], left flag) are updated in place (damage irreversible).

    Returns
    -------
    (carries: False when a failed pair has left its partner (no force), tx, ty, tz the
     traction on side A [Pa] (side B gets −t), elastic energy [J], fracture dissipation
     [J], friction dissipation [J], 1 if the pair reached D = 1 now else 0)
    """
    carries, tx, ty, tz, e, dfr, dfc, nf, D, s0, s1, lf = pair_law_values(
        x[nb, 0] - x[na, 0], x[nb, 1] - x[na, 1], x[nb, 2] - x[na, 2], nx, ny, nz, t1x, t1y,
        t1z, t2x, t2y, t2z, K, w, area_i, lc, dmg[i, k], slip[i, k, 0], slip[i, k, 1],
        slip[i, k, 2])
    dmg[i, k] = D
    slip[i, k, 0] = s0
    slip[i, k, 1] = s1
    slip[i, k, 2] = lf
    return carries, tx, ty, tz, e, dfr, dfc, int(nf)


@njit(cache=True, fastmath=True, inline="always")
def add_pair_force(f, na, nb, fx, fy, fz):
    """f[na] += (fx, fy, fz) and f[nb] −= (fx, fy, fz) [N]; f : (n, 3)."""
    f[na, 0] += fx
    f[na, 1] += fy
    f[na, 2] += fz
    f[nb, 0] -= fx
    f[nb, 1] -= fy
    f[nb, 2] -= fz


@njit(cache=True, fastmath=True, inline="always")
def add_pair_force_cm(f, na, nb, fx, fy, fz):
    """:func:`add_pair_force` on a component-major (3, n) array (``state.f.T``) [N]."""
    f[0, na] += fx
    f[1, na] += fy
    f[2, na] += fz
    f[0, nb] -= fx
    f[1, nb] -= fy
    f[2, nb] -= fz


@njit(cache=True, fastmath=True, inline="always")
def pair_opening_cm(x, nodes, i, k):
    """(a, b, Δ = x_b − x_a [m]) of pair k of interface i; x a (3, n) array, nodes (i, 6)
    (side A's three node ids, then side B's)."""
    a = nodes[i, k]
    b = nodes[i, 3 + k]
    return a, b, x[0, b] - x[0, a], x[1, b] - x[1, a], x[2, b] - x[2, a]


@njit(cache=True, fastmath=True, inline="always")
def linear_pairs_cm(x, f, nodes, i, w, lq, e):
    """K Δ of the pairs of intact interface i within the linear range |Δ|² ≤ lq [m²],
    added into f; x, f : (3, n), w = A₀/3 · K [N/m]. Returns (e plus their elastic energy
    [J], added pair by pair; bit mask of the pairs out of the range, left untouched)."""
    bits = 0
    for k in range(3):
        a, b, dx, dy, dz = pair_opening_cm(x, nodes, i, k)
        s2 = dx * dx + dy * dy + dz * dz
        if s2 <= lq:
            e += 0.5 * w * s2
            add_pair_force_cm(f, a, b, w * dx, w * dy, w * dz)
        else:
            bits |= 1 << k
    return e, bits


@njit(cache=True, fastmath=True, inline="always")
def intact_stays_elastic(x, a0, a1, a2, b0, b1, b2, K, smin2, sig_n, tau_min2):
    """True when no pair of an *intact* interface (D = 0 at its 3 pairs) can initiate, so
    that its traction is K Δ at every pair (the law with D = 0, compression included).

    Sufficient tests, cheapest first: K²|Δ|² ≤ σ_min² at every pair (no normal needed);
    else, with the current mid-plane normal n, K δn ≤ σn and K²(|Δ|² − δn²) ≤ τ_min² at
    every pair, which bounds the max-nominal-stress ratio r ≤ 1 since |δ1|, |δ2| ≤ |δ_T|
    (keeps compressed intact faces off the full law: on a loaded grain most active
    interfaces are intact and pressed).

    x : (n, 3) [m]; K [Pa/m]; smin2 = min(σn, τ1, τ2)² [Pa²]; sig_n [Pa];
    tau_min2 = min(τ1, τ2)² [Pa²].
    """
    K2 = K * K
    far = False
    for k in range(3):
        a = a0 if k == 0 else (a1 if k == 1 else a2)
        b = b0 if k == 0 else (b1 if k == 1 else b2)
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        if K2 * (dx * dx + dy * dy + dz * dz) > smin2:
            far = True
    if not far:
        return True
    return pressed_intact_stays_elastic(x, a0, a1, a2, b0, b1, b2, K, sig_n, tau_min2)


@njit(cache=True, fastmath=True, inline="always")
def pressed_intact_stays_elastic(x, a0, a1, a2, b0, b1, b2, K, sig_n, tau_min2):
    """The normal-based half of :func:`intact_stays_elastic`: with the current mid-plane
    normal n, K δn ≤ σn and K²(|Δ|² − δn²) ≤ τ_min² at every pair (an intact interface
    pressed or sheared below τ_min cannot initiate). Same arguments [m, Pa/m, Pa, Pa²]."""
    K2 = K * K
    nx, ny, nz = mid_plane_normal(x, a0, a1, a2, b0, b1, b2)
    for k in range(3):
        a = a0 if k == 0 else (a1 if k == 1 else a2)
        b = b0 if k == 0 else (b1 if k == 1 else b2)
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        dn = dx * nx + dy * ny + dz * nz
        if K * dn > sig_n or K2 * (dx * dx + dy * dy + dz * dz - dn * dn) > tau_min2:
            return False
    return True


def _pressed_pairs(x, nodes, i, bits, w, K, sig_n, tau_min2, f):
    """The flagged pairs ``bits`` of intact interface i, when the normal-based test
    (:func:`pressed_intact_stays_elastic`) shows that it cannot initiate: their K Δ forces
    added into f (a node is in one pair of the interface, so adding them after its other
    pairs keeps each node's order), and their elastic energy returned [J]; −1 (nothing
    added) when the test fails. x, f : (3, n); w = A₀/3 · K [N/m]; K [Pa/m].

    Compiled twice from this one definition: inlined (``pressed_pairs_inline``) into the
    serial linear kernel, where it pays on a loaded grain (thousands of pressed
    interfaces per step); out of line (``pressed_pairs_cm``) in the plain slots of a rank
    (every node direct), whose larger loop is slower with it inlined. The same doubles
    either way. A slot with a row in F has its own copy
    (``kernels_slots._pressed_pairs_slots``), which delivers through F: one helper for
    both, called with the serial step's all-direct flags, would put the delivery test on
    the serial kernel's path, which slows it."""
    if not pressed_intact_stays_elastic(x.T, nodes[i, 0], nodes[i, 1], nodes[i, 2],
                                        nodes[i, 3], nodes[i, 4], nodes[i, 5], K, sig_n,
                                        tau_min2):
        return -1.0
    e = 0.0
    for k in range(3):
        if (bits >> k) & 1:
            a, b, dx, dy, dz = pair_opening_cm(x, nodes, i, k)
            e += 0.5 * w * (dx * dx + dy * dy + dz * dz)
            add_pair_force_cm(f, a, b, w * dx, w * dy, w * dz)
    return e


pressed_pairs_cm = njit(cache=True, fastmath=True)(_pressed_pairs)
pressed_pairs_inline = njit(fastmath=True, inline="always")(_pressed_pairs)

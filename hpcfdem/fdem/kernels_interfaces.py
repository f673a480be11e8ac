r"""The 6-node cohesive interfaces (bilinear, intrinsic): the law, and the serial kernels.

``linear_pair_forces`` is the serial step's stream over intact pairs in their linear
range; ``interface_forces`` is the reference entry of the full law on an interface list,
whose kernel is :func:`hpcfdem.fdem.kernels_slots.interface_forces_blocks` (one kernel
for the serial and the domain-decomposed step) and whose pair law is
:mod:`hpcfdem.fdem.pair_law`. The equations:

Geometry (current configuration, one interface, nodes a_k on tet A, b_k on tet B)::

    mid-plane  m_k = ½(a_k + b_k),  n = (m1−m0)×(m2−m0)/|…|   (normal A → B)
    shear frame  t1 = the current image of the face's reference direction T1 (global x
                 projected on the face, global z when |n·x| ≥ 0.99): T1 = w1 E + w2 G in
                 the reference edges, t1 ∝ w1 (m1−m0) + w2 (m2−m0) projected on the
                 plane, t2 = n×t1 (pair_law.convected_frame): it rotates with the face,
                 and it is the same vector for every numbering of the face's nodes
    opening at node pair k: Δ_k = b_k − a_k,  δn = Δ·n, δ1 = Δ·t1, δ2 = Δ·t2

Traction–separation at each of the 3 node pairs (nodal quadrature, weight A₀/3):

    initiation, study (max nominal stress):  r = K max(⟨δn⟩/σn, |δ1|/τ1, |δ2|/τ2) ≥ 1
    initiation, Mohr–Coulomb:  r = max(K⟨δn⟩/σt, K|δT| / (c + tan φ ⟨−K δn⟩)) ≥ 1
    effective opening δm = √(⟨δn⟩² + δ1² + δ2²), at initiation δm0 = δm / r
    linear softening, energy G_c = G_I + (G_II − G_I) δT²/δm² (the study: G_II = G_I):
               δmf = 2 G_c / (K δm0); δmf ≤ δm0 (a hard-pressed Mohr–Coulomb face): D = 1
    damage  D = max(D_old, δmf (δm − δm0) / (δm (δmf − δm0))) ∈ [0, 1]   (irreversible)
    tractions  tn = (1−D) K δn (δn ≥ 0),  tn = K δn (δn < 0: compression never damages)
               t1 = (1−D) K δ1,  t2 = (1−D) K δ2
    friction on damaged points in compression (Alfano & Sacco 2006): on the fraction D,
               a tangential spring K (δ_T − s) about the slip s, |K (δ_T − s)| ≤ μ |tn|
    forces     f_b −= (A₀/3) t,   f_a += (A₀/3) t

The work of the softening branch is ½ K δm0 δmf = G_c per unit area in every mode mix
(Camanho & Dávila, NASA/TM-2002-211737; Abaqus "MAXS" initiation with energy-based linear
damage evolution). Dissipation increment: (A₀/3) ½ K (⟨δn⟩² + δ1² + δ2²) ΔD.
A fully failed point (D = 1) keeps the compressive penalty and friction: a contact pair,
as long as its sliding and opening stay below the face size (|δ_T|², δn² ≤ A₀); beyond
that the pair no longer faces its partner and carries nothing (fragment contact acts),
and it faces it again only from in front (δn ≥ 0): back in range behind it, its
compression penalty would start at the depth δn (the energy ½ K δn² from nothing).

Fast path: an intact interface (D = 0 at its 3 points) that cannot initiate carries K Δ at
every point (no shear frame, no law): K|Δ_k| ≤ min(σn, τ1, τ2) at every point, or, with
the current normal, K δn ≤ σn and K|δ_T| ≤ min(τ1, τ2) at every point
(:func:`hpcfdem.fdem.pair_law.intact_stays_elastic`: keeps pressed intact faces, most
of a loaded grain, off the full law). Same result to round-off. ``linear_pair_forces``
applies both tests before it hands an intact interface to the full law, so pressed intact
faces stay in its stream.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernels_slots import interface_forces_blocks
from .pair_law import linear_pairs_cm, pressed_pairs_inline
from .prefetch import AHEAD, prefetch_linear_side_b


@njit(cache=True)
def interface_forces(x, iface, ids, area, stiff, frame_w, law, dmg, slip, f):
    """Cohesive forces of the interfaces ``ids``, added into f; damage updated in place.

    The full law of :func:`hpcfdem.fdem.kernels_slots.interface_forces_blocks` with every
    node direct (one loop for the serial and the domain-decomposed step). This entry
    allocates its flags per call: the reference API for tests and small drivers; the
    solver calls the slot kernel with preallocated flags.

    Parameters
    ----------
    x : (n, 3) node positions [m] (ghost rows allowed)
    iface : (i, 6) int node ids [a0, a1, a2, b0, b1, b2]
    ids : (k,) int interfaces to compute (interior or halo list)
    area : (i,) reference face area A₀ [m²];  stiff : (i,) penalty K [Pa/m]
    frame_w : (i, 2) frame weights of each face (:func:`hpcfdem.fdem.pair_law.convected_frame`)
    law : (12,) the law's constants (:func:`hpcfdem.fdem.cohesive_law.law_constants`)
    dmg : (i, 3) damage per node pair, updated in place (irreversible)
    slip : (i, 3, 3) history per node pair: accumulated tangential slip (t1, t2) [m] and
        1.0 where a failed pair has left its partner (until it is back in front of it)
    f : (n, 3) forces, accumulated [N]

    Returns
    -------
    (elastic energy [J], fracture dissipation of this call [J], friction dissipation of
     this call [J], number of node pairs that reached D = 1 in this call)
    """
    frow = np.full(iface.shape[0], -1, np.int32)
    return interface_forces_blocks(x, iface, ids, area, stiff, frame_w, law, dmg, slip, frow,
                                   np.zeros((1, 3, 4)), np.zeros((1, 6), np.bool_), f, 1.0)


@njit(cache=True, fastmath=True)
def linear_pair_forces(x, nodes, wk, lim, stiff, sig_n, tau_min2, f, viol, ahead=AHEAD):
    """Forces of the intact interfaces that cannot initiate, pair by pair: K Δ.

    A pair of an intact interface (D = 0) with K|Δ| ≤ min(σn, τ1, τ2) cannot initiate
    damage (r ≤ K|Δ|/σ_min ≤ 1) and its traction is K Δ in every direction, compression
    included: no frame, no square root, and each pair decides on its own (the per-interface
    fast path of :func:`interface_forces` needs all three). When a pair leaves that range,
    the normal-based test (:func:`hpcfdem.fdem.pair_law.pressed_intact_stays_elastic`:
    pressed, or sheared below τ_min) may still show that the interface cannot initiate:
    its remaining pairs carry K Δ too, in this step. Otherwise the pairs out of the range
    are flagged in ``viol`` and left to the full law
    (:func:`hpcfdem.fdem.kernels_slots.pair_list_forces_slots`); an interface with
    lim < 0 is *active*: the full law computes all its pairs.

    Parameters
    ----------
    x : (3, n) C-contiguous positions [m] (``state.x.T``)
    nodes : (i, 6) uint32 node ids of every interface: side A's pair nodes, then side
        B's (unsigned: a signed index costs a wrap-around test per access)
    wk : (i,) A₀/3 · K [N/m];  lim : (i,) (σ_min / K)² [m²], or −1 for an active interface
    stiff : (i,) penalty K [Pa/m];  sig_n : σn [Pa];  tau_min2 : min(τ1, τ2)² [Pa²]
    f : (3, n) forces, accumulated [N] (``state.f.T``)
    viol : (i,) uint8, bit k set for pair k out of the linear range (not cleared here)
    ahead : side B's nodes of interface i + ahead are prefetched while i computes
        (:mod:`hpcfdem.fdem.prefetch`; 0: none); the result does not depend on it

    Returns
    -------
    (elastic energy of the pairs computed here [J], number of interfaces flagged)
    """
    e = 0.0
    nv = 0
    m = nodes.shape[0]
    for i in range(m):
        j = i + ahead
        if ahead > 0 and j < m:
            prefetch_linear_side_b(x, f, nodes, lim, j)
        lq = lim[i]
        if lq < 0.0:
            continue
        w = wk[i]
        e, bits = linear_pairs_cm(x, f, nodes, i, w, lq, e)
        if bits:
            ep = pressed_pairs_inline(x, nodes, i, bits, w, stiff[i], sig_n, tau_min2, f)
            if ep < 0.0:
                viol[i] = bits
                nv += 1
            else:
                e += ep
    return e, nv


@njit(cache=True)
def take_flagged(viol, q, pairs):
    """The interfaces the linear kernels flagged, and their flagged pairs; clears the flags.

    The early crush hands a few pairs over in every step, so the scan over all
    interfaces runs every step while it finds almost nothing: it reads the flags as
    8-byte words and skips a zero word at once, where a byte-wise scan or numpy's
    ``flatnonzero`` plus a concatenation per pair index and a sort visit every byte and
    allocate. The outputs go into the caller's buffers (no allocation in the step).

    Parameters
    ----------
    viol : (i,) uint8 bit masks, bit k set for pair k of interface i (cleared here); i a
        multiple of 8 (``PairTable`` pads it)
    q : (≥ m,) integer buffer for the flagged interface ids (uint32 in the step)
    pairs : (≥ 3 m,) integer buffer for the flagged pairs 3 i + k

    Returns
    -------
    (m, p): q[:m] the ascending flagged interfaces, pairs[:p] their ascending flagged
    pairs; m = −1 (flags left as they are) when q or pairs is too small
    """
    words = viol.view(np.uint64)
    nq = 0
    npairs = 0
    for w in range(words.shape[0]):
        if words[w]:
            for i in range(8 * w, 8 * w + 8):
                b = viol[i]
                if b:
                    if nq == q.shape[0] or npairs + 3 > pairs.shape[0]:
                        return -1, 0
                    q[nq] = i
                    nq += 1
                    for k in range(3):
                        if (b >> k) & 1:
                            pairs[npairs] = 3 * i + k
                            npairs += 1
    for j in range(nq):  # only the flagged bytes: the scan read the rest as zero words
        viol[q[j]] = 0
    return nq, npairs


_EVERY = np.zeros(0, np.bool_)  # merge_new's "no membership filter"


@njit(cache=True)
def merge_new(buf, n, ids, lim, member):
    """Insert into the ascending list buf[:n], in place, the ids d of ``ids`` that are not
    active yet (lim[d] ≥ 0) and, unless ``member`` is empty, belong to the list
    (member[d]); lim is left as it is. A merge from the back: O(n + m), no allocation.

    Parameters
    ----------
    buf : (≥ n + m,) integer buffer (uint32 in the step); buf[:n] ascending
    n : the current length
    ids : (m,) integer, ascending, unique interface ids
    lim : (i,) linear-range limits [m²], −1 marks an active interface
    member : (i,) bool, the interfaces of the list, or (0,) for every interface

    Returns
    -------
    the new length (buf[:length] ascending)
    """
    every = member.shape[0] == 0
    m = 0
    for j in range(ids.shape[0]):
        d = ids[j]
        if lim[d] >= 0.0 and (every or member[d]):
            m += 1
    i = n - 1
    w = n + m - 1
    for j in range(ids.shape[0] - 1, -1, -1):
        d = ids[j]
        if lim[d] < 0.0 or not (every or member[d]):
            continue
        while i >= 0 and buf[i] > d:
            buf[w] = buf[i]
            w -= 1
            i -= 1
        buf[w] = d
        w -= 1
    return n + m


@njit(cache=True)
def merge_active(active, n_active, ids, lim):
    """Add the interfaces ``ids`` to the ascending active list active[:n_active], in
    place; their lim set to −1.

    :func:`merge_new` into the same buffer, O(a + m), no allocation (rescanning lim with
    ``flatnonzero``, or numpy's unique + insert, allocate the whole list at every call).

    Parameters
    ----------
    active : (≥ a + m,) integer buffer (uint32 in the step); active[:n_active] ascending
        active interface ids
    n_active : a, the current length
    ids : (m,) integer, ascending, unique ids to activate (already active ones are skipped)
    lim : (i,) linear-range limits [m²], −1 marks an active interface (updated)

    Returns
    -------
    the new length (active[:length] ascending)
    """
    n = merge_new(active, n_active, ids, lim, _EVERY)
    for j in range(ids.shape[0]):
        lim[ids[j]] = -1.0
    return n

"""Partition the tetrahedra of one grain over ranks (graph partition, balanced by work).

The graph: one vertex per tetrahedron, one edge per interface (internal face). A vertex
weighs the work it brings to a step: ``TET_WORK`` for the tet plus half of each of its
interfaces (``IFACE_WORK`` each), so balancing vertex weights balances tets + interfaces.
The edge cut is the number of *halo interfaces* (their two tets on different ranks).

Three partitioners, and the rule that picks one:

* ``"axial"``: sectors around the loading axis (z through the grain's work-weighted
  centroid), of equal work, their first cut turned to the angle of the fewest cut
  interfaces. The work a crush adds, the full law on damaged interfaces, grows at the two
  platens and along the axis between them; every sector spans both platens and reaches
  the axis, so each rank gets its share of that work at every stage of the crush. On
  sphere_5120 (``hpcfdem bench partition``) the busiest of 2–16 ranks holds 1.00–1.41× the
  mean of the active interfaces over the crush, against up to 2.0 (2 ranks) to 13.9
  (16 ranks) for METIS, for 1.2–2.2× its cut; a sector's cut does not shrink with P.
* ``"metis"`` (pymetis, k-way, fixed seed): the fewest cut interfaces, blind to where the
  load goes; the standard for a static work distribution.
* ``"rcb"``: recursive coordinate bisection, a dependency-free fallback.
* ``"auto"`` (the crush's default): axial up to ``AXIAL_MAX_PARTS`` ranks, METIS above,
  where the sectors' halo outweighs the balance they buy (docs/scaling.md, "Partition").

Public functions
----------------
tet_work_weights(n_tets, iface_tets)                     (t,) int64 vertex weights
partition_tets(n_tets, iface_tets, nparts, ...)          (t,) int32 part id per tet + stats
axial_sectors(centroids, weights, nparts, iface_tets)    (t,) int32 sectors around z
"""

from __future__ import annotations

import numpy as np

from ..errors import ParallelError

PARTITION_METHODS = ("auto", "axial", "metis", "rcb")
DEFAULT_PARTITION = "auto"  # the crush's partitioner (module docstring)
AXIAL_MAX_PARTS = 16  # "auto" takes sectors up to this many parts, METIS above
TET_WORK = 2  # relative cost of one tet per step (measured: tets ≈ interfaces per element)
IFACE_WORK = 2  # relative cost of one interface; half goes to each side


def tet_work_weights(n_tets: int, iface_tets: np.ndarray) -> np.ndarray:
    """Integer work weight per tet: TET_WORK + IFACE_WORK/2 per interface it takes part in.

    Parameters
    ----------
    n_tets : number of tetrahedra
    iface_tets : (i, 2) int, the two tets of each interface
    """
    deg = np.bincount(np.asarray(iface_tets).ravel(), minlength=n_tets)
    return (TET_WORK + (IFACE_WORK // 2) * deg).astype(np.int64)


def _csr(n_tets: int, iface_tets: np.ndarray):
    a, b = iface_tets[:, 0], iface_tets[:, 1]
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    order = np.lexsort((dst, src))
    src, dst = src[order], dst[order]
    xadj = np.zeros(n_tets + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n_tets), out=xadj[1:])
    return xadj, dst.astype(np.int64)


def _edge_cut(part: np.ndarray, iface_tets: np.ndarray) -> int:
    """Interfaces whose two tets are in different parts (the halo interfaces)."""
    return int(np.count_nonzero(part[iface_tets[:, 0]] != part[iface_tets[:, 1]]))


def _rcb(centroids: np.ndarray, weights: np.ndarray, nparts: int) -> np.ndarray:
    """Recursive coordinate bisection: split along the longest extent at the weighted median."""
    part = np.zeros(len(weights), dtype=np.int32)

    def split(idx: np.ndarray, first: int, count: int) -> None:
        if count == 1:
            part[idx] = first
            return
        left = count // 2
        pts = centroids[idx]
        axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
        order = idx[np.argsort(pts[:, axis], kind="stable")]
        cw = np.cumsum(weights[order])
        cut = int(np.searchsorted(cw, cw[-1] * left / count))
        split(order[: cut + 1], first, left)
        split(order[cut + 1 :], first + left, count - left)

    split(np.arange(len(weights)), 0, nparts)
    return part


AXIAL_START_ANGLES = 12  # first-cut angles tried in [0, 2π/nparts): the fewest cut wins


def _sector_parts(phi: np.ndarray, weights: np.ndarray, nparts: int, start: float):
    order = np.argsort(np.mod(phi - start, 2.0 * np.pi), kind="stable")
    cw = np.cumsum(weights[order])
    part = np.empty(phi.size, np.int32)
    part[order] = np.minimum((cw - 1) * nparts // cw[-1], nparts - 1)
    return part


def axial_sectors(centroids: np.ndarray, weights: np.ndarray, nparts: int,
                  iface_tets: np.ndarray) -> np.ndarray:
    """Sectors of equal work around the z axis through the weighted centroid.

    Parameters
    ----------
    centroids : (t, 3) tet centroids [m];  weights : (t,) int work per tet
    nparts : number of sectors;  iface_tets : (i, 2) the two tets of each interface

    Each tet goes to the sector of its azimuth φ (about that axis); the sector cuts are at
    the work quantiles of φ from a start angle, the one of AXIAL_START_ANGLES evenly spaced
    in [0, 2π/nparts) that cuts the fewest interfaces (the first on a tie).
    """
    c = np.asarray(centroids, np.float64)
    w = np.asarray(weights, np.int64)
    axis = (c[:, :2] * w[:, None]).sum(axis=0) / w.sum()
    phi = np.arctan2(c[:, 1] - axis[1], c[:, 0] - axis[0])
    best, best_cut = None, None
    for start in np.arange(AXIAL_START_ANGLES) * (2.0 * np.pi / nparts / AXIAL_START_ANGLES):
        part = _sector_parts(phi, w, nparts, float(start))
        cut = _edge_cut(part, iface_tets)
        if best_cut is None or cut < best_cut:
            best, best_cut = part, cut
    return best


def partition_tets(
    n_tets: int,
    iface_tets: np.ndarray,
    nparts: int,
    centroids: np.ndarray | None = None,
    method: str = "metis",
    seed: int = 0,
) -> tuple[np.ndarray, dict]:
    """Assign each tet to one of ``nparts`` ranks, balancing work and cutting few interfaces.

    Parameters
    ----------
    n_tets : number of tetrahedra
    iface_tets : (i, 2) int, the two tets of each interface
    nparts : number of parts (ranks)
    centroids : (t, 3) tet centroids [m]; needed for ``method="axial"`` and ``"rcb"``
        (``"auto"`` without them takes METIS)
    method : "metis" (default here; the crush passes its own), "axial", "rcb" or "auto"
        (axial up to AXIAL_MAX_PARTS parts, METIS above)
    seed : METIS random seed (fixed, so a partition is reproducible)

    Returns
    -------
    part : (t,) int32 part id of every tet
    stats : dict with ``edge_cut`` (halo interfaces), ``imbalance`` (max work / mean work),
            ``work`` (per part) and ``method`` (the one used: "auto" resolved)
    """
    iface_tets = np.asarray(iface_tets, dtype=np.int64).reshape(-1, 2)
    if nparts < 1:
        raise ParallelError(f"cannot partition into {nparts} parts")
    if n_tets < nparts:
        raise ParallelError(f"{n_tets} tets cannot be split over {nparts} ranks")
    if method == "auto":
        method = "axial" if nparts <= AXIAL_MAX_PARTS and centroids is not None else "metis"
    w = tet_work_weights(n_tets, iface_tets)
    if nparts == 1:
        part = np.zeros(n_tets, dtype=np.int32)
    elif method == "metis":
        import pymetis

        xadj, adjncy = _csr(n_tets, iface_tets)
        opts = pymetis.Options(seed=seed, contig=0)
        graph = pymetis.CSRAdjacency(xadj, adjncy)
        _, membership = pymetis.part_graph(nparts, graph, vweights=w, options=opts)
        part = np.asarray(membership, dtype=np.int32)
    elif method in ("rcb", "axial") and centroids is None:
        raise ParallelError(f"method={method!r} needs tet centroids")
    elif method == "rcb":
        part = _rcb(np.asarray(centroids, dtype=np.float64), w, nparts)
    elif method == "axial":
        part = axial_sectors(centroids, w, nparts, iface_tets)
    else:
        raise ParallelError(f"unknown partition method {method!r} "
                            f"(one of {', '.join(PARTITION_METHODS)})")
    work = np.bincount(part, weights=w, minlength=nparts)
    stats = {
        "method": method if nparts > 1 else "none",
        "edge_cut": _edge_cut(part, iface_tets),
        "imbalance": float(work.max() / work.mean()),
        "work": work.astype(np.int64).tolist(),
    }
    return part, stats

"""Local repair of folded output surfaces: untangle the crossing triangles, keep the shape.

A coarse geodesic sampling of an SH surface can fold a few triangles over their
neighbours where the surface turns faster than the sampling (a Cartesian SH at 80 or 320
triangles, a sharp fragment edge). Such a surface is not a valid solid
(:func:`hpcfdem.shapes.validate.surface_defects`: ``self-intersecting``), yet it is the
right shape everywhere but there. The repair moves only the vertices of the crossing
triangles (``rings`` = 0) and, while crossings persist, a ring of up to ``max_rings`` = 2
edges around them, by the umbrella (uniform) Laplacian
(Taubin 1995, "A signal processing approach to fair surface design", eq. 1)::

    x_i ← x_i + λ (1/|N(i)|  Σ_{j ∈ N(i)} x_j − x_i),     i in the movable set

Jacobi sweeps (all movable vertices from the same old positions), λ = ``step``; after every
sweep the crossing pairs are recomputed and the movable set follows them. When the
crossings persist for ``patience`` sweeps the ring grows by one edge (up to
``max_rings``); after ``max_iterations`` sweeps the repair gives up. A repaired surface is
accepted only if it passes every check of ``surface_defects`` and every shape index of
:data:`CHECKED_INDICES` (``shape_indices`` on the repaired and the unrepaired output, same
mesh) moves by less than ``tolerance`` (1 %) relative to the unrepaired one; otherwise the
output is left as it was and stays invalid.

Only self-intersection is repaired: an open, non-manifold or inverted output, or a
spherical SH with r ≤ 0 (the model itself is wrong there), is not a fold of a few
triangles.

Public
------
CHECKED_INDICES                              the indices a repair must keep within tolerance
vertex_neighbours(faces, n) -> (indptr, idx) CSR one-ring of every vertex
untangle(v, f, ...) -> (v_new, moved, iterations, rings, pairs_left)
repair_output(v, f, radii, ...) -> (v, verdict, repair)   verdict after, repair record
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .validate import self_intersecting_pairs, surface_defects

CHECKED_INDICES = ("aspect_ratio", "roundness", "sphericity", "convexity", "volume_m3")
REPAIR_TOLERANCE = 0.01  # largest relative change of any checked index a repair may cause
REPAIRABLE = ("self-intersecting",)  # the only defect names a local move can remove


def vertex_neighbours(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """One-ring of every vertex as CSR: neighbours of i are ``idx[indptr[i]:indptr[i+1]]``.

    ``faces`` (m, 3) int; each undirected edge gives each end one neighbour entry.
    """
    f = np.asarray(faces, np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    key = np.unique(a * n_vertices + b)  # each directed edge once
    src, dst = key // n_vertices, key % n_vertices
    indptr = np.zeros(n_vertices + 1, np.int64)
    np.cumsum(np.bincount(src, minlength=n_vertices), out=indptr[1:])
    return indptr, dst.astype(np.int64)


@njit(cache=True)
def _grow(mask, indptr, idx, rings):
    """``mask`` (n,) bool grown by ``rings`` edges over the one-ring graph (new array)."""
    cur = mask.copy()
    for _ in range(rings):
        nxt = cur.copy()
        for i in range(cur.shape[0]):
            if cur[i]:
                for k in range(indptr[i], indptr[i + 1]):
                    nxt[idx[k]] = True
        cur = nxt
    return cur


@njit(cache=True)
def _umbrella_sweep(v, indptr, idx, movable, step):
    """One Jacobi sweep of the umbrella Laplacian over the movable vertices (new array)."""
    out = v.copy()
    for i in range(v.shape[0]):
        if not movable[i]:
            continue
        deg = indptr[i + 1] - indptr[i]
        if deg == 0:
            continue
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j = idx[k]
            m0 += v[j, 0]
            m1 += v[j, 1]
            m2 += v[j, 2]
        out[i, 0] = v[i, 0] + step * (m0 / deg - v[i, 0])
        out[i, 1] = v[i, 1] + step * (m1 / deg - v[i, 1])
        out[i, 2] = v[i, 2] + step * (m2 / deg - v[i, 2])
    return out


def untangle(
    v: np.ndarray,
    f: np.ndarray,
    *,
    rings: int = 0,
    max_rings: int = 2,
    step: float = 0.5,
    max_iterations: int = 100,
    patience: int = 15,
) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """Move the vertices around the crossing triangles until none cross (module docstring).

    ``v`` (n, 3) [m], ``f`` (m, 3). Returns ``(v_new (n, 3), moved (n,) bool, iterations,
    rings, pairs_left)``: the vertices ever moved, the sweeps run, the final ring width and
    the crossing pairs left (0 when untangled). ``v`` itself is not modified.
    """
    x = np.array(v, np.float64, copy=True)
    f = np.ascontiguousarray(f, np.int64)
    indptr, idx = vertex_neighbours(f, len(x))
    moved = np.zeros(len(x), bool)
    pairs = self_intersecting_pairs(x, f, max_pairs=100_000)
    best, since = len(pairs), 0
    it = 0
    while len(pairs) and it < max_iterations:
        seed = np.zeros(len(x), bool)
        seed[f[pairs.ravel()].ravel()] = True
        movable = _grow(seed, indptr, idx, rings)
        x = _umbrella_sweep(x, indptr, idx, movable, step)
        moved |= movable
        it += 1
        pairs = self_intersecting_pairs(x, f, max_pairs=100_000)
        if len(pairs) < best:
            best, since = len(pairs), 0
        else:
            since += 1
            if since >= patience and rings < max_rings:
                # stuck: the fold is wider than the ring, so widen it by one edge
                rings, since = rings + 1, 0
    return x, moved, it, rings, len(pairs)


def _indices(v: np.ndarray, f: np.ndarray) -> dict | None:
    """The :data:`CHECKED_INDICES` of a surface, or None where they cannot be computed."""
    from ..errors import HpcfdemError
    from .indices import shape_indices
    from .surface import Surface

    try:
        ind = shape_indices(Surface(v, f, "repair"))
    except (HpcfdemError, ValueError, ArithmeticError):
        return None
    return {k: float(ind[k]) for k in CHECKED_INDICES}


def repair_output(
    vertices: np.ndarray,
    faces: np.ndarray,
    radii: np.ndarray | None = None,
    *,
    verdict: dict | None = None,
    tolerance: float = REPAIR_TOLERANCE,
    max_iterations: int = 100,
) -> tuple[np.ndarray, dict, dict]:
    """Validate an output surface and, if it is only folded, repair it locally.

    ``vertices`` (n, 3) [m], ``faces`` (m, 3), ``radii`` (n,) [m] or None as in
    :func:`hpcfdem.shapes.validate.surface_defects`; ``verdict``: that function's result
    for this surface when the caller has it already. Returns ``(vertices, verdict,
    repair)``: the vertices to use (repaired or the input), the verdict on them, and the
    record ``repair`` = {``attempted``, ``repaired``, ``moved_vertices``, ``iterations``,
    ``rings``, ``pairs_before``, ``pairs_left``, ``index_changes`` (relative change of
    each of :data:`CHECKED_INDICES`), ``max_index_change``, ``reason``}; ``attempted`` is
    False for a valid surface or a defect no local move removes.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if verdict is None:
        verdict = surface_defects(v, f, radii=radii)
    rec: dict = {"attempted": False, "repaired": False, "moved_vertices": 0,
                 "iterations": 0, "rings": 0, "pairs_before": verdict["self_intersecting_pairs"],
                 "pairs_left": verdict["self_intersecting_pairs"], "index_changes": {},
                 "max_index_change": None, "reason": ""}  # fmt: skip
    if verdict["valid"]:
        rec["reason"] = "valid as evaluated"
        return v, verdict, rec
    names = {d.split(":")[0] for d in verdict["defects"]}
    if not names <= set(REPAIRABLE):
        rec["reason"] = "not a fold: " + ", ".join(sorted(names - set(REPAIRABLE)))
        return v, verdict, rec
    rec["attempted"] = True
    x, moved, it, rings, left = untangle(v, f, max_iterations=max_iterations)
    rec.update(moved_vertices=int(moved.sum()), iterations=it, rings=rings, pairs_left=left)
    if left:
        rec["reason"] = f"{left} crossing pairs left after {it} sweeps"
        return v, verdict, rec
    after = surface_defects(x, f, radii=radii)
    if not after["valid"]:
        rec["reason"] = "untangled but not valid: " + "; ".join(after["defects"])
        return v, verdict, rec
    old, new = _indices(v, f), _indices(x, f)
    if old is None or new is None:
        rec["reason"] = "shape indices not computable"
        return v, verdict, rec
    ch = {k: abs(new[k] - old[k]) / abs(old[k]) if old[k] != 0 else float("inf")
          for k in CHECKED_INDICES}  # fmt: skip
    rec["index_changes"] = ch
    rec["max_index_change"] = max(ch.values())
    if not rec["max_index_change"] < tolerance:
        worst = max(ch, key=ch.get)
        rec["reason"] = (f"untangled, but {worst} moved by {100 * ch[worst]:.2f} % "
                         f"(limit {100 * tolerance:g} %); kept unrepaired")  # fmt: skip
        return v, verdict, rec
    rec["repaired"] = True
    rec["reason"] = f"untangled {int(moved.sum())} vertices in {it} sweeps"
    return x, after, rec

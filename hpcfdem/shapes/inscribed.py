"""Largest inscribed sphere of a closed triangle mesh, from the exact distance field.

Public
------
point_triangle_distances(points, v, f)   exact unsigned distance (k,) [m] to the triangle set
winding_numbers(points, v, f)            generalised winding number (k,): ≈1 inside, ≈0 outside
inscribed_sphere(v, f, ...)              (centre (3,), radius [m]) of the largest inscribed sphere

Method
------
The radius of the largest sphere inside a closed surface is the maximum over interior
points ``p`` of the distance field ``d(p) = min_t dist(p, triangle t)``; its centre is that
maximiser (a vertex of the medial axis). ``d`` is 1-Lipschitz, so a grid of spacing ``g``
contains an interior point within ``g·√3/2`` of the maximiser whose value is at most
``g·√3/2`` below the maximum. We

1. evaluate a cheap upper bound ``d_s ≥ d`` (distance to the nearest sample among the
   vertices and face centroids, scipy ``cKDTree``) on a regular grid over the bounding box;
2. visit grid points in decreasing ``d_s``, classify them inside/outside with the
   generalised winding number (Jacobson et al. 2013, solid angle of each triangle by
   Van Oosterom & Strackee 1983) and evaluate the exact distance (closest point on a
   triangle, Ericson 2005 §5.1.5) until no unvisited point can beat the best by more
   than the grid bound;
3. refine the best few, well-separated grid points by Nelder-Mead on ``−d(p)`` (over the
   triangles that can be nearest within 3 grid spacings of the start) to a tolerance of
   ``rtol`` of the radius; the exact distance over all triangles and the winding number
   then score each result. Point–triangle distances are trimesh's
   (:mod:`hpcfdem.shapes.geometry`).

The result is exact for the triangulation to the optimiser tolerance (tests: icosphere,
ellipsoid, cube and L-shaped solid, all to < 1 % of the radius, usually < 0.1 %).
The winding-number kernel is numba ``@njit(cache=True)`` over flat arrays: trimesh has
no generalised winding number, and its containment test (``Trimesh.contains``, ray
parity) needs rtree, which the project does not pin, and ran 5.9x slower than this kernel
on grids of 1728 points over frag46 surfaces (``python -m hpcfdem.bench.geometry``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import MeshError
from .geometry import point_surface_distance


@njit(cache=True)
def _winding(points, v, f):
    """Generalised winding number Σ Ω_t / 4π of each point (Van Oosterom & Strackee 1983)."""
    k = points.shape[0]
    out = np.empty(k)
    for i in range(k):
        total = 0.0
        for t in range(f.shape[0]):
            ax = v[f[t, 0], 0] - points[i, 0]
            ay = v[f[t, 0], 1] - points[i, 1]
            az = v[f[t, 0], 2] - points[i, 2]
            bx = v[f[t, 1], 0] - points[i, 0]
            by = v[f[t, 1], 1] - points[i, 1]
            bz = v[f[t, 1], 2] - points[i, 2]
            cx = v[f[t, 2], 0] - points[i, 0]
            cy = v[f[t, 2], 1] - points[i, 1]
            cz = v[f[t, 2], 2] - points[i, 2]
            la = np.sqrt(ax * ax + ay * ay + az * az)
            lb = np.sqrt(bx * bx + by * by + bz * bz)
            lc = np.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
            den = (
                la * lb * lc
                + (ax * bx + ay * by + az * bz) * lc
                + (ax * cx + ay * cy + az * cz) * lb
                + (bx * cx + by * cy + bz * cz) * la
            )
            total += 2.0 * np.arctan2(det, den)
        out[i] = total / (4.0 * np.pi)
    return out


def point_triangle_distances(points: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Exact unsigned distance [m] of each point (k, 3) to the surface (v (n, 3), f (m, 3)).

    :func:`hpcfdem.shapes.geometry.point_surface_distance` (trimesh's closest point on a
    triangle).
    """
    return point_surface_distance(points, v, f)


def _dist_each(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Distance (m,) of one point x (3,) to every triangle of tri (m, 3, 3) (trimesh)."""
    from trimesh.triangles import closest_point

    p = np.broadcast_to(x, (len(tri), 3))
    return np.linalg.norm(closest_point(tri, p) - p, axis=1)


def winding_numbers(points: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Generalised winding number (k,) of each point: 1 inside an outward closed mesh, 0 outside.

    Jacobson, Kavan & Sorkine-Hornung (2013), "Robust inside-outside segmentation using
    generalized winding numbers"; the solid angle of a triangle seen from p follows
    Van Oosterom & Strackee (1983).
    """
    pts = np.ascontiguousarray(np.atleast_2d(points), np.float64)
    return _winding(pts, np.ascontiguousarray(v, np.float64), np.ascontiguousarray(f, np.int64))


def _grid(v: np.ndarray, n_min: int, n_max_total: int) -> tuple[np.ndarray, float]:
    lo, hi = v.min(axis=0), v.max(axis=0)
    ext = hi - lo
    if np.any(ext <= 0):
        raise MeshError("inscribed sphere: the surface is flat (zero extent along an axis)")
    g = ext.min() / n_min
    counts = np.maximum(np.ceil(ext / g).astype(int), 2)
    while counts.prod() > n_max_total:
        g *= 1.15
        counts = np.maximum(np.ceil(ext / g).astype(int), 2)
    axes = [lo[i] + (np.arange(counts[i]) + 0.5) * ext[i] / counts[i] for i in range(3)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    spacing = float(np.max(ext / counts))
    return pts, spacing


def inscribed_sphere(
    v: np.ndarray,
    f: np.ndarray,
    n_grid: int = 12,
    max_grid_points: int = 40000,
    n_starts: int = 4,
    rtol: float = 1e-3,
) -> tuple[np.ndarray, float]:
    """Centre (3,) [m] and radius [m] of the largest sphere inside a closed surface.

    Parameters
    ----------
    v, f : (n, 3) vertices [m] and (m, 3) outward triangles of a closed surface
    n_grid : grid points across the smallest bounding-box extent (coarse search)
    max_grid_points : cap on the coarse grid size (spacing is widened to respect it)
    n_starts : well-separated grid maxima refined by Nelder-Mead
    rtol : Nelder-Mead tolerance relative to the radius (measured error < 0.5 % on real
        grains and fragments against a 40-across grid with 25 starts; target 1 %)

    The radius is ``max_{p inside} min_t dist(p, t)`` (see the module docstring).
    """
    from scipy.optimize import minimize
    from scipy.spatial import cKDTree

    v = np.ascontiguousarray(v, np.float64)
    f = np.ascontiguousarray(f, np.int64)
    if f.size == 0:
        raise MeshError("inscribed sphere: the surface has no triangles")
    samples = np.vstack([v, v[f].mean(axis=1)])
    tree = cKDTree(samples)
    pts, g = _grid(v, n_grid, max_grid_points)
    upper, _ = tree.query(pts)
    order = np.argsort(-upper)
    half_diag = 0.5 * np.sqrt(3.0) * g

    best = -np.inf
    cand_p: list[np.ndarray] = []
    cand_d: list[float] = []
    chunk = 128
    for s in range(0, order.size, chunk):
        idx = order[s : s + chunk]
        if upper[idx[0]] < best - half_diag:
            break
        p = pts[idx]
        inside = winding_numbers(p, v, f) > 0.5
        if not inside.any():
            continue
        p = p[inside]
        d = point_triangle_distances(p, v, f)
        cand_p.append(p)
        cand_d.extend(d.tolist())
        best = max(best, float(d.max()))
    if not cand_d:
        raise MeshError(
            "inscribed sphere: no grid point lies inside the surface "
            "(is it closed and outward-oriented?)"
        )
    cp = np.vstack(cand_p)
    cd = np.asarray(cand_d)
    sel = np.argsort(-cd)
    starts: list[np.ndarray] = []
    for i in sel:
        if cd[i] < best - 2.0 * half_diag:
            break
        if all(np.linalg.norm(cp[i] - q) > 2.0 * g for q in starts):
            starts.append(cp[i])
        if len(starts) >= n_starts:
            break

    best_c, best_r = cp[sel[0]], float(cd[sel[0]])
    for x0 in starts:
        # Local search on the triangles that can be nearest within `reach` of x0: for
        # |p − x0| ≤ reach, d(p, t) ≥ d(x0, t) − reach and d(p) ≤ d(x0) + reach, so a
        # triangle with d(x0, t) > d(x0) + 2·reach is never the nearest one there.
        reach = 3.0 * g
        tri = v[f]
        dt = _dist_each(x0, tri)
        sub = tri[dt <= dt.min() + 2.0 * reach]

        def neg_d(x, sub=sub):
            return -float(_dist_each(np.asarray(x, np.float64), sub).min())

        simplex = x0 + np.vstack([np.zeros(3), 0.5 * g * np.eye(3)])
        res = minimize(
            neg_d,
            x0,
            method="Nelder-Mead",
            options={
                "initial_simplex": simplex,
                "xatol": rtol * max(best, g),
                "fatol": rtol * max(best, g),
                "maxiter": 2000,
            },
        )
        x = np.asarray(res.x, np.float64)
        # exact value on every triangle (also covers a search that left the reach)
        r = float(point_triangle_distances(x[None, :], v, f)[0])
        if r > best_r and winding_numbers(x[None, :], v, f)[0] > 0.5:
            best_c, best_r = x, r
    return np.asarray(best_c, np.float64), best_r

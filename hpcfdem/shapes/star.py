"""Star-shapedness of a closed surface about its centroid, by ray casting.

A closed surface is star-shaped about a point c when every ray from c meets it exactly once;
spherical SH r(θ, φ) can only represent such grains exactly. We cast rays from c in
``n_rays`` near-uniform (Fibonacci) directions, intersect each with every triangle
(Möller–Trumbore) and count the *distinct* hit distances along the ray (hits closer than
1e-9 of the surface size are the same crossing, e.g. a ray through a shared edge).

    multi_hit_fraction = (# multi-hit rays) / n_rays

A ray is multi-hit when it has no crossing (c outside) or several crossings whose
re-entrant gap is deeper than ``min_depth`` (default 2 %) of the equivalent radius: the
depth is the distance from the surface of points inside the outside stretch of the ray
(:func:`pocket_depth`). The floor matters: measured on lbs82, the exact SH grains are all
star-shaped, yet with the strict test (``min_depth=0``) 46 % of their marching-cubes
surfaces were not, through 1–11 of 4000 rays grazing sub-voxel bumps where the surface is
almost parallel to the ray; 2 % of the radius is about one CT voxel of the data sets. The
grain is star-shaped when the fraction is ≤ ``tol`` (default 0: no multi-hit ray).

The rays are cast by a numba Möller–Trumbore kernel: trimesh's ray queries need rtree
(or embree), which the project does not pin. The distances of :func:`pocket_depth` are
trimesh's closest points (:mod:`hpcfdem.shapes.geometry`). :func:`is_star_shaped` collects
the gap points of all multi-hit rays in one kernel call and asks one query whether the
surface lies within the floor of each (:func:`hpcfdem.shapes.geometry.within_distance`),
so its verdict equals the ray-by-ray :func:`pocket_depth` test at a fraction of the cost.

Public
------
fibonacci_directions(n) -> (n, 3)
ray_hits(surface, center, directions) -> (counts, spans) per ray
ray_hit_counts(surface, center, directions) -> (n,) distinct crossings per ray
pocket_depth(surface, center, direction) -> depth of the re-entrant gap [m]
pocket_depths(surface, center, directions) -> (k,) the same for many rays, one query
is_star_shaped(surface, n_rays=4000, center="volume", tol=0.0) -> (bool, fraction)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .geometry import point_surface_distance, within_distance
from .surface import Surface, enclosed_volume, equivalent_diameter, volume_centroid

MIN_DEPTH = 0.02  # re-entrant gaps shallower than 2 % of the radius (~1 voxel): mesh noise


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` near-uniform unit vectors (golden-angle spiral), shape (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


@njit(cache=True)
def _hit_time(v, f, i, c, d0, d1, d2):
    """Distance t along the ray c + t·d to triangle i (Möller–Trumbore), or -1 if none."""
    a, b, cc = f[i, 0], f[i, 1], f[i, 2]
    e10 = v[b, 0] - v[a, 0]
    e11 = v[b, 1] - v[a, 1]
    e12 = v[b, 2] - v[a, 2]
    e20 = v[cc, 0] - v[a, 0]
    e21 = v[cc, 1] - v[a, 1]
    e22 = v[cc, 2] - v[a, 2]
    p0 = d1 * e22 - d2 * e21
    p1 = d2 * e20 - d0 * e22
    p2 = d0 * e21 - d1 * e20
    det = e10 * p0 + e11 * p1 + e12 * p2
    if det == 0.0:
        return -1.0
    inv = 1.0 / det
    s0 = c[0] - v[a, 0]
    s1 = c[1] - v[a, 1]
    s2 = c[2] - v[a, 2]
    u = (s0 * p0 + s1 * p1 + s2 * p2) * inv
    if u < 0.0 or u > 1.0:
        return -1.0
    q0 = s1 * e12 - s2 * e11
    q1 = s2 * e10 - s0 * e12
    q2 = s0 * e11 - s1 * e10
    w = (d0 * q0 + d1 * q1 + d2 * q2) * inv
    if w < 0.0 or u + w > 1.0:
        return -1.0
    return (e20 * q0 + e21 * q1 + e22 * q2) * inv


@njit(cache=True)
def _ray_counts(v, f, c, dirs, same_tol):
    nr = dirs.shape[0]
    m = f.shape[0]
    counts = np.zeros(nr, np.int64)
    spans = np.zeros(nr)
    ts = np.empty(m)
    for r in range(nr):
        d0, d1, d2 = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        nh = 0
        for i in range(m):
            t = _hit_time(v, f, i, c, d0, d1, d2)
            if t > 0.0:
                ts[nh] = t
                nh += 1
        if nh == 0:
            continue
        hs = np.sort(ts[:nh])
        distinct = 1
        for k in range(1, nh):
            if hs[k] - hs[k - 1] > same_tol:
                distinct += 1
        counts[r] = distinct
        spans[r] = hs[nh - 1] - hs[0]
    return counts, spans


@njit(cache=True)
def _one_ray_hits(v, f, c, d, same_tol):
    """Sorted distinct crossing distances t > 0 of one ray (Möller–Trumbore)."""
    m = f.shape[0]
    ts = np.empty(m)
    nh = 0
    for i in range(m):
        t = _hit_time(v, f, i, c, d[0], d[1], d[2])
        if t > 0.0:
            ts[nh] = t
            nh += 1
    hs = np.sort(ts[:nh])
    out = np.empty(nh)
    k = 0
    for i in range(nh):
        if k == 0 or hs[i] - out[k - 1] > same_tol:
            out[k] = hs[i]
            k += 1
    return out[:k]


def pocket_depth(surface: Surface, center: np.ndarray, direction: np.ndarray) -> float:
    """Depth [m] of the deepest re-entrant gap along one ray from ``center``.

    With the crossings t1 < t2 < … (center inside), the ray is outside the solid on
    (t1, t2), (t3, t4), …; the depth is the largest distance from the surface of points
    at 1/4, 1/2 and 3/4 of those gaps. A ray grazing a sub-voxel bump has a depth of about
    the bump's height; a ray through a real pocket (a chipped corner) its depth.
    Returns 0 for a ray with one crossing and inf for a ray with none.
    """
    v = np.ascontiguousarray(surface.vertices, np.float64)
    f = np.ascontiguousarray(surface.faces, np.int64)
    c = np.asarray(center, np.float64)
    d = np.asarray(direction, np.float64)
    size = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    t = _one_ray_hits(v, f, c, d, 1e-9 * size)
    if len(t) == 0:
        return float("inf")
    gaps = [c + d * (t[k] + s * (t[k + 1] - t[k]))
            for k in range(0, len(t) - 1, 2) for s in (0.25, 0.5, 0.75)]
    if not gaps:
        return 0.0
    return float(point_surface_distance(np.array(gaps), v, f).max())


@njit(cache=True)
def _gap_points(v, f, c, dirs, same_tol):
    """Points at 1/4, 1/2, 3/4 of every re-entrant gap of each ray, as :func:`pocket_depth`.

    Returns ``(points (k, 3), owner (k,) ray index, n_hits (len(dirs),))``; a ray with the
    crossings t1 < t2 < … has the gaps (t1, t2), (t3, t4), …, so n_hits // 2 of them.
    """
    nr = dirs.shape[0]
    n_hits = np.zeros(nr, np.int64)
    total = 0
    for r in range(nr):
        n_hits[r] = _one_ray_hits(v, f, c, dirs[r], same_tol).shape[0]
        total += 3 * (n_hits[r] // 2)
    pts = np.empty((total, 3))
    owner = np.empty(total, np.int64)
    k = 0
    for r in range(nr):
        if n_hits[r] < 2:
            continue
        d = dirs[r]
        t = _one_ray_hits(v, f, c, d, same_tol)
        for g in range(0, t.shape[0] - 1, 2):
            for s in (0.25, 0.5, 0.75):
                tt = t[g] + s * (t[g + 1] - t[g])  # the same operations as pocket_depth
                pts[k] = c + d * tt
                owner[k] = r
                k += 1
    return pts, owner, n_hits


def _gaps_of(surface: Surface, center, directions):
    """(v, f, gap points, their ray, crossings per ray) of :func:`_gap_points`."""
    v = np.ascontiguousarray(surface.vertices, np.float64)
    f = np.ascontiguousarray(surface.faces, np.int64)
    d = np.ascontiguousarray(np.atleast_2d(directions), np.float64)
    size = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    return (v, f, *_gap_points(v, f, np.asarray(center, np.float64), d, 1e-9 * size))


def pocket_depths(surface: Surface, center: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Depth [m] of the deepest re-entrant gap of each ray (k,) from ``center``.

    Equal to :func:`pocket_depth` for every direction of ``directions`` (k, 3): one kernel
    call casts the rays and places the gap points, one point–surface distance query
    measures them all. 0 for a ray with one crossing, inf for a ray with none.
    """
    v, f, pts, owner, n_hits = _gaps_of(surface, center, directions)
    depth = np.zeros(len(n_hits))
    if len(pts):
        np.maximum.at(depth, owner, point_surface_distance(pts, v, f))
    depth[n_hits == 0] = np.inf
    return depth


def _deep_gaps(surface: Surface, center: np.ndarray, directions: np.ndarray,
               depth: float) -> np.ndarray:
    """``pocket_depths(surface, center, directions) > depth`` (k,) bool, exactly.

    A ray's gap is deeper than ``depth`` when one of its gap points is farther than
    ``depth`` from the surface; :func:`hpcfdem.shapes.geometry.within_distance` answers
    that for all points at once without the full distance of points far outside.
    """
    v, f, pts, owner, n_hits = _gaps_of(surface, center, directions)
    deep = n_hits == 0  # no crossing: depth inf
    if len(pts):
        far = ~within_distance(pts, v, f, depth)
        deep[owner[far]] = True
    return deep


def ray_hits(surface: Surface, center: np.ndarray, directions: np.ndarray):
    """Per ray ``center + t·d`` (t > 0): distinct crossings and the span t_last − t_first [m]."""
    v = np.ascontiguousarray(surface.vertices, np.float64)
    f = np.ascontiguousarray(surface.faces, np.int64)
    size = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    return _ray_counts(v, f, np.asarray(center, np.float64),
                       np.ascontiguousarray(directions, np.float64), 1e-9 * size)  # fmt: skip


def ray_hit_counts(surface: Surface, center: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Number of distinct crossings of each ray ``center + t·d`` (t > 0) with the surface."""
    return ray_hits(surface, center, directions)[0]


def is_star_shaped(
    surface: Surface,
    n_rays: int = 4000,
    center: str | np.ndarray = "volume",
    tol: float = 0.0,
    min_depth: float = MIN_DEPTH,
) -> tuple[bool, float]:
    """Is the closed ``surface`` star-shaped about its centroid?

    ``center``: ``"volume"`` (centroid of the enclosed solid, default), ``"vertices"``
    (mean of the vertices, the SH fitting centre of the source study) or a point (3,) [m].
    A ray is *multi-hit* if it has no crossing, or several crossings with a re-entrant gap
    deeper than ``min_depth`` × the equivalent radius (:func:`pocket_depth`; default 2 %,
    about one CT voxel of the data sets; ``min_depth=0`` is the strict test).
    Returns ``(star, multi_hit_fraction)`` with ``star = fraction <= tol``.
    """
    if isinstance(center, str):
        if center == "volume":
            c = volume_centroid(surface.vertices, surface.faces)
        elif center == "vertices":
            c = surface.vertices.mean(axis=0)
        else:
            raise ValueError(f"center must be 'volume', 'vertices' or a point, not {center!r}")
    else:
        c = np.asarray(center, float)
    dirs = fibonacci_directions(n_rays)
    counts, _ = ray_hits(surface, c, dirs)
    r_eq = 0.5 * equivalent_diameter(enclosed_volume(surface.vertices, surface.faces))
    multi = counts != 1
    if min_depth > 0:
        several = np.nonzero(counts > 1)[0]
        multi[several] = _deep_gaps(surface, c, dirs[several], min_depth * r_eq)
    frac = float(np.count_nonzero(multi)) / n_rays
    return frac <= tol, frac

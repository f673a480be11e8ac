"""Point–surface distance and the two-sided (symmetric, Hausdorff) error of a surface pair.

The closest point on a triangle is trimesh's (``trimesh.triangles.closest_point``,
Ericson, *Real-Time Collision Detection*, 5.1.5, vectorised over point–triangle pairs).
trimesh's own mesh query (``trimesh.proximity.closest_point``) needs the optional rtree
package, which the project does not pin; the broad phase here is a scipy ``cKDTree`` of
triangle centroids instead: the k nearest centroids give an upper bound d on each point's
distance, and every triangle whose centroid lies within d + (largest centroid-to-vertex
distance) is then checked exactly, so the result is the exact minimum over all triangles.

Public
------
point_surface_distance(points, vertices, faces)   (n,) unsigned distances [unit of input]
within_distance(points, vertices, faces, d)       (n,) bool: is the surface within d?
two_sided_errors(original, recon)                 one-sided and two-sided errors / d_eq
"""

from __future__ import annotations

import numpy as np

_CHUNK = 200_000  # point–triangle pairs per trimesh call (bounds the temporary arrays)


def _pair_distances(points: np.ndarray, tri: np.ndarray, p_idx: np.ndarray,
                    t_idx: np.ndarray) -> np.ndarray:
    """Distance of each pair (points[p_idx[k]], triangle tri[t_idx[k]]) (k,)."""
    from trimesh.triangles import closest_point

    out = np.empty(len(p_idx))
    for s in range(0, len(p_idx), _CHUNK):
        sl = slice(s, s + _CHUNK)
        p = points[p_idx[sl]]
        q = closest_point(tri[t_idx[sl]], p)
        out[sl] = np.linalg.norm(p - q, axis=1)
    return out


def point_surface_distance(points: np.ndarray, vertices: np.ndarray,
                           faces: np.ndarray) -> np.ndarray:
    """Exact unsigned distance (n,) from each point (n, 3) to a triangle mesh.

    ``vertices`` (v, 3) and ``faces`` (m, 3) int; any length unit (the result is in it).
    The mesh need not be closed or valid: this is the distance to the union of triangles.
    """
    from scipy.spatial import cKDTree

    pts = np.ascontiguousarray(np.atleast_2d(points), np.float64)
    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    tri = v[f]
    cen = tri.mean(axis=1)
    rmax = float(np.linalg.norm(tri - cen[:, None, :], axis=2).max())
    tree = cKDTree(cen)
    n = len(pts)
    k = min(8, len(f))
    _, near = tree.query(pts, k=k)
    near = np.asarray(near, np.int64).reshape(n, k)
    upper = _pair_distances(pts, tri, np.repeat(np.arange(n), k), near.ravel())
    upper = upper.reshape(n, k).min(axis=1)
    # every triangle within `upper` of a point has its centroid within upper + rmax
    cand = tree.query_ball_point(pts, upper + rmax + 1e-12 * (1.0 + np.abs(pts).max()))
    lens = np.fromiter((len(c) for c in cand), dtype=np.int64, count=n)
    t_idx = np.fromiter((t for c in cand for t in c), dtype=np.int64, count=int(lens.sum()))
    p_idx = np.repeat(np.arange(n), lens)
    d = _pair_distances(pts, tri, p_idx, t_idx)
    start = np.zeros(n, np.int64)
    np.cumsum(lens[:-1], out=start[1:])
    # lens >= 1 for every point: the k nearest triangles are always candidates again
    return np.minimum.reduceat(d, start)


def within_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                    d: float) -> np.ndarray:  # fmt: skip
    """Whether each point (n, 3) lies within ``d`` of the triangle mesh: (n,) bool.

    The same as ``point_surface_distance(points, vertices, faces) <= d``, with only the
    triangles that can be that close checked: a triangle within d of p has its centroid
    within d + (largest centroid-to-vertex distance) of p, and those are all tested
    exactly. Cheap for points far from the surface, where the full distance query has to
    search a wide ball.
    """
    from scipy.spatial import cKDTree

    pts = np.ascontiguousarray(np.atleast_2d(points), np.float64)
    v = np.ascontiguousarray(vertices, np.float64)
    tri = v[np.ascontiguousarray(faces, np.int64)]
    cen = tri.mean(axis=1)
    rmax = float(np.linalg.norm(tri - cen[:, None, :], axis=2).max())
    cand = cKDTree(cen).query_ball_point(pts, d + rmax + 1e-12 * (1.0 + np.abs(pts).max()))
    n = len(pts)
    lens = np.fromiter((len(c) for c in cand), dtype=np.int64, count=n)
    out = np.zeros(n, bool)
    if lens.sum() == 0:
        return out
    t_idx = np.fromiter((t for c in cand for t in c), dtype=np.int64, count=int(lens.sum()))
    p_idx = np.repeat(np.arange(n), lens)
    near = _pair_distances(pts, tri, p_idx, t_idx) <= d
    np.logical_or.at(out, p_idx[near], True)
    return out


def two_sided_errors(original, recon) -> dict:
    """One- and two-sided distances between two surfaces, divided by the original's d_eq.

    ``original`` and ``recon`` are :class:`~hpcfdem.shapes.surface.Surface` [m]. With
    d_io = distance of each original vertex to the reconstructed surface and d_oi = of
    each reconstructed vertex to the original surface:

    - rms_dist, max_dist: rms and max of d_io (the one-sided figures, as before)
    - rms_dist_out_in, max_dist_out_in: rms and max of d_oi
    - mean_dist_sym: (mean d_io + mean d_oi) / 2, the symmetric mean distance
    - hausdorff_dist: max(max d_io, max d_oi), the (vertex-sampled) Hausdorff distance

    The one-sided d_io cannot see a spike of the reconstruction that no original vertex is
    near; d_oi sees it at the spike's vertices. Also returns d_eq_m [m].
    """
    from .surface import enclosed_volume, equivalent_diameter

    deq = equivalent_diameter(enclosed_volume(original.vertices, original.faces))
    d_io = point_surface_distance(original.vertices, recon.vertices, recon.faces)
    d_oi = point_surface_distance(recon.vertices, original.vertices, original.faces)
    return {
        "rms_dist": float(np.sqrt(np.mean(d_io**2)) / deq),
        "max_dist": float(d_io.max() / deq),
        "rms_dist_out_in": float(np.sqrt(np.mean(d_oi**2)) / deq),
        "max_dist_out_in": float(d_oi.max() / deq),
        "mean_dist_sym": float(0.5 * (d_io.mean() + d_oi.mean()) / deq),
        "hausdorff_dist": float(max(d_io.max(), d_oi.max()) / deq),
        "d_eq_m": deq,
    }

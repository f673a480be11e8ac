"""Rays from one centre through a closed triangle mesh: every crossing, the outermost one.

A spherical-SH fit samples r(u) along rays c + t·u, t > 0, in many directions u from one
centre c. Every ray meets a closed surface around c at least once; a non-star surface
more than once (an odd number of crossings: out, in, out, ...). The outermost crossing
t_max(u) is the radial envelope of the solid, a single-valued r(u) for any shape.

Broad phase: a ray from c can only hit a triangle whose directions from c it passes
between, i.e. inside the cone spanned by the unit vectors e_i = (p_i − c)/|p_i − c| of its
corners. That cone lies inside the spherical cap around ê = Σ e_i / |Σ e_i| of angular
radius α = max_i ∠(ê, e_i) whenever α < 90° (a cap narrower than a hemisphere is convex,
so it contains the spherical triangle of its three corners); a cKDTree of the ray
directions returns the rays within each cap (chord 2 sin(α/2)). Triangles seen under
α ≥ 90° (c next to the surface) are paired with every ray. Narrow phase: trimesh's
ray–plane intersection (``trimesh.intersections.planes_lines``) and barycentric
containment (``trimesh.triangles.points_to_barycentric``), the two steps of
``trimesh.ray.ray_triangle.ray_triangle_id``, on the candidate pairs. (trimesh's own
ray queries need rtree or embree for their broad phase; neither is installed, and an
axis-aligned box of a ray from the centre overlaps a large share of the triangles, so
the cap test is the narrower one for this geometry.)

Crossings closer than ``1e-9`` of the surface size along one ray are one crossing (a ray
through a shared edge or vertex hits both triangles).

Public
------
radial_crossings(vertices, faces, centre, directions)   outermost t (n,) and crossings (n,)
radial_locate(vertices, faces, centre, directions)      face and barycentrics of the outermost
"""

from __future__ import annotations

import numpy as np

_PAIR_CHUNK = 500_000  # candidate pairs per narrow-phase call (bounds the temporaries)
_EDGE_TOL = 1e-9  # barycentric slack: a ray through an edge hits both neighbours


def _candidate_pairs(tri: np.ndarray, centre: np.ndarray, dirs: np.ndarray):
    """(ray index, triangle index) pairs whose ray may cross the triangle (see docstring)."""
    from scipy.spatial import cKDTree

    e = tri - centre
    e /= np.maximum(np.linalg.norm(e, axis=2, keepdims=True), 1e-300)
    m = e.sum(axis=1)
    m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
    cos_a = np.einsum("tkj,tj->tk", e, m).min(axis=1)
    narrow = cos_a > 1e-6  # cap radius below 90 degrees
    chord = np.sqrt(np.maximum(2.0 - 2.0 * cos_a, 0.0)) * (1.0 + 1e-9) + 1e-12
    tree = cKDTree(dirs)
    t_narrow = np.nonzero(narrow)[0]
    lists = tree.query_ball_point(m[t_narrow], chord[t_narrow])
    lens = np.fromiter((len(x) for x in lists), np.int64, len(lists))
    rays = np.fromiter((i for x in lists for i in x), np.int64, int(lens.sum()))
    tris = np.repeat(t_narrow, lens)
    wide = np.nonzero(~narrow)[0]
    if wide.size:
        n = len(dirs)
        rays = np.concatenate([rays, np.tile(np.arange(n), wide.size)])
        tris = np.concatenate([tris, np.repeat(wide, n)])
    return rays, tris


def _pair_hits(tri, normals, centre, dirs, rays, tris):
    """Crossings at t > 0 of the candidate pairs: t (h,), ray (h,), triangle (h,) and
    barycentric coordinates (h, 3) of the crossing point."""
    from trimesh.intersections import planes_lines
    from trimesh.triangles import points_to_barycentric

    out = []
    for s in range(0, len(rays), _PAIR_CHUNK):
        r, t = rays[s:s + _PAIR_CHUNK], tris[s:s + _PAIR_CHUNK]
        loc, valid, dist = planes_lines(tri[t, 0], normals[t], np.broadcast_to(centre, (len(r), 3)),
                                        dirs[r], return_distance=True)  # fmt: skip
        r, t = r[valid], t[valid]
        bary = points_to_barycentric(tri[t], loc)
        inside = np.all(bary > -_EDGE_TOL, axis=1) & np.all(bary < 1.0 + _EDGE_TOL, axis=1)
        ahead = inside & (dist > 0.0)
        out.append((dist[ahead], r[ahead], t[ahead], bary[ahead]))
    return tuple(np.concatenate([o[k] for o in out]) for k in range(4))


def _hits(vertices, faces, centre, directions):
    """All crossings of the rays, sorted by (ray, t): t, ray, face index, barycentrics."""
    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    c = np.asarray(centre, np.float64).reshape(3)
    d = np.ascontiguousarray(directions, np.float64)
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(nrm, axis=1)
    keep = np.nonzero(ln > 0.0)[0]  # a zero-area triangle has no plane, covers no direction
    tri, nrm = tri[keep], nrm[keep] / ln[keep, None]
    rays, tris = _candidate_pairs(tri, c, d)
    t, r, k, bary = _pair_hits(tri, nrm, c, d, rays, tris)
    order = np.lexsort((t, r))
    return t[order], r[order], keep[k[order]], bary[order]


def radial_crossings(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray,
                     directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Outermost crossing and number of distinct crossings of each ray centre + t·u, t > 0.

    Parameters
    ----------
    vertices : (v, 3) [m]; faces : (m, 3) int, a closed triangle mesh (any orientation)
    centre : (3,) [m], the common origin of the rays
    directions : (n, 3) unit vectors u

    Returns
    -------
    t_max : (n,) [m] distance to the outermost crossing (0 where the ray misses: the
        centre is outside the solid in that direction)
    crossings : (n,) int, distinct crossings (1 on a star-shaped surface about the centre)
    """
    t, r, _, _ = _hits(vertices, faces, centre, directions)
    n = len(directions)
    t_max = np.zeros(n)
    crossings = np.zeros(n, np.int64)
    if t.size == 0:
        return t_max, crossings
    same_tol = 1e-9 * float(np.linalg.norm(np.ptp(np.asarray(vertices), axis=0)))
    new = np.ones(t.size, bool)
    new[1:] = (r[1:] != r[:-1]) | (np.diff(t) > same_tol)
    np.add.at(crossings, r[new], 1)
    np.maximum.at(t_max, r, t)
    return t_max, crossings


def radial_locate(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray,
                  directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Where each ray centre + t·u, t > 0, leaves the mesh for the last time.

    Parameters as :func:`radial_crossings`. Returns ``face`` (n,) int, the index of the
    triangle of the outermost crossing (−1 where the ray misses), and ``bary`` (n, 3),
    the crossing's barycentric coordinates in that triangle (corners in the order of
    ``faces``), so that the crossing point is Σ_j bary[:, j] · vertices[faces[face, j]].
    """
    t, r, k, bary = _hits(vertices, faces, centre, directions)
    n = len(directions)
    face = np.full(n, -1, np.int64)
    out = np.zeros((n, 3))
    if t.size:
        last = np.ones(t.size, bool)
        last[:-1] = r[1:] != r[:-1]  # sorted by (ray, t): the last entry of each ray
        face[r[last]] = k[last]
        out[r[last]] = bary[last]
    return face, out

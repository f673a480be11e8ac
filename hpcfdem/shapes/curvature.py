"""Discrete curvatures of a triangle mesh (Meyer, Desbrun, Schröder & Barr 2003).

Public
------
mixed_areas(v, f)                 (n,) Voronoi/mixed area A_mixed of each vertex [m²]
vertex_normals(v, f)              (n, 3) unit outward normals (area-weighted face normals)
angle_deficits(v, f)              (n,) 2π − Σ corner angles [rad] (trimesh's vertex_defects)
curvatures(v, f)                  dict of (n,) arrays: mean H, gauss K, k1 ≥ k2 [1/m], area
smooth_vertex_field(x, v, f, A)   one-ring, area-weighted average of a vertex field

Equations (Meyer et al. 2003, "Discrete differential-geometry operators for triangulated
2-manifolds", Visualization and Mathematics III, pp. 35-57):

    K_vec(x_i) = 1/(2 A_mixed) Σ_j (cot α_ij + cot β_ij)(x_j − x_i)      (= −2 H n)
    H_i        = −½ K_vec(x_i)·n_i        (positive on a convex surface, 1/r on a sphere)
    K_i        = (2π − Σ_faces θ_i) / A_mixed                          (angle deficit)
    k1,2       = H ± sqrt(max(H² − K, 0))

A_mixed is the Voronoi area of the vertex in its non-obtuse triangles, and area/2 (obtuse
at the vertex) or area/4 (obtuse elsewhere) otherwise (their Fig. 4 algorithm).
Vectorised numpy over faces; no loops over vertices.

The angle deficit 2π − Σθ is trimesh's (``Trimesh.vertex_defects``, the same sum).
The mean curvature stays the cotangent formula above: trimesh's only mean curvature,
``trimesh.curvature.discrete_mean_curvature_measure``, is another estimator (dihedral
angles integrated over a ball of a chosen radius, Cohen-Steiner & Morvan 2003), so it
would change every roundness (its values correlate with H at 0.15 on frag46 surfaces),
it needs rtree, which the project does not pin, and it ran 7.9x slower than the formula
above (``python -m hpcfdem.bench.geometry``).
"""

from __future__ import annotations

import numpy as np


def _face_geometry(v: np.ndarray, f: np.ndarray):
    p = v[f]  # (m, 3, 3)
    # edge opposite corner c: from corner c+1 to corner c+2
    e = np.stack([p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]], axis=1)
    cr = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    # cot of the angle at corner c: dot(u, w)/|u×w| with u, w the two edges leaving c
    cots = np.empty((f.shape[0], 3))
    angles = np.empty((f.shape[0], 3))
    for c in range(3):
        u = p[:, (c + 1) % 3] - p[:, c]
        w = p[:, (c + 2) % 3] - p[:, c]
        dot = np.einsum("ij,ij->i", u, w)
        crs = np.linalg.norm(np.cross(u, w), axis=1)
        crs = np.where(crs > 0, crs, np.finfo(float).tiny)
        cots[:, c] = dot / crs
        angles[:, c] = np.arctan2(crs, dot)
    return p, e, cr, area, cots, angles


def mixed_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """A_mixed (n,) [m²] of every vertex (Meyer et al. 2003, Fig. 4); Σ A_mixed = total area."""
    return _mixed(v, f, *_face_geometry(v, f)[1:])


def _mixed(v, f, e, cr, area, cots, angles):
    n = v.shape[0]
    sq = np.einsum("ijk,ijk->ij", e, e)  # squared length of the edge opposite each corner
    obtuse = angles > 0.5 * np.pi
    any_obt = obtuse.any(axis=1)
    amix = np.zeros(n)
    for c in range(3):
        # Voronoi region of corner c: (|edge to c+1|² cot(c+2) + |edge to c+2|² cot(c+1)) / 8
        q, r = (c + 1) % 3, (c + 2) % 3
        vor = (sq[:, r] * cots[:, r] + sq[:, q] * cots[:, q]) / 8.0
        val = np.where(any_obt, np.where(obtuse[:, c], area / 2.0, area / 4.0), vor)
        np.add.at(amix, f[:, c], val)
    return amix


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unit vertex normals (n, 3): the sum of adjacent (area-weighted) outward face normals."""
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    nv = np.zeros_like(v)
    for c in range(3):
        np.add.at(nv, f[:, c], cr)
    ln = np.linalg.norm(nv, axis=1, keepdims=True)
    return nv / np.where(ln > 0, ln, 1.0)


def angle_deficits(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """2π − Σ θ (n,) [rad]: the angle deficit of every vertex over its triangles' corners.

    ``v`` (n, 3), ``f`` (m, 3); trimesh's ``vertex_defects`` (2π for a vertex no face uses).
    """
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(v, np.float64), np.asarray(f, np.int64), process=False,
                           validate=False)  # fmt: skip
    return np.asarray(mesh.vertex_defects, np.float64)


def curvatures(v: np.ndarray, f: np.ndarray) -> dict[str, np.ndarray]:
    """Mean, Gaussian and principal curvatures at every vertex (Meyer et al. 2003).

    Parameters
    ----------
    v : (n, 3) vertices [m];  f : (m, 3) outward-oriented triangles

    Returns
    -------
    dict with ``mean`` H (n,) [1/m] (positive where convex), ``gauss`` K (n,) [1/m²],
    ``k1`` ≥ ``k2`` (n,) principal curvatures [1/m], ``area`` A_mixed (n,) [m²],
    ``normal`` (n, 3) unit outward vertex normals.
    """
    v = np.asarray(v, np.float64)
    f = np.asarray(f, np.int64)
    n = v.shape[0]
    p, e, cr, area, cots, angles = _face_geometry(v, f)
    amix = _mixed(v, f, e, cr, area, cots, angles)
    lap = np.zeros((n, 3))
    for c in range(3):
        i, j, k = f[:, c], f[:, (c + 1) % 3], f[:, (c + 2) % 3]
        w = cots[:, c][:, None]  # the angle at c is opposite the edge (j, k)
        np.add.at(lap, j, w * (v[k] - v[j]))
        np.add.at(lap, k, w * (v[j] - v[k]))
        del i
    asafe = np.where(amix > 0, amix, np.finfo(float).tiny)
    kvec = lap / (2.0 * asafe[:, None])
    nrm = vertex_normals(v, f)
    mean = -0.5 * np.einsum("ij,ij->i", kvec, nrm)
    gauss = angle_deficits(v, f) / asafe
    disc = np.sqrt(np.maximum(mean * mean - gauss, 0.0))
    return {
        "mean": mean,
        "gauss": gauss,
        "k1": mean + disc,
        "k2": mean - disc,
        "area": amix,
        "normal": nrm,
    }


def smooth_vertex_field(
    x: np.ndarray, v: np.ndarray, f: np.ndarray, weights: np.ndarray, passes: int = 1
) -> np.ndarray:
    """``passes`` rounds of one-ring averaging of a vertex field x (n,), weighted by ``weights``.

    x_i ← (w_i x_i + Σ_{j ∈ ring(i)} w_j x_j) / (w_i + Σ w_j); used to damp the
    voxel-staircase noise of discrete curvature on marching-cubes meshes.
    """
    from scipy.sparse import coo_matrix

    n = v.shape[0]
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    adj = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n)).tocsr()
    adj.data[:] = 1.0  # duplicates (each edge is seen from two faces) count once
    out = np.asarray(x, np.float64).copy()
    w = np.asarray(weights, np.float64)
    for _ in range(passes):
        out = (w * out + adj @ (w * out)) / (w + adj @ w)
    return out

"""Shape indices of a closed surface mesh: form, sphericity, convexity, roundness.

Public
------
INDEX_KEYS                         the keys of :func:`shape_indices`, in print order
inertia_tensor(v, f)               (3, 3) second-moment tensor of the solid about its centroid
principal_dimensions(v, f)         (L, I, S) [m] and the (3, 3) principal axes
sphericity(volume, area)           Wadell's true sphericity π^(1/3)(6V)^(2/3)/A
convex_hull_volume(v)              volume of the convex hull [m³] (scipy ConvexHull)
shape_indices(surface, ...)        dict with every index (keys below)
ROUNDNESS_FACES, ROUNDNESS_LEVEL   1280 triangles (level 3): where roundness is compared

Definitions (sources in docs/shape_indices.md)
- Volume V and area A: exact for the triangulation (divergence theorem).
- d_eq = (6V/π)^(1/3).
- L ≥ I ≥ S: extents of the surface along the three principal axes of inertia of the
  *solid* (uniform density), as in Zhao & Wang (2016) and Zhou et al. (2018). We use
  inertia axes rather than a minimum bounding box because they are unique, smooth in the
  geometry (no jumps of the box orientation between nmax levels) and cheap.
- elongation EI = I/L, flatness FI = S/I (Zhao & Wang 2016).
- aspect ratio Ar = (EI + FI)/2 = (I/L + S/I)/2: the form index used in the CityU
  group's SH papers (see docs/shape_indices.md for the caveat on this attribution).
- sphericity (Wadell 1935) Ψ = π^(1/3)(6V)^(2/3)/A (1 for a sphere, 0.806 for a cube).
- convexity Cx = V / V_hull (Zhou & Wang 2017 "convexity").
- roundness: :mod:`hpcfdem.shapes.roundness` (corners' mean radius of curvature over the
  largest inscribed radius, from :mod:`hpcfdem.shapes.inscribed`). It depends on the mesh
  resolution (coarse meshes under-resolve the sharpest corners), so wherever two
  roundness values are compared they come from surfaces of :data:`ROUNDNESS_FACES`
  triangles, as in the source study: ``shape_indices(s, roundness_surface=s1280)``
  computes roundness and the inscribed radius on the 1280-triangle version of the grain
  (:func:`hpcfdem.shapes.reconstruct.resample_on_geodesic` for an original, the SH model
  on a level-3 geodesic sphere for a reconstruction) and the other indices on ``s``.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from .surface import (
    Surface,
    enclosed_volume,
    equivalent_diameter,
    surface_area,
    volume_centroid,
)

ROUNDNESS_FACES = 1280  # triangles of every surface whose roundness is compared (the study's)
ROUNDNESS_LEVEL = 3  # the geodesic level with ROUNDNESS_FACES = 20·4^3 triangles

INDEX_KEYS = (
    "volume_m3",
    "area_m2",
    "d_eq_m",
    "L",
    "I",
    "S",
    "elongation",
    "flatness",
    "aspect_ratio",
    "sphericity",
    "convexity",
    "roundness",
    "inscribed_radius_m",
)


def inertia_tensor(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Second moment M = ∫ (x−c)(x−c)ᵀ dV (3, 3) [m⁵], centroid c (3,) [m], volume [m³].

    Exact for the polyhedron: signed tetrahedra (c, a, b, c') with
    ∫_tet x xᵀ dV = V_t/20 (Σ_i x_i x_iᵀ + (Σ_i x_i)(Σ_i x_i)ᵀ) over the 4 corners.
    The inertia tensor is tr(M)·1 − M; both share their eigenvectors.
    """
    c = volume_centroid(v, f)
    p = v[f] - c  # (m, 3, 3); the fourth corner is the centroid (origin)
    vol_t = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0
    s = p.sum(axis=1)
    outer = np.einsum("tki,tkj->tij", p, p) + np.einsum("ti,tj->tij", s, s)
    m = np.einsum("t,tij->ij", vol_t, outer) / 20.0
    return m, c, float(vol_t.sum())


def principal_dimensions(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(L, I, S) [m], L ≥ I ≥ S, and the axes (3, 3) (row k = direction of dimension k).

    Each dimension is the extent (max − min of the vertex projections) along one principal
    axis of inertia of the solid; the three extents are sorted in decreasing order.
    """
    m, _, vol = inertia_tensor(v, f)
    if not vol > 0:
        raise MeshError(f"principal dimensions: enclosed volume {vol:g} m³ is not positive")
    _, vec = np.linalg.eigh(m)
    proj = v @ vec
    ext = proj.max(axis=0) - proj.min(axis=0)
    order = np.argsort(-ext)
    return ext[order], vec[:, order].T


def sphericity(volume: float, area: float) -> float:
    """Wadell's true sphericity Ψ = π^(1/3) (6V)^(2/3) / A (dimensionless)."""
    return float(np.pi ** (1.0 / 3.0) * (6.0 * volume) ** (2.0 / 3.0) / area)


def convex_hull_volume(v: np.ndarray) -> float:
    """Volume [m³] of the convex hull of the vertices (scipy.spatial.ConvexHull, Qhull)."""
    from scipy.spatial import ConvexHull

    return float(ConvexHull(np.asarray(v, np.float64)).volume)


def shape_indices(
    surface: Surface,
    roundness_params=None,
    with_roundness: bool = True,
    roundness_surface: Surface | None = None,
) -> dict[str, float]:
    """Every shape index of a closed outward-oriented surface.

    Parameters
    ----------
    surface : :class:`~hpcfdem.shapes.surface.Surface` (vertices in metres)
    roundness_params : :class:`~hpcfdem.shapes.roundness.RoundnessParams` or None (defaults)
    with_roundness : False skips the inscribed sphere and roundness (NaN in the result)
    roundness_surface : the same grain at the resolution roundness is compared at
        (:data:`ROUNDNESS_FACES` triangles); roundness and inscribed_radius_m are computed
        on it. None: on ``surface`` itself.

    Returns
    -------
    dict with the keys of :data:`INDEX_KEYS`: volume_m3, area_m2, d_eq_m, L, I, S [m],
    elongation, flatness, aspect_ratio, sphericity, convexity, roundness (dimensionless)
    and inscribed_radius_m [m].
    """
    v, f = surface.vertices, surface.faces
    if v.size == 0 or f.size == 0:
        raise MeshError(f"{surface.name}: empty surface ({surface.source})")
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{surface.name}: non-finite vertex coordinates ({surface.source})")
    vol = enclosed_volume(v, f)
    if not vol > 0:
        raise MeshError(
            f"{surface.name}: enclosed volume {vol:g} m³ is not positive; the surface must be "
            f"closed and outward-oriented ({surface.source})"
        )
    area = surface_area(v, f)
    (dl, di, ds), _ = principal_dimensions(v, f)
    out = {
        "volume_m3": vol,
        "area_m2": area,
        "d_eq_m": equivalent_diameter(vol),
        "L": float(dl),
        "I": float(di),
        "S": float(ds),
        "elongation": float(di / dl),
        "flatness": float(ds / di),
        "aspect_ratio": float(0.5 * (di / dl + ds / di)),
        "sphericity": sphericity(vol, area),
        "convexity": vol / convex_hull_volume(v),
        "roundness": float("nan"),
        "inscribed_radius_m": float("nan"),
    }
    if with_roundness:
        from .inscribed import inscribed_sphere
        from .roundness import roundness

        rs = surface if roundness_surface is None else roundness_surface
        _, r_ins = inscribed_sphere(rs.vertices, rs.faces)
        out["inscribed_radius_m"] = r_ins
        out["roundness"] = roundness(rs.vertices, rs.faces, r_ins, roundness_params)[0]
    return out

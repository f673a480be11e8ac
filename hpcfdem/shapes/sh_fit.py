"""Least-squares SH fits of a closed surface: spherical r(θ, φ) and Cartesian x, y, z(θ, φ).

Spherical SH: centre c = mean of the vertices (the source study's choice) or the volume
centroid; the (nmax+1)² real coefficients minimise Σ_i (r_i − Σ_k c_k R_k(u_i))² over
sample directions u_i with radii r_i. Two samplings:

- ``sampling="rays"`` (default): u_i the :data:`N_RAYS` Fibonacci directions
  (:func:`hpcfdem.shapes.star.fibonacci_directions`), r_i the distance from c to the
  *outermost* crossing of the ray c + t·u_i with the surface
  (:func:`hpcfdem.shapes.raycast.radial_crossings`). The directions cover the sphere
  uniformly whatever the grain's shape: their largest gap (the angular radius of the
  largest empty cap, :func:`direction_gap_deg`) is 2.47°, against a half-wavelength of
  180°/15 = 12° at nmax 15, and the basis matrix has the condition number 1.004 at nmax 15
  (1.0 to 1.01 for nmax ≤ 20), so the least-squares problem is well posed and needs no
  regularisation. The matrix is the same for every grain: its pseudo-inverse is computed
  once per nmax. On a non-star surface the outermost crossing is the radial envelope of
  the solid (pockets are filled); ``multi_hit_fraction`` reports the share of rays with
  more than one crossing. A ray that misses the surface (the centre lies outside the solid,
  e.g. a banana's vertex mean) samples r = 0, the radial extent of the solid in that
  direction; the fit warns and its surface is then invalid (r ≤ 0), which the output
  validation reports.
- ``sampling="vertices"``: u_i, r_i of the surface's vertices, as in the source study.
  The vertex directions crowd towards the long axis of an elongated grain and leave gaps
  near its equator (largest gap 10–22° on the data sets); at nmax 15 the system is then
  ill-conditioned (condition numbers up to 594 on lbs82, 8267 on frag46) and the fit
  oscillates through the gaps, down to r < 0.
  Kept to reproduce the study; a condition number above :data:`COND_WARN` warns
  (:class:`IllConditionedFitWarning`).

Cartesian SH: with a bijective parameterisation u_i ∈ S² of the vertices
(:mod:`hpcfdem.shapes.parameterise`), three fits x, y, z(u) share one basis matrix,
3 (nmax+1)² coefficients in all. Its condition number at nmax 15 is 5–40 on the valid
outputs of the data sets (median 7–8), but 50–524 on 5 of the 6 frag46 outputs that
self-intersect (the sixth: 10), where the map crowds the vertex images and leaves gaps.
Filling the gaps (the vertex rows plus 4000 uniform rows x(u_j) read off the map, an
equal-weight data-driven Tikhonov term) removes those 5 crossings but raises the
sphericity error of valid fragments about threefold; it is documented in
docs/shape_indices.md and not applied.

Both report the 2-norm condition number of the basis matrix (ratio of extreme singular
values) and the residuals at the samples. A surface that is not star-shaped about the
centre gets a :class:`StarShapeWarning` and the fit carries on: the resulting bumps and
protrusions are what the convergence study measures.

Public
------
fit_spherical(surface, nmax, centre='mean', sampling='rays')   SHModel (spherical)
fit_cartesian(surface, nmax, sphere_points)      SHModel (Cartesian) with stats
radial_visibility(vertices, faces, centre)       area facing away from centre (star test)
fit_centre(surface, centre)                      the centre a spherical fit uses
direction_gap_deg(directions)                    largest empty cap of a direction set [°]
N_RAYS, COND_WARN                                ray count; condition-number warning level
StarShapeWarning, IllConditionedFitWarning       warning categories
"""

from __future__ import annotations

import time
import warnings
from functools import lru_cache

import numpy as np

from ..errors import FitError
from . import sh_basis as sb
from .sh_model import SHModel
from .surface import Surface, face_normals, volume_centroid


class StarShapeWarning(UserWarning):
    """The surface is not star-shaped about the spherical-SH centre (rays hit it > once)."""


class IllConditionedFitWarning(UserWarning):
    """The least-squares system of an SH fit has a condition number above COND_WARN."""


N_RAYS = 4000  # Fibonacci ray directions of a spherical fit: largest gap 2.47 degrees
COND_WARN = 100.0  # condition number above which a fit warns (rays: 1.004 at nmax 15)
SAMPLINGS = ("rays", "vertices")


def fit_centre(surface: Surface, centre="mean") -> np.ndarray:
    """The centre (3,) [m]: 'mean' of the vertices, 'volume' centroid, or given coordinates."""
    if isinstance(centre, str):
        if centre == "mean":
            return surface.vertices.mean(axis=0)
        if centre == "volume":
            return volume_centroid(surface.vertices, surface.faces)
        raise FitError(f"centre must be 'mean', 'volume' or 3 coordinates, got {centre!r}")
    c = np.asarray(centre, dtype=np.float64).reshape(-1)
    if c.shape != (3,):
        raise FitError(f"centre must have 3 coordinates, got {c.shape}")
    return c


STAR_TOLERANCE = 0.005  # back-facing area fraction still counted as star-shaped (CT noise)


def radial_visibility(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray,
                      tolerance: float = STAR_TOLERANCE) -> dict:
    """How much of the surface faces away from ``centre`` (a star-shapedness test).

    A closed outward surface is strictly star-shaped about c (every ray from c meets it
    once) iff every face is seen from its front from c: n_f · (a_f − c) > 0. Marching-cubes
    surfaces have sub-voxel wiggles that face away, so ``star_shaped`` allows a back-facing
    area fraction up to ``tolerance`` (default 0.5 %). Measured about the vertex mean: the
    82 lbs82 grains reach at most 0.43 % (all star-shaped by the ray test of
    :mod:`hpcfdem.shapes.star`). Returns ``star_shaped``, ``strictly_star_shaped``,
    ``back_facing_faces`` and ``back_facing_area_fraction``.
    """
    n = face_normals(vertices, faces)
    s = np.einsum("ij,ij->i", n, vertices[faces[:, 0]] - centre)
    area = 0.5 * np.linalg.norm(n, axis=1)
    back = s <= 0.0
    frac = float(area[back].sum() / area.sum())
    return {
        "star_shaped": bool(frac <= tolerance),
        "strictly_star_shaped": bool(not back.any()),
        "back_facing_faces": int(back.sum()),
        "back_facing_area_fraction": frac,
    }


def _lstsq(b: np.ndarray, y: np.ndarray):
    """Least squares via SVD (LAPACK gelsd): solution, condition number, rank."""
    sol, _, rank, s = np.linalg.lstsq(b, y, rcond=None)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    return sol, cond, int(rank)


def _check_counts(surface: Surface, nmax: int, what: str) -> int:
    ncoef = sb.n_coeffs(nmax)
    if surface.n_vertices <= ncoef:
        raise FitError(
            f"{what} SH fit of {surface.name!r}: {surface.n_vertices} vertices but "
            f"(nmax+1)^2 = {ncoef} unknowns for nmax={nmax}; need more vertices or lower nmax"
        )
    return ncoef


def direction_gap_deg(directions: np.ndarray) -> float:
    """Largest gap [°] of a set of unit vectors (n, 3) on the sphere.

    The angular radius of the largest cap that contains no direction: the largest angular
    circumradius of the facets of their convex hull (the spherical Delaunay triangles;
    each facet's circumcentre on the sphere is its outward unit normal n, its radius
    arccos(n · p) for any of its corners p). 180° when the directions do not surround the
    origin (all of them in one hemisphere).
    """
    from scipy.spatial import ConvexHull

    u = np.asarray(directions, np.float64)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    hull = ConvexHull(u)
    if (hull.equations[:, 3] >= 0.0).any():  # origin on or outside the hull
        return 180.0
    cosr = np.einsum("ij,ij->i", hull.equations[:, :3], u[hull.simplices[:, 0]])
    return float(np.degrees(np.arccos(np.clip(cosr.min(), -1.0, 1.0))))


@lru_cache(maxsize=32)
def _ray_system(nmax: int, n_rays: int):
    """Directions (n_rays, 3), pseudo-inverse ((nmax+1)², n_rays) and condition number
    of the ray-sampled basis: one SVD per (nmax, n_rays), shared by every grain."""
    from .star import fibonacci_directions

    dirs = fibonacci_directions(n_rays)
    u, s, vt = np.linalg.svd(sb.real_sh_dirs(nmax, dirs), full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    pinv = (vt.T / s) @ u.T
    dirs.flags.writeable = False
    pinv.flags.writeable = False
    return dirs, pinv, cond, direction_gap_deg(dirs)


def fit_spherical(surface: Surface, nmax: int, centre="mean", warn: bool = True,
                  sampling: str = "rays", n_rays: int = N_RAYS) -> SHModel:  # fmt: skip
    """Fit r(θ, φ) = Σ c_k R_k(θ, φ) [m] by least squares (see the module docstring).

    Parameters
    ----------
    surface : closed outward Surface [m]
    nmax : maximum degree; needs more samples than (nmax+1)²
    centre : 'mean' (the study's choice), 'volume' (centroid of the solid) or (3,) [m]
    warn : issue a StarShapeWarning for a grain that is not star-shaped about the centre
        and an IllConditionedFitWarning above :data:`COND_WARN`
    sampling : 'rays' (outermost crossing of ``n_rays`` Fibonacci rays from the centre)
        or 'vertices' (the surface's vertices, the source study's sampling)
    n_rays : number of ray directions (``sampling='rays'``)

    Returns
    -------
    SHModel with stats: sampling, n_points, condition_number, rank, largest_gap_deg (of
    the sample directions), residual_rms_m, residual_max_m (at the samples),
    multi_hit_fraction (rays with more than one crossing) and miss_fraction (rays with
    none: the centre lies outside the solid there; NaN for vertex sampling), star_shaped,
    strictly_star_shaped, back_facing_faces, back_facing_area_fraction
    (:func:`radial_visibility`), fit_time_s (wall, sampling + solve), fit_cpu_s.
    """
    if sampling not in SAMPLINGS:
        raise FitError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
    t0, c0 = time.perf_counter(), time.process_time()
    c = fit_centre(surface, centre)
    ncoef = sb.n_coeffs(nmax)
    if sampling == "rays":
        from .raycast import radial_crossings

        if n_rays <= ncoef:
            raise FitError(f"spherical SH fit of {surface.name!r}: {n_rays} rays but "
                           f"(nmax+1)^2 = {ncoef} unknowns for nmax={nmax}; use more rays")
        dirs, pinv, cond, gap = _ray_system(int(nmax), int(n_rays))
        r, crossings = radial_crossings(surface.vertices, surface.faces, c, dirs)
        miss = float(np.count_nonzero(crossings == 0) / n_rays)
        coef = pinv @ r
        fitted = sb.real_sh_dirs(nmax, dirs) @ coef
        rank = ncoef
        multi = float(np.count_nonzero(crossings > 1) / n_rays)
    else:
        _check_counts(surface, nmax, "spherical")
        d = surface.vertices - c
        r = np.linalg.norm(d, axis=1)
        if (r <= 0).any():
            raise FitError(f"spherical SH fit of {surface.name!r}: a vertex sits on the centre")
        b = sb.real_sh_dirs(nmax, d)
        coef, cond, rank = _lstsq(b, r)
        fitted = b @ coef
        gap = direction_gap_deg(d)
        multi = miss = float("nan")
    res = r - fitted
    t_fit, c_fit = time.perf_counter() - t0, time.process_time() - c0
    vis = radial_visibility(surface.vertices, surface.faces, c)
    if warn and not vis["star_shaped"]:
        warnings.warn(
            f"{surface.name}: not star-shaped about the spherical-SH centre "
            f"({vis['back_facing_area_fraction']:.1%} of the area faces away); spherical SH "
            "will show bumps and protrusions there (use --variant cartesian)",
            StarShapeWarning,
            stacklevel=2,
        )
    if warn and miss > 0:
        warnings.warn(
            f"{surface.name}: the spherical-SH centre lies outside the solid ({miss:.1%} of "
            "the rays from it miss the surface, r = 0 there); the reconstruction will not "
            "be a valid surface (use centre='volume' or --variant cartesian)",
            StarShapeWarning, stacklevel=2)
    if warn and cond > COND_WARN:
        warnings.warn(
            f"{surface.name}: spherical SH fit at nmax {nmax} is ill-conditioned (condition "
            f"number {cond:.3g}, largest gap between sample directions {gap:.1f} deg); "
            "use sampling='rays'", IllConditionedFitWarning, stacklevel=2)
    stats = {
        "sampling": sampling,
        "n_points": int(len(r)),
        "centre_rule": centre if isinstance(centre, str) else "given",
        "condition_number": cond,
        "rank": rank,
        "largest_gap_deg": gap,
        "residual_rms_m": float(np.sqrt(np.mean(res**2))),
        "residual_max_m": float(np.abs(res).max()),
        "multi_hit_fraction": multi,
        "miss_fraction": miss,
        "fit_time_s": t_fit,
        "fit_cpu_s": c_fit,
        **vis,
    }
    return SHModel("spherical", int(nmax), coef, c, surface.name, stats)


def fit_cartesian(surface: Surface, nmax: int, sphere_points: np.ndarray) -> SHModel:
    """Fit x, y, z(θ, φ) = Σ C_k R_k(θ, φ) [m] by least squares at the vertices.

    Parameters
    ----------
    surface : closed outward Surface [m]
    nmax : maximum degree; needs N_vertices > (nmax+1)²
    sphere_points : (N, 3) unit vectors, the vertices' images under a bijective
        parameterisation (same order as ``surface.vertices``)

    Returns
    -------
    SHModel (coefficients (ncoef, 3)) with stats: condition_number, rank, residual_rms_m
    and residual_max_m (Euclidean distance at the vertices), fit_time_s and fit_cpu_s
    (wall and CPU time of basis + solve;
    the parameterisation is timed separately).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    _check_counts(surface, nmax, "Cartesian")
    u = np.asarray(sphere_points, dtype=np.float64)
    if u.shape != surface.vertices.shape:
        raise FitError(
            f"Cartesian SH fit of {surface.name!r}: sphere_points shape {u.shape} does not "
            f"match the vertices {surface.vertices.shape}"
        )
    b = sb.real_sh_dirs(nmax, u)
    coef, cond, rank = _lstsq(b, surface.vertices)
    res = np.linalg.norm(surface.vertices - b @ coef, axis=1)
    t_fit, c_fit = time.perf_counter() - t0, time.process_time() - c0
    centre = coef[0] * sb.real_sh_dirs(0, np.array([[0.0, 0.0, 1.0]]))[0, 0]
    stats = {
        "n_points": int(surface.n_vertices),
        "condition_number": cond,
        "rank": rank,
        "residual_rms_m": float(np.sqrt(np.mean(res**2))),
        "residual_max_m": float(res.max()),
        "fit_time_s": t_fit,
        "fit_cpu_s": c_fit,
    }
    return SHModel("cartesian", int(nmax), coef, centre, surface.name, stats)

"""One call from a grain surface to its SH model and reconstructed geodesic surface.

``reconstruct(surface, variant, nmax, level)`` is what the campaign driver, the report
and the CLI call: fit (spherical or Cartesian SH; the Cartesian variant parameterises the
surface onto the sphere first), evaluate on a level-k geodesic sphere, and return the
model, the closed surface and a flat stats dict.

The parameterisation does not depend on nmax or level, so it is memoised per surface
content (vertices, faces, options): a sweep over nmax parameterises each grain once.
``param_time_s`` is always the time the map took when it was computed; ``param_cached``
says whether this call reused it.

Public
------
reconstruct(surface, variant, nmax, level, ...)   (SHModel, Surface, stats)
sphere_map(surface, area_weight)                  memoised SphereMap of a surface
resample_on_geodesic(surface, level)              the input on the geodesic grid (via its map)
clear_cache()                                     forget memoised maps
"""

from __future__ import annotations

import hashlib
import time
import warnings
from collections import OrderedDict

import numpy as np

from ..errors import FitError
from .geodesic import evaluate_on_geodesic, icosphere
from .geometry import two_sided_errors
from .parameterise import SphereMap, parameterise
from .repair import repair_output
from .sh_fit import StarShapeWarning, fit_cartesian, fit_spherical
from .sh_model import VARIANTS, SHModel
from .surface import Surface, enclosed_volume, equivalent_diameter
from .validate import surface_defects

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 256


def clear_cache() -> None:
    """Forget every memoised parameterisation."""
    _CACHE.clear()


def _key(surface: Surface, area_weight: float) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(surface.vertices).tobytes())
    h.update(np.ascontiguousarray(surface.faces).tobytes())
    h.update(repr(float(area_weight)).encode())
    return h.hexdigest()


def sphere_map(surface: Surface, area_weight: float = 0.9) -> tuple[SphereMap, bool]:
    """The surface's bijective sphere map (memoised); returns (map, reused_from_cache)."""
    key = _key(surface, area_weight)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key], True
    pm = parameterise(surface.vertices, surface.faces, area_weight=area_weight)
    _CACHE[key] = pm
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return pm, False


def resample_on_geodesic(surface: Surface, level: int = 3, area_weight: float = 0.9) -> Surface:
    """The surface resampled on the level-``level`` geodesic grid through its sphere map.

    Each geodesic vertex u_j (:func:`hpcfdem.shapes.geodesic.icosphere`) is located in the
    surface's spherical image (the bijective map u_i of its vertices, :func:`sphere_map`):
    the ray from the sphere's centre through u_j crosses the image triangle (i, k, l) at
    barycentric coordinates (λ_i, λ_k, λ_l) (:func:`hpcfdem.shapes.raycast.radial_locate`),
    and x_j = λ_i x_i + λ_k x_k + λ_l x_l. Every new vertex lies on the surface and the
    triangles are those of :func:`evaluate_on_geodesic` at the same level (20·4^level),
    so an original and its SH reconstructions can be measured on equal meshes (the
    roundness comparison at 1280 triangles, :data:`hpcfdem.shapes.indices.ROUNDNESS_FACES`).
    Raises MeshError if a geodesic direction finds no image triangle.
    """
    from ..errors import MeshError
    from .raycast import radial_locate

    pm, _ = sphere_map(surface, area_weight)
    u, f = icosphere(level)
    face, bary = radial_locate(pm.points, surface.faces, np.zeros(3), u)
    if (face < 0).any():
        raise MeshError(f"{surface.name}: {int((face < 0).sum())} geodesic directions fall "
                        "outside the spherical image of the surface; its map is not a cover "
                        "of the sphere")
    x = np.einsum("nj,njk->nk", bary, surface.vertices[surface.faces[face]])
    return Surface(x, f.copy(), name=surface.name, source=surface.source,
                   meta={**surface.meta, "resampled_level": int(level)})


class ReconstructionWarning(UserWarning):
    """An SH reconstruction that is not a valid grain (inverted, far outside the input,
    self-intersecting, ...: see the stats' ``defects``)."""


MAX_EXTENT_RATIO = 1.5  # SH overshoot at corners stays far below this on valid fits


def reconstruction_sanity(original: Surface, rebuilt: Surface) -> tuple[bool, float]:
    """Whether ``rebuilt`` is a plausible reconstruction of ``original``.

    Returns ``(ok, ratio)`` with ratio = the largest bounding-box extent of ``rebuilt`` over
    that of ``original`` (same axes); ok when the rebuilt volume is positive and the ratio
    is below :data:`MAX_EXTENT_RATIO`. A blown-up least-squares fit (vertices metres away
    from a sub-millimetre grain, or an inverted surface) fails it.
    """
    ext_in = np.ptp(original.vertices, axis=0).max()
    ext_out = np.ptp(rebuilt.vertices, axis=0).max()
    ratio = float(ext_out / ext_in) if ext_in > 0 else float("inf")
    vol = enclosed_volume(rebuilt.vertices, rebuilt.faces)
    ok = bool(np.isfinite(ratio) and ratio < MAX_EXTENT_RATIO and vol > 0)
    return ok, ratio


def reconstruct(
    surface: Surface,
    variant: str = "cartesian",
    nmax: int = 15,
    level: int = 3,
    *,
    centre="mean",
    sampling: str = "rays",
    area_weight: float = 0.9,
    errors: bool = False,
    warn: bool = True,
    repair: bool = True,
) -> tuple[SHModel, Surface, dict]:
    """Fit SH to ``surface`` and discretise the model on a level-``level`` geodesic sphere.

    Parameters
    ----------
    surface : closed, outward, genus-0 Surface [m]
    variant : 'spherical' (r(θ, φ) about ``centre``) or 'cartesian' (x, y, z(θ, φ) on a
        bijective sphere map)
    nmax : maximum SH degree; needs more vertices than (nmax+1)²
    level : geodesic level of the output, 20·4^level triangles
    centre : spherical only: 'mean' of the vertices (default, as in the source study),
        'volume' centroid, or (3,) [m]
    sampling : spherical only: 'rays' (outermost crossings of 4000 Fibonacci rays, the
        default) or 'vertices' (the source study's), see :func:`fit_spherical`
    area_weight : λ of the parameterisation's area correction (Cartesian only)
    errors : also measure the distances between input and output, both ways
        (:func:`hpcfdem.shapes.geometry.two_sided_errors`: rms_dist, max_dist from the
        input vertices to the output; rms_dist_out_in, max_dist_out_in back;
        mean_dist_sym, hausdorff_dist; all / d_eq) — costs two point-to-mesh queries
    warn : StarShapeWarning for a non-star grain with spherical SH, ReconstructionWarning
        for an output that is insane or invalid
    repair : an output whose only defect is self-intersection is untangled locally
        (:func:`hpcfdem.shapes.repair.repair_output`) and used when every shape index
        stays within 1 %; the record is ``stats["repair"]`` (present whenever the output
        as evaluated was invalid), ``valid_as_evaluated`` the verdict before it

    Returns
    -------
    (model, reconstructed Surface, stats). stats: variant, nmax, level, n_vertices,
    n_faces_out, fit_time_s, fit_cpu_s, param_time_s, param_cpu_s (wall and CPU time),
    param_cached, eval_time_s, condition_number,
    residual_rms_m, residual_max_m, residual_rms_rel (/ d_eq), d_eq_m, volume_in_m3,
    volume_out_m3, volume_error; spherical: sampling, star_shaped,
    back_facing_area_fraction, largest_gap_deg, multi_hit_fraction, miss_fraction;
    Cartesian: flipped_faces, degree, bijective, log_area_ratio_std/p05/p95/max_abs,
    mips_mean, param_iterations, param_weights; always: extent_ratio and sane (see
    :func:`reconstruction_sanity`), valid, defects and self_intersecting_pairs (the
    output checked by :func:`hpcfdem.shapes.validate.surface_defects`, with r > 0 for
    spherical SH, after any accepted repair); an insane or invalid output raises a
    ReconstructionWarning.
    """
    if variant not in VARIANTS:
        raise FitError(f"variant must be one of {VARIANTS}, got {variant!r}")
    stats: dict = {"variant": variant, "nmax": int(nmax), "level": int(level),
                   "n_vertices": surface.n_vertices}  # fmt: skip
    if variant == "spherical":
        with warnings.catch_warnings():
            if not warn:
                warnings.simplefilter("ignore", StarShapeWarning)
            model = fit_spherical(surface, nmax, centre=centre, warn=warn, sampling=sampling)
        stats["param_time_s"] = 0.0
        stats["param_cpu_s"] = 0.0
        stats["param_cached"] = False
    else:
        pm, cached = sphere_map(surface, area_weight)
        model = fit_cartesian(surface, nmax, pm.points)
        ps = pm.stats
        stats["param_time_s"] = ps["time_s"]
        stats["param_cpu_s"] = ps["cpu_s"]
        stats["param_cached"] = cached
        for k in ("flipped_faces", "degree", "bijective", "log_area_ratio_std",
                  "log_area_ratio_p05", "log_area_ratio_p95", "log_area_ratio_max_abs",
                  "area_fraction_within_2x", "mips_mean"):  # fmt: skip
            stats[k] = ps[k]
        stats["param_iterations"] = ps["iterations"]
        stats["param_weights"] = ps["weights"]
    t0 = time.perf_counter()
    out = evaluate_on_geodesic(model, level, name=surface.name)
    stats["eval_time_s"] = time.perf_counter() - t0
    radii = model.radius_at(icosphere(level)[0]) if variant == "spherical" else None
    verdict = surface_defects(out.vertices, out.faces, radii=radii)
    stats["valid_as_evaluated"] = verdict["valid"]
    if repair and not verdict["valid"]:
        x, verdict, rep = repair_output(out.vertices, out.faces, radii, verdict=verdict)
        stats["repair"] = rep
        if rep["repaired"]:
            out = Surface(x, out.faces, out.name, out.source,
                          {**out.meta, "repaired_vertices": rep["moved_vertices"]})
    vol_in = enclosed_volume(surface.vertices, surface.faces)
    vol_out = enclosed_volume(out.vertices, out.faces)
    deq = equivalent_diameter(vol_in)
    ms = model.stats
    stats.update(
        {
            "fit_time_s": ms["fit_time_s"],
            "fit_cpu_s": ms["fit_cpu_s"],
            "condition_number": ms["condition_number"],
            "residual_rms_m": ms["residual_rms_m"],
            "residual_max_m": ms["residual_max_m"],
            "residual_rms_rel": ms["residual_rms_m"] / deq,
            "d_eq_m": deq,
            "n_faces_out": out.n_faces,
            "volume_in_m3": vol_in,
            "volume_out_m3": vol_out,
            "volume_error": (vol_out - vol_in) / vol_in,
        }
    )
    ok, ratio = reconstruction_sanity(surface, out)
    stats["extent_ratio"] = ratio
    stats["sane"] = ok
    if not ok and warn:
        warnings.warn(
            f"{surface.name}: {variant} SH at nmax {nmax} blew up (bounding box {ratio:.3g}x "
            f"the input's, volume {vol_out:.3g} m^3); the reconstruction is not a valid grain",
            ReconstructionWarning, stacklevel=2)
    stats["valid"] = verdict["valid"]
    stats["defects"] = verdict["defects"]
    stats["self_intersecting_pairs"] = verdict["self_intersecting_pairs"]
    if not verdict["valid"] and warn:
        warnings.warn(
            f"{surface.name}: {variant} SH at nmax {nmax}, level {level} is not a valid "
            f"surface: {'; '.join(verdict['defects'])}", ReconstructionWarning, stacklevel=2)
    if variant == "spherical":
        for k in ("sampling", "star_shaped", "back_facing_area_fraction", "largest_gap_deg",
                  "multi_hit_fraction", "miss_fraction"):  # fmt: skip
            stats[k] = ms[k]
    if errors:
        stats.update({k: v for k, v in two_sided_errors(surface, out).items() if k != "d_eq_m"})
    model.stats = {**ms, **{k: v for k, v in stats.items() if k not in ms}}
    return model, out, stats

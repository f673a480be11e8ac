"""The study's three shape analyses: error vs nmax, discretisation, surface-mesh quality.

Public
------
STUDY_KEYS                        indices compared in the error-vs-nmax analysis
relative_errors(ref, rec, keys)   |rec − ref| / |ref| per index
original_indices(surface)         indices of an original (the reference of the errors)
reconstruction_indices(model, s)  indices of a reconstruction, compared with the above
error_vs_nmax(grains, ...)        rows (one per grain × variant × nmax): indices, errors, time
summarise_errors(rows, keys)      mean (and max) error and mean run time per variant × nmax
discretisation_study(grains, ...) rows (grain × level) of indices + Weibull fits per level
mesh_quality_study(grains, ...)   n_A, n_H, valence pooled over grains per mesh source
plot_error_vs_nmax / plot_weibull_levels / plot_quality    PNG figures (matplotlib Agg)
write_rows_csv(rows, path), write_h5(path, ...)            numbers behind the figures
statements(...)                   the study's statements with our measured figures
run_report(datasets, out, ...)    everything above for named data sets, plus summary.md

Analyses (the study's Figs. 3-5)
- Fig. 3: for nmax = 1..15 and both variants, each grain is reconstructed
  (:func:`hpcfdem.shapes.reconstruct.reconstruct`, geodesic level ``level``) and its indices
  compared with those of the marching-cubes original (the data set's surface), relative
  error averaged over the grains; the reconstruction wall time beside it.
- Fig. 4: Cartesian SH at nmax 15 on geodesic levels 2, 3, 4 (320, 1280, 5120 triangles),
  indices of every grain, Weibull plots ln ln(1/P_s) vs ln(index) with fitted lines,
  modulus and scale per level (:mod:`hpcfdem.campaign.weibull`).
- Fig. 5: PDFs of n_A, n_H and vertex valence (:mod:`hpcfdem.shapes.quality`) pooled over
  the grains, for the marching-cubes originals, spherical SH and Cartesian SH.

``hpcfdem report shapes`` registers from this module (``register``); the heavy imports
(matplotlib, h5py, the SH code) happen inside the functions.
"""

from __future__ import annotations

import csv
import math
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

STUDY_KEYS = (
    "volume_m3",
    "area_m2",
    "aspect_ratio",
    "elongation",
    "flatness",
    "sphericity",
    "convexity",
    "roundness",
)
WEIBULL_KEYS = ("aspect_ratio", "sphericity", "convexity", "roundness")
LABELS = {
    "volume_m3": "volume",
    "area_m2": "surface area",
    "aspect_ratio": "aspect ratio Ar",
    "elongation": "elongation I/L",
    "flatness": "flatness S/I",
    "sphericity": "sphericity",
    "convexity": "convexity",
    "roundness": "roundness",
}
VARIANTS = ("spherical", "cartesian")


def _reconstruct_fn(reconstruct: Callable | None) -> Callable:
    if reconstruct is not None:
        return reconstruct
    from ..shapes.reconstruct import reconstruct as rec

    return rec


def _memoised(fn: Callable) -> Callable:
    """``fn(surface, variant, nmax, level)`` cached on (grain name, variant, nmax, level):
    the nmax-15 fits are shared by the three analyses. Errors are cached too."""
    cache: dict = {}

    def wrapped(surface, variant, nmax, level):
        key = (surface.name, surface.n_faces, variant, int(nmax), int(level))
        if key not in cache:
            try:
                cache[key] = (True, fn(surface, variant, nmax, level))
            except Exception as exc:  # replayed on the next call with the same key
                cache[key] = (False, exc)
        ok, val = cache[key]
        if not ok:
            raise val
        return val

    return wrapped


def _fit_time(stats, wall: float) -> float:
    """Run time of one reconstruction [s]: parameterisation + fit + evaluation as reported
    by ``reconstruct`` (the parameterisation counts in full even when it was memoised from
    an earlier nmax), else the measured wall time."""
    keys = ("param_time_s", "fit_time_s", "eval_time_s")
    if isinstance(stats, dict) and any(k in stats for k in keys):
        return float(sum(float(stats.get(k, 0.0) or 0.0) for k in keys))
    return wall


def relative_errors(ref: dict, rec: dict, keys: Iterable[str] = STUDY_KEYS) -> dict[str, float]:
    """Relative error |rec[k] − ref[k]| / |ref[k]| of every index k (NaN where undefined)."""
    out = {}
    for k in keys:
        a, b = ref.get(k, math.nan), rec.get(k, math.nan)
        out[k] = abs(b - a) / abs(a) if a not in (0.0,) and math.isfinite(a) else math.nan
    return out


def original_indices(surface) -> dict:
    """Indices of an original grain surface, the reference of every error (dict of
    :func:`hpcfdem.shapes.indices.shape_indices`).

    Roundness (and the inscribed radius) on the original resampled at 1280 triangles
    through its sphere map (:func:`hpcfdem.shapes.reconstruct.resample_on_geodesic`,
    level 3), as every reconstruction's roundness (:func:`reconstruction_indices`): the
    study computes every roundness on 1280-triangle surfaces, and a roundness measured at
    two resolutions differs by the resolution alone. The other indices on the surface as
    it is.
    """
    from ..shapes.indices import ROUNDNESS_LEVEL, shape_indices
    from ..shapes.reconstruct import resample_on_geodesic

    return shape_indices(surface,
                         roundness_surface=resample_on_geodesic(surface, ROUNDNESS_LEVEL))


def reconstruction_indices(model, surface) -> dict:
    """Indices of a reconstruction ``surface`` of SH ``model`` (dict of
    :func:`hpcfdem.shapes.indices.shape_indices`), compared with :func:`original_indices`.

    Roundness (and the inscribed radius) on the model evaluated on the level-3 geodesic
    sphere (1280 triangles; ``surface`` itself when it has them), the other indices on
    ``surface`` at whatever level it was evaluated.
    """
    from ..shapes.geodesic import evaluate_on_geodesic
    from ..shapes.indices import ROUNDNESS_FACES, ROUNDNESS_LEVEL, shape_indices

    r_surf = (surface if surface.n_faces == ROUNDNESS_FACES
              else evaluate_on_geodesic(model, ROUNDNESS_LEVEL, name=surface.name))
    return shape_indices(surface, roundness_surface=r_surf)


def _indices(surface) -> dict:
    from ..shapes.indices import shape_indices

    return shape_indices(surface)


def error_vs_nmax(
    grains: Sequence,
    nmaxs: Iterable[int] = range(1, 16),
    variants: Iterable[str] = VARIANTS,
    level: int = 4,
    reconstruct: Callable | None = None,
    reference: Sequence[dict] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict]:
    """Indices of every reconstruction and their relative errors against the original.

    Parameters
    ----------
    grains : original surfaces (:class:`~hpcfdem.shapes.surface.Surface`, metres)
    nmaxs, variants : the SH degrees and variants to reconstruct with
    level : geodesic level of the reconstructed mesh (20·4^level triangles)
    reconstruct : ``reconstruct(surface, variant, nmax, level) -> (model, surface, stats)``
        (default :func:`hpcfdem.shapes.reconstruct.reconstruct`)
    reference : precomputed indices of the originals (default: computed here)

    Returns
    -------
    rows: dicts with grain, variant, nmax, level, time_s (parameterisation + fit +
    evaluation from the reconstruct stats, see :func:`_fit_time`), wall_s, ok (False if
    the fit raised; indices NaN then), error (message), valid and defects (the output
    surface's verdict from the reconstruct stats; a stand-in without them counts as
    valid), n_warnings and the first warning
    (e.g. spherical SH on a non-star grain), each index and ``err_<index>``.
    """
    from ..errors import HpcfdemError

    rec_fn = _reconstruct_fn(reconstruct)
    refs = list(reference) if reference is not None else [original_indices(g) for g in grains]
    rows = []
    for g, ref in zip(grains, refs, strict=True):
        for variant in variants:
            for nmax in nmaxs:
                row = {"grain": g.name, "variant": variant, "nmax": int(nmax), "level": level}
                t0 = time.perf_counter()
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    try:
                        model, surf, st = rec_fn(g, variant, int(nmax), level)
                        row["wall_s"] = time.perf_counter() - t0
                        row["time_s"] = _fit_time(st, row["wall_s"])
                        ind = reconstruction_indices(model, surf)
                        row.update(ok=True, error="", valid=bool(st.get("valid", True)),
                                   defects="; ".join(st.get("defects", []))[:200])
                    except HpcfdemError as exc:
                        row["wall_s"] = row["time_s"] = time.perf_counter() - t0
                        ind = {k: math.nan for k in STUDY_KEYS}
                        row.update(ok=False, error=str(exc)[:200], valid=False, defects="")
                row["n_warnings"] = len(caught)
                row["warning"] = str(caught[0].message)[:120] if caught else ""
                row.update({k: ind[k] for k in STUDY_KEYS})
                row.update({f"err_{k}": e for k, e in relative_errors(ref, ind).items()})
                rows.append(row)
                if progress:
                    progress(f"{g.name} {variant} nmax={nmax} {row['time_s']:.2f}s")
    return rows


def summarise_errors(rows: Sequence[dict], keys: Iterable[str] = STUDY_KEYS) -> list[dict]:
    """Per (variant, nmax): mean, median and max relative error of each index over the
    grains that were reconstructed into a valid surface, the number of failed fits, of
    invalid outputs (n_invalid: reconstructed, but self-intersecting, r <= 0, ...; their
    indices are left out of the errors) and the mean run time [s]."""
    keys = tuple(keys)
    groups: dict[tuple[str, int], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["variant"], r["nmax"]), []).append(r)
    out = []
    for (variant, nmax), rs in sorted(groups.items()):
        s = {"variant": variant, "nmax": nmax, "n": len(rs),
             "n_failed": sum(not r["ok"] for r in rs),
             "n_invalid": sum(bool(r["ok"]) and not r.get("valid", True) for r in rs),
             "time_s": float(np.mean([r["time_s"] for r in rs]))}  # fmt: skip
        good = [r for r in rs if r.get("valid", True)]
        for k in keys:
            e = np.array([r[f"err_{k}"] for r in good], float)
            e = e[np.isfinite(e)]
            s[f"mean_err_{k}"] = float(e.mean()) if e.size else math.nan
            s[f"median_err_{k}"] = float(np.median(e)) if e.size else math.nan
            s[f"max_err_{k}"] = float(e.max()) if e.size else math.nan
        out.append(s)
    return out


def discretisation_study(
    grains: Sequence,
    nmax: int = 15,
    levels: Iterable[int] = (2, 3, 4),
    variant: str = "cartesian",
    reconstruct: Callable | None = None,
    keys: Iterable[str] = WEIBULL_KEYS,
) -> tuple[list[dict], list[dict]]:
    """Indices of every grain's SH model discretised at each geodesic level, and Weibull fits.

    Returns ``(rows, fits)``: rows (grain, level, n_triangles, error, every index; NaN and
    the message when the discretised surface is invalid) and fits (level,
    n_triangles, index, modulus, scale, r2, n, mean) with the least-squares Weibull-plot
    fit of each index over the grains at that level.

    The model is fitted once per grain (at the finest level's call) and the other levels
    come from the same coefficients when ``reconstruct`` returns a model with
    ``points_at``; otherwise reconstruct is called per level.
    """
    from ..campaign.weibull import weibull_fit
    from ..errors import HpcfdemError
    from ..shapes.geodesic import evaluate_on_geodesic

    rec_fn = _reconstruct_fn(reconstruct)
    levels = tuple(levels)
    rows = []
    for g in grains:
        try:
            model, _, _ = rec_fn(g, variant, nmax, max(levels))
        except HpcfdemError:
            continue
        for lv in levels:
            surf = evaluate_on_geodesic(model, lv, name=g.name)
            try:
                ind = _indices(surf)
                err = ""
            except HpcfdemError as exc:  # e.g. an inverted or self-overlapping SH surface
                ind = {k: math.nan for k in STUDY_KEYS}
                err = str(exc)[:200]
            rows.append({"grain": g.name, "level": lv, "n_triangles": surf.n_faces,
                         "error": err, **ind})  # fmt: skip
    fits = []
    for lv in levels:
        rs = [r for r in rows if r["level"] == lv]
        for k in keys:
            x = np.array([r[k] for r in rs], float)
            x = x[np.isfinite(x) & (x > 0)]
            rec = {"level": lv, "n_triangles": 20 * 4**lv, "index": k, "n": int(x.size),
                   "mean": float(x.mean()) if x.size else math.nan}  # fmt: skip
            try:
                f = weibull_fit(x)
                rec.update(modulus=f.modulus, scale=f.scale, r2=f.r2)
            except HpcfdemError:
                rec.update(modulus=math.nan, scale=math.nan, r2=math.nan)
            fits.append(rec)
    return rows, fits


def mesh_quality_study(
    grains: Sequence,
    nmax: int = 15,
    level: int = 4,
    reconstruct: Callable | None = None,
) -> dict[str, dict[str, np.ndarray]]:
    """n_A, n_H (per triangle) and valence (per vertex), pooled over the grains, for
    ``marching_cubes`` (the originals), ``spherical`` and ``cartesian`` SH at nmax, level."""
    from ..errors import HpcfdemError
    from ..shapes.quality import length_ratios, normalised_areas, vertex_valence

    rec_fn = _reconstruct_fn(reconstruct)
    pools: dict[str, dict[str, list]] = {
        s: {"n_A": [], "n_H": [], "valence": []} for s in ("marching_cubes", *VARIANTS)
    }

    def add(src, surf):
        v, f = surf.vertices, surf.faces
        pools[src]["n_A"].append(normalised_areas(v, f))
        pools[src]["n_H"].append(length_ratios(v, f))
        val = vertex_valence(f, v.shape[0])
        pools[src]["valence"].append(val[val > 0])

    for g in grains:
        add("marching_cubes", g)
        for variant in VARIANTS:
            try:
                _, surf, _ = rec_fn(g, variant, nmax, level)
            except HpcfdemError:
                continue
            add(variant, surf)
    return {
        s: {k: (np.concatenate(x) if x else np.zeros(0)) for k, x in d.items()}
        for s, d in pools.items()
    }


def quality_table(q: dict[str, dict[str, np.ndarray]]) -> list[dict]:
    """Scalar summary per mesh source: std of n_A, mean |n_H − 1|, share of n_H within 10 %
    of 1, share of valence-6 vertices."""
    out = []
    for src, d in q.items():
        na, nh, val = d["n_A"], d["n_H"], d["valence"]
        fin = np.isfinite(nh)
        out.append({
            "source": src,
            "n_triangles": int(na.size),
            "nA_std": float(na.std()) if na.size else math.nan,
            "nH_mean_abs_dev": float(np.abs(nh[fin] - 1).mean()) if fin.any() else math.nan,
            "nH_within_10pct": float(np.mean(np.abs(nh - 1) <= 0.1)) if nh.size else math.nan,
            "valence6_fraction": float(np.mean(val == 6)) if val.size else math.nan,
        })
    return out


# ---------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_error_vs_nmax(summary: Sequence[dict], path: Path, title: str = "") -> Path:
    """Fig. 3: mean relative error [%] of each index vs nmax (both variants) and run time."""
    plt = _plt()
    keys = [k for k in STUDY_KEYS if f"mean_err_{k}" in summary[0]]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    styles = {"spherical": "--", "cartesian": "-"}
    for variant in VARIANTS:
        rs = [s for s in summary if s["variant"] == variant]
        if not rs:
            continue
        n = [s["nmax"] for s in rs]
        for i, k in enumerate(keys):
            axes[0].semilogy(n, [100 * max(s[f"mean_err_{k}"], 1e-6) for s in rs],
                             styles[variant], color=f"C{i}", marker="o", ms=3,
                             label=f"{LABELS[k]} ({variant[:4]})")  # fmt: skip
        axes[1].semilogy(n, [s["time_s"] for s in rs], styles[variant], marker="s", label=variant)
    for ax in axes:
        ax.set_xlabel("nmax")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].axhline(5, color="k", lw=0.8)
    axes[0].axhline(3, color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("mean relative error [%]")
    axes[0].legend(fontsize=6, ncol=2)
    axes[1].set_ylabel("reconstruction time per grain [s]")
    axes[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_weibull_levels(rows: Sequence[dict], fits: Sequence[dict], path: Path,
                        title: str = "") -> Path:  # fmt: skip
    """Fig. 4: Weibull plots per index, one colour per level, points and fitted lines."""
    from ..campaign.weibull import weibull_plot_points

    plt = _plt()
    keys = list(dict.fromkeys(f["index"] for f in fits))
    levels = sorted({r["level"] for r in rows})
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 4), squeeze=False)
    for ax, k in zip(axes[0], keys, strict=True):
        for j, lv in enumerate(levels):
            x = np.array([r[k] for r in rows if r["level"] == lv], float)
            x = x[np.isfinite(x) & (x > 0)]
            if x.size < 3:
                continue
            lx, ly = weibull_plot_points(x)
            fit = next(f for f in fits if f["level"] == lv and f["index"] == k)
            lab = f"{20 * 4**lv} tri: m={fit['modulus']:.1f}, x0={fit['scale']:.3f}"
            ax.plot(lx, ly, "o", ms=3, color=f"C{j}", label=lab)
            if math.isfinite(fit["modulus"]):
                xx = np.linspace(lx.min(), lx.max(), 20)
                ax.plot(xx, fit["modulus"] * (xx - math.log(fit["scale"])), "-", color=f"C{j}")
        ax.set_xlabel(f"ln({LABELS[k]})")
        ax.set_ylabel("ln ln(1/P)")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_quality(q: dict[str, dict[str, np.ndarray]], path: Path, title: str = "") -> Path:
    """Fig. 5: PDFs of n_A and n_H and the valence distribution per mesh source."""
    from ..shapes.quality import pdf

    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for j, (src, d) in enumerate(q.items()):
        if d["n_A"].size == 0:
            continue
        c, p = pdf(d["n_A"], bins=60, range_=(0.0, 3.0))
        axes[0].plot(c, p, color=f"C{j}", label=src)
        c, p = pdf(d["n_H"], bins=60, range_=(0.0, 3.0))
        axes[1].plot(c, p, color=f"C{j}", label=src)
        vals, counts = np.unique(d["valence"], return_counts=True)
        axes[2].bar(vals + (j - 1) * 0.27, counts / counts.sum(), width=0.27, color=f"C{j}",
                    label=src)  # fmt: skip
    axes[0].set_xlabel("n_A = A_i / mean A")
    axes[1].set_xlabel("n_H = (√3/2) e_min / h(e_min)")
    axes[2].set_xlabel("vertex valence")
    for ax, lab in zip(axes, ("PDF", "PDF", "fraction of vertices"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- numbers


def write_rows_csv(rows: Sequence[dict], path: Path) -> Path:
    """Write a list of flat dicts as CSV (the union of the keys as columns)."""
    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    return path


def _table_to_group(grp, rows: Sequence[dict]) -> None:
    cols = list(dict.fromkeys(k for r in rows for k in r))
    for c in cols:
        vals = [r.get(c) for r in rows]
        if all(isinstance(x, (bool, np.bool_)) for x in vals):
            grp.create_dataset(c, data=np.array(vals, bool))
        elif all(isinstance(x, (int, float, np.integer, np.floating)) for x in vals):
            grp.create_dataset(c, data=np.array(vals, float))
        else:
            import h5py

            grp.create_dataset(c, data=[str(x) for x in vals], dtype=h5py.string_dtype())


def write_h5(path: Path, tables: dict[str, Sequence[dict]],
             arrays: dict[str, dict[str, np.ndarray]] | None = None,
             attrs: dict | None = None) -> Path:  # fmt: skip
    """One HDF5 file: every table as a group of column datasets, quality arrays as
    ``quality/<source>/<measure>``, ``attrs`` on the root (provenance)."""
    import h5py

    with h5py.File(path, "w") as h5:
        for name, rows in tables.items():
            if rows:
                _table_to_group(h5.create_group(name), rows)
        for src, d in (arrays or {}).items():
            g = h5.require_group(f"quality/{src}")
            for k, a in d.items():
                g.create_dataset(k, data=a, compression="gzip")
        for k, val in (attrs or {}).items():
            h5.attrs[k] = val
    return path


def _at(summary, variant, nmax, key):
    for s in summary:
        if s["variant"] == variant and s["nmax"] == nmax:
            return s[f"mean_err_{key}"]
    return math.nan


def _worst(summary, variant, nmax, keys) -> tuple[str, float]:
    """(index, error) of the largest finite mean error at (variant, nmax); ('', NaN) if none."""
    vals = {k: _at(summary, variant, nmax, k) for k in keys}
    vals = {k: e for k, e in vals.items() if math.isfinite(e)}
    if not vals:
        return "", math.nan
    k = max(vals, key=vals.get)
    return k, vals[k]


def _pct(x):
    return "n/a" if not math.isfinite(x) else f"{100 * x:.2f} %"


def statements(
    summaries: dict[str, list[dict]],
    fits: dict[str, list[dict]],
    quality: dict[str, list[dict]],
) -> list[dict]:
    """The study's statements, each with our measured figure and whether it holds.

    ``summaries``, ``fits``, ``quality`` map a data-set name to the output of
    :func:`summarise_errors`, :func:`discretisation_study` (fits) and :func:`quality_table`.
    """
    out = []
    others = [k for k in STUDY_KEYS if k not in ("aspect_ratio", "elongation", "flatness")]
    for ds, summ in summaries.items():
        nm = sorted({s["nmax"] for s in summ})
        for variant in VARIANTS:
            if not any(s["variant"] == variant for s in summ):
                continue
            if 5 in nm:
                e = _at(summ, variant, 5, "aspect_ratio")
                out.append({"dataset": ds, "statement": f"Ar error < 5 % at nmax = 5 ({variant})",
                            "measured": _pct(e), "holds": bool(e < 0.05)})  # fmt: skip
            if 10 in nm:
                k, e = _worst(summ, variant, 10, others)
                out.append({"dataset": ds,
                            "statement": f"other indices < 5 % at nmax ≈ 10 ({variant}; worst)",
                            "measured": f"{_pct(e)} (worst: {LABELS.get(k, 'n/a')})",
                            "holds": bool(e < 0.05)})  # fmt: skip
            if 15 in nm:
                k, e = _worst(summ, variant, 15, [*others, "aspect_ratio"])
                out.append({"dataset": ds,
                            "statement": f"all indices ≲ 3 % at nmax = 15 ({variant})",
                            "measured": f"{_pct(e)} (worst: {LABELS.get(k, 'n/a')})",
                            "holds": bool(e <= 0.035)})  # fmt: skip
        if {"spherical", "cartesian"} <= {s["variant"] for s in summ}:
            sph = np.nanmean([_at(summ, "spherical", n, k) for n in nm for k in STUDY_KEYS])
            car = np.nanmean([_at(summ, "cartesian", n, k) for n in nm for k in STUDY_KEYS])
            out.append({"dataset": ds,
                        "statement": "spherical-SH errors larger than Cartesian (mean over "
                                     "indices and nmax)",
                        "measured": f"spherical {_pct(sph)} vs Cartesian {_pct(car)}",
                        "holds": bool(sph > car)})  # fmt: skip
    for ds, fl in fits.items():
        r = {f["n_triangles"]: f["mean"] for f in fl if f["index"] == "roundness"}
        if {320, 1280, 5120} <= set(r):
            d320 = r[320] / r[5120] - 1.0
            d1280 = r[1280] / r[5120] - 1.0
            out.append({"dataset": ds,
                        "statement": "320 triangles inflate roundness; 1280 and 5120 agree",
                        "measured": f"mean R {r[320]:.3f} / {r[1280]:.3f} / {r[5120]:.3f} "
                                    f"(320 vs 5120 {100 * d320:+.1f} %, 1280 vs 5120 "
                                    f"{100 * d1280:+.1f} %)",
                        "holds": bool(d320 > 0.05 and abs(d1280) < abs(d320) / 2)})  # fmt: skip
    for ds, qt in quality.items():
        q = {row["source"]: row for row in qt}
        if {"marching_cubes", "spherical", "cartesian"} <= set(q):
            s, c, m = (q[k]["nH_mean_abs_dev"] for k in ("spherical", "cartesian",
                                                         "marching_cubes"))  # fmt: skip
            sa, ca, ma = (q[k]["nA_std"] for k in ("spherical", "cartesian", "marching_cubes"))
            out.append({"dataset": ds,
                        "statement": "mesh quality (shape, n_H): spherical SH > Cartesian SH "
                                     "> marching cubes",
                        "measured": f"mean |n_H−1| {s:.3f} / {c:.3f} / {m:.3f} "
                                    "(sph / cart / MC)",
                        "holds": bool(s < c < m)})  # fmt: skip
            out.append({"dataset": ds,
                        "statement": "mesh quality (size, n_A): spherical SH > Cartesian SH "
                                     "> marching cubes",
                        "measured": f"std n_A {sa:.3f} / {ca:.3f} / {ma:.3f} (sph / cart / MC)",
                        "holds": bool(sa < ca < ma)})  # fmt: skip
    return out


def _md_table(rows: Sequence[dict], cols: Sequence[str], fmt: str = "{:.4g}") -> str:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            x = r.get(c, "")
            cells.append(fmt.format(x) if isinstance(x, float) else str(x))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _load_grains(name: str, limit: int | None):
    from ..shapes.datasets import load_dataset

    ds = load_dataset(name)
    grains = list(getattr(ds, "surfaces", ds))
    return grains[:limit] if limit else grains


def run_report(
    datasets: Sequence[str],
    out: Path,
    nmaxs: Sequence[int] = tuple(range(1, 16)),
    level: int = 4,
    limit: int | None = None,
    reconstruct: Callable | None = None,
    grains_by_name: dict[str, Sequence] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Run the three analyses for each data set and write figures, CSV, HDF5, summary.md.

    ``grains_by_name`` supplies surfaces directly (else :func:`load_dataset` is used);
    ``limit`` keeps the first grains of each set. Returns a dict of written paths and
    the statements table.
    """
    from .. import __version__

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reconstruct = _memoised(_reconstruct_fn(reconstruct))
    written: dict[str, str] = {}
    summaries, fits_all, quality_all = {}, {}, {}
    nm_text = ", ".join(map(str, nmaxs))
    md = ["# Shape report", "", f"hpcfdem {__version__}; reconstructions on geodesic level "
          f"{level} ({20 * 4**level} triangles); nmax {nm_text}.", ""]  # fmt: skip
    for name in datasets:
        grains = (grains_by_name or {}).get(name) or _load_grains(name, limit)
        if limit:
            grains = list(grains)[:limit]
        t0 = time.perf_counter()
        refs = [original_indices(g) for g in grains]
        ref_rows = [{"grain": g.name, **r} for g, r in zip(grains, refs, strict=True)]
        rows = error_vs_nmax(grains, nmaxs, VARIANTS, level, reconstruct, refs, progress)
        write_rows_csv(rows, out / f"{name}_error_vs_nmax.csv")  # early: the longest part
        summ = summarise_errors(rows)
        drows, dfits = discretisation_study(grains, max(nmaxs), (2, 3, 4), "cartesian",
                                            reconstruct)  # fmt: skip
        q = mesh_quality_study(grains, max(nmaxs), level, reconstruct)
        qt = quality_table(q)
        summaries[name], fits_all[name], quality_all[name] = summ, dfits, qt
        p = {
            "fig3": plot_error_vs_nmax(summ, out / f"{name}_fig3_error_vs_nmax.png",
                                       f"{name}: index error vs nmax ({len(grains)} grains)"),
            "fig4": plot_weibull_levels(drows, dfits, out / f"{name}_fig4_weibull_levels.png",
                                        f"{name}: Cartesian SH nmax {max(nmaxs)} at 320/1280/"
                                        "5120 triangles"),
            "fig5": plot_quality(q, out / f"{name}_fig5_mesh_quality.png",
                                 f"{name}: surface-mesh quality (nmax {max(nmaxs)}, "
                                 f"{20 * 4**level} tri)"),
            "csv_originals": write_rows_csv(ref_rows, out / f"{name}_original_indices.csv"),
            "csv_errors": write_rows_csv(rows, out / f"{name}_error_vs_nmax.csv"),
            "csv_summary": write_rows_csv(summ, out / f"{name}_error_summary.csv"),
            "csv_levels": write_rows_csv(drows, out / f"{name}_levels_indices.csv"),
            "csv_weibull": write_rows_csv(dfits, out / f"{name}_levels_weibull.csv"),
            "csv_quality": write_rows_csv(qt, out / f"{name}_mesh_quality.csv"),
            "h5": write_h5(out / f"{name}_shapes.h5",
                           {"originals": ref_rows, "error_vs_nmax": rows, "summary": summ,
                            "levels": drows, "weibull": dfits, "quality_summary": qt},
                           q, {"dataset": name, "version": __version__, "level": level,
                               "n_grains": len(grains)}),
        }  # fmt: skip
        written.update({f"{name}_{k}": str(v) for k, v in p.items()})
        failed = sum(not r["ok"] for r in rows)
        md += [f"## {name} ({len(grains)} grains, {time.perf_counter() - t0:.0f} s)", "",
               f"Failed reconstructions: {failed} of {len(rows)}.", "",
               "Mean relative error per index (selected nmax):", "",
               _md_table([s for s in summ if s["nmax"] in (1, 5, 10, 15)],
                         ["variant", "nmax", "time_s"] +
                         [f"mean_err_{k}" for k in STUDY_KEYS]), "",
               "Weibull fits per discretisation level:", "",
               _md_table(dfits, ["n_triangles", "index", "mean", "modulus", "scale", "r2"]), "",
               "Surface-mesh quality:", "",
               _md_table(qt, ["source", "n_triangles", "nA_std", "nH_mean_abs_dev",
                              "nH_within_10pct", "valence6_fraction"]), "",
               f"Figures: {Path(p['fig3']).name}, {Path(p['fig4']).name}, "
               f"{Path(p['fig5']).name}.", ""]  # fmt: skip
    st = statements(summaries, fits_all, quality_all)
    md += ["## The study's statements and our figures", "",
           _md_table(st, ["dataset", "statement", "measured", "holds"]), ""]  # fmt: skip
    (out / "summary.md").write_text("\n".join(md), encoding="utf-8")
    written["summary"] = str(out / "summary.md")
    if st:
        written["statements"] = str(write_rows_csv(st, out / "statements.csv"))
    return {"written": written, "statements": st}


# ---------------------------------------------------------------- CLI


def register(sub) -> None:
    """Add ``shapes`` to the ``hpcfdem report`` subparsers."""
    p = sub.add_parser("shapes", help="Figs. 3-5: error vs nmax, discretisation, mesh quality")
    p.add_argument("--dataset", action="append", default=None,
                   help="data set name (repeatable; default lbs82)")  # fmt: skip
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--nmax", default="1:15", help="degrees, 'a:b' or 'a,b,c' (default 1:15)")
    p.add_argument("--level", type=int, default=4, help="geodesic level of reconstructions")
    p.add_argument("--limit", type=int, default=None, help="use only the first N grains")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_run_cli)


def parse_nmax(text: str) -> list[int]:
    """'1:15' → [1..15]; '1,5,10' → [1, 5, 10]."""
    from ..errors import ConfigError

    try:
        if ":" in text:
            a, b = text.split(":")
            vals = list(range(int(a), int(b) + 1))
        else:
            vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise ConfigError(f"--nmax {text!r}: expected 'a:b' or 'a,b,c' integers") from exc
    if not vals or min(vals) < 1:
        raise ConfigError(f"--nmax {text!r}: degrees must be ≥ 1")
    return vals


def _run_cli(args) -> int:
    import json
    import sys

    nm = parse_nmax(args.nmax)

    def prog(msg):
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    res = run_report(args.dataset or ["lbs82"], Path(args.out), nm, args.level, args.limit,
                     progress=prog)  # fmt: skip
    print(json.dumps(res, indent=1, default=str))
    return 0

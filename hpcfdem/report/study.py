"""The study's figures from one campaign file (Wei, Zhao & Gan 2022, JRMGE 14(1)).

Every function takes the dict of :func:`hpcfdem.report.campaign.load` (``valid``: the
task's SH surface passed validation; ``ok``: the task finished without error) and writes
one PNG. Shape statistics count valid surfaces only, crush statistics finished crushes
only.

* Fig. 3 :func:`plot_fig3`  mean relative error |x_n − x_orig| / x_orig of Ar, R, S, CX
  against nmax = 1..15, both variants, from the per-degree refits
  (``shapes/nmax_indices`` against ``grains/indices``). A file without them falls back to
  the rms distance / d_eq of the truncations of the nmax fit (``shapes/nmax_rms_dist``),
  and the figure says so in its title.
* Fig. 4 :func:`plot_fig4`  Weibull plots ln ln(1/P_s) against ln(index) of Ar, R, S, CX
  per level (rows: variants), fitted lines and moduli (:mod:`hpcfdem.campaign.weibull`);
  the originals (``grains/indices``) when the file has them.
* Fig. 5 :func:`plot_fig5`  PDFs of n_A = A/mean A and n_H = √3 e_min²/(4A) and the vertex
  valence for spherical SH, Cartesian SH (per level) and the marching-cubes source
  surfaces (``grains/area_pdf`` ... when the file has them).
* Fig. 6 :func:`plot_fig6`  load–displacement of the 1 mm sphere per mesh size, from
  crush output directories (:mod:`hpcfdem.report.crush_dirs`).
* Fig. 7 :func:`plot_fig7`  load–displacement of one grain per level, both variants (the
  raw series of ``crush/raw_disp``, ``crush/raw_force``).
* :func:`plot_strength`  Weibull plot of the crushing strength σ = F_peak/d² per level and
  variant against McDowell's 1 mm quartz (m = 3.3, mean 59 N over (1 mm)²).
* :func:`plot_size_effect`  beyond the study: mean peak force against grain size (a
  campaign with ``crush.sizes_m``) against McDowell's 33 / 59 / 149 N at 0.5 / 1 / 2 mm.

Public
------
INDEX_KEYS, INDEX_LABELS           the four indices of Figs 3-4 and their symbols
MCDOWELL_MODULUS, MCDOWELL_MEAN_N  McDowell's 1 mm quartz: Weibull modulus, mean force
mcdowell_scale_Pa(d)               characteristic strength σ0 of McDowell's distribution
nmax_errors(d, dataset)            the Fig. 3 numbers: method, degrees, mean errors per variant
datasets_of(d)                     the data sets of the file's tasks
quality_metrics(area_pdf, height_pdf, valence)   std n_A, mean |n_H − 1|, valence-6 share
pick_grain(d, name)                the grain of Fig. 7
fluctuation(disp, force)           excess variation of the force before its peak
MCDOWELL_SIZE_MEANS                McDowell's mean crushing force per grain size
plot_fig3 ... plot_fig7, plot_strength   one PNG each
size_effect(d), plot_size_effect(d, path)  mean peak and strength per size
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

INDEX_KEYS = ("aspect_ratio", "roundness", "sphericity", "convexity")
INDEX_LABELS = {"aspect_ratio": "Ar", "roundness": "R", "sphericity": "S", "convexity": "CX"}
MCDOWELL_MODULUS = 3.3     # Weibull modulus of 1 mm quartz sand crushing strength (McDowell)
MCDOWELL_MEAN_N = 59.0     # mean crushing force of 1 mm quartz grains [N] (McDowell)
# McDowell's mean crushing forces of quartz sand grains by size, (d [m], F [N])
MCDOWELL_SIZE_MEANS = ((0.5e-3, 33.0), (1.0e-3, 59.0), (2.0e-3, 149.0))
DPI = 90


def mcdowell_scale_Pa(d: float = 1e-3) -> float:
    """σ0 [Pa] of a Weibull law of modulus 3.3 whose mean force on a grain of size d [m]
    is 59 N: mean σ = σ0·Γ(1 + 1/m), σ = F/d²."""
    return MCDOWELL_MEAN_N / d**2 / math.gamma(1.0 + 1.0 / MCDOWELL_MODULUS)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, plt, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _nanmean(a, axis=0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=axis)


def _first_per_grain(d: dict, sel: np.ndarray) -> np.ndarray:
    """Rows of ``sel``, the first one of each grain (rows of one grain × variant repeat
    the same fit, whatever their level)."""
    rows = np.flatnonzero(sel)
    _, first = np.unique(d["meta/grain_index"][rows], return_index=True)
    return rows[np.sort(first)]


def datasets_of(d: dict) -> list[str]:
    """The data sets of the file's tasks, in campaign order."""
    return list(dict.fromkeys(d["meta/dataset"].tolist()))


def nmax_errors(d: dict, dataset: str | None = None) -> dict:
    """The numbers of Fig. 3 (over the grains of ``dataset``, or all).

    Returns {"method": "indices" | "rms:refit" | "rms:truncation" | None, "degrees": (N,) int,
    "quantity": what the values are, "errors": {variant: {key: (N,)}} mean over grains,
    "n": {variant: grains counted}}. ``indices``: mean over valid grains of
    |x_n − x_orig| / |x_orig| for x in :data:`INDEX_KEYS` (``shapes/nmax_indices`` (T, N+1, K)
    against ``grains/indices`` (G, K)); ``rms:<how>``: mean rms distance / d_eq
    (``shapes/nmax_rms_dist``, its attribute ``method`` saying how the degree-n surface
    was made, a truncation of the nmax fit when absent), under the key ``rms_dist``.
    """
    out = {"method": None, "degrees": np.zeros(0, int), "errors": {}, "n": {},
           "quantity": ""}
    mine = np.ones(d["meta/done"].shape, bool) if dataset is None else (
        d["meta/dataset"] == dataset)
    if "shapes/nmax_indices" in d and "grains/indices" in d:
        cols = d["shapes/nmax_indices@columns"]
        gcols = d["grains/indices@columns"]
        idx, ref = d["shapes/nmax_indices"], d["grains/indices"]
        out.update(method="indices", degrees=np.arange(1, idx.shape[1]),
                   quantity="mean relative error of the index, refit at each nmax")
        for v in d["variants"]:
            rows = _first_per_grain(d, d["valid"] & mine & (d["meta/variant"] == v))
            gi = d["meta/grain_index"][rows]
            out["n"][v] = int(rows.size)
            out["errors"][v] = {}
            for k in INDEX_KEYS:
                r = ref[gi, gcols.index(k)][:, None]
                with np.errstate(all="ignore"):
                    e = np.abs(idx[rows, 1:, cols.index(k)] - r) / np.abs(r)
                out["errors"][v][k] = _nanmean(e) if rows.size else np.full(idx.shape[1] - 1,
                                                                            np.nan)
        return out
    e = d.get("shapes/nmax_rms_dist")
    if e is None or not np.isfinite(e).any():
        return out
    method = d.get("shapes/nmax_rms_dist@method", "truncation")
    out.update(method=f"rms:{method}", degrees=np.arange(1, e.shape[1]),
               quantity="mean rms distance / d_eq of the " + (
                   "refit at each nmax" if method == "refit" else
                   "nmax fit truncated to degree n"))
    for v in d["variants"]:
        rows = _first_per_grain(d, d["valid"] & mine & (d["meta/variant"] == v)
                                & np.isfinite(e).any(axis=1))
        out["n"][v] = int(rows.size)
        out["errors"][v] = {"rms_dist": _nanmean(e[rows, 1:]) if rows.size
                            else np.full(e.shape[1] - 1, np.nan)}
    return out


def plot_fig3(d: dict, path: Path) -> tuple[Path, dict]:
    """Fig. 3: mean relative error of Ar, R, S, CX against nmax (one panel each), both
    variants, one line style per data set; or the truncation fallback (one panel, title
    saying so). Returns (path, the numbers over all grains)."""
    plt = _plt()
    ne = nmax_errors(d)
    if ne["method"] == "indices":
        fig, ax = plt.subplots(1, 4, figsize=(11, 2.8), squeeze=False)
        sets = datasets_of(d)
        per = {ds: nmax_errors(d, ds) for ds in sets} if len(sets) > 1 else {"": ne}
        for j, k in enumerate(INDEX_KEYS):
            a = ax[0, j]
            for m, (ds, e) in enumerate(per.items()):
                for c, v in enumerate(d["variants"]):
                    if not e["n"].get(v):
                        continue
                    a.semilogy(e["degrees"], 100 * e["errors"][v][k],
                               ["o-", "s--", "^:"][m % 3], ms=3, color=f"C{c}",
                               label=f"{v}{', ' + ds if ds else ''} ({e['n'][v]} grains)")
            a.axhline(5, color="0.6", lw=0.6, ls="--")
            a.axhline(3, color="0.6", lw=0.6, ls=":")
            a.set_title(INDEX_LABELS[k], fontsize=9)
            a.set_xlabel("nmax")
            a.set_ylabel("mean relative error [%]")
        ax[0, 0].legend(fontsize=7)
        fig.suptitle("Fig. 3: SH refit at each nmax against the source surface", fontsize=9)
    else:
        fig, ax = plt.subplots(figsize=(5.2, 3.4))
        for v in ne["errors"]:
            ax.semilogy(ne["degrees"], 100 * ne["errors"][v]["rms_dist"], "o-", ms=3,
                        label=f"{v} ({ne['n'][v]} grains)")
        ax.set_xlabel("nmax")
        ax.set_ylabel("rms distance / d_eq [%]")
        what = ("refits at each nmax" if ne["method"] == "rms:refit" else
                "truncations of the nmax fit")
        ax.set_title("Fig. 3 FALLBACK: no per-nmax refit indices in this file;\n"
                     f"rms distance of {what} (not Ar, R, S, CX)", fontsize=8, color="C3")
        if ne["errors"]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no error-vs-nmax data in this file", ha="center",
                    transform=ax.transAxes)
    return _save(fig, plt, path), ne


def _weibull_series(a, x, label, style="o", color=None):
    """Points and fitted line of one Weibull series; returns the fit or None."""
    from ..campaign.weibull import weibull_fit, weibull_plot_points

    x = x[np.isfinite(x) & (x > 0)]
    if x.size < 3 or np.ptp(x) == 0:
        return None
    w = weibull_fit(x)
    lx, ly = weibull_plot_points(x)
    line = a.plot(lx, ly, style, ms=3, color=color, label=f"{label}: m={w.modulus:.1f}")[0]
    xx = np.linspace(lx.min(), lx.max(), 10)
    a.plot(xx, w.modulus * (xx - np.log(w.scale)), color=line.get_color(), lw=0.8)
    return w


def plot_fig4(d: dict, path: Path) -> tuple[Path, list[dict]]:
    """Fig. 4: Weibull plots of Ar, R, S, CX (columns) per level, one row per variant.

    Returns the fits: variant, level ("original" for the source surfaces), index,
    modulus, scale, mean, n.
    """
    plt = _plt()
    cols = d["shapes/indices@columns"]
    V = len(d["variants"])
    fig, ax = plt.subplots(V, 4, figsize=(11, 2.6 * V), squeeze=False)
    fits = []
    for i, v in enumerate(d["variants"]):
        for j, k in enumerate(INDEX_KEYS):
            a = ax[i, j]
            if "grains/indices" in d:
                x = d["grains/indices"][:, d["grains/indices@columns"].index(k)]
                w = _weibull_series(a, x, "original", "s", "k")
                if w is not None:
                    fits.append({"variant": v, "level": "original", "index": k,
                                 "modulus": w.modulus, "scale": w.scale,
                                 "mean": float(np.nanmean(x)), "n": w.n})
            for lv in d["levels"]:
                x = d["shapes/indices"][d["valid"] & (d["meta/variant"] == v)
                                        & (d["meta/level"] == lv), cols.index(k)]
                w = _weibull_series(a, x, str(lv))
                if w is not None:
                    fits.append({"variant": v, "level": int(lv), "index": k,
                                 "modulus": w.modulus, "scale": w.scale,
                                 "mean": float(np.mean(x[np.isfinite(x)])), "n": w.n})
            a.set_title(f"{INDEX_LABELS[k]}, {v}", fontsize=9)
            a.set_xlabel(f"ln {INDEX_LABELS[k]}")
            a.set_ylabel("ln ln(1/P)")
            if a.get_legend_handles_labels()[0]:
                a.legend(fontsize=6)
    fig.suptitle("Fig. 4: shape indices per number of surface triangles (valid surfaces)",
                 fontsize=9)
    return _save(fig, plt, path), fits


def _centres(bins: np.ndarray) -> np.ndarray:
    return 0.5 * (bins[1:] + bins[:-1])


def quality_metrics(area_pdf, height_pdf, valence, area_bins, height_bins) -> dict:
    """Scalar mesh quality from the stored distributions (bin centres stand for the values).

    area_pdf (B,), height_pdf (B,) densities on their bins; valence (16,) counts.
    Returns nA_std = sqrt(Σ p (c − 1)² Δ) (spread of the element areas about their mean),
    nH_dev = Σ p |c − 1| Δ (mean distance from the equilateral n_H = 1) and valence6
    (share of vertices of valence 6). Smaller nA_std and nH_dev, larger valence6: better.
    """
    ca, ch = _centres(area_bins), _centres(height_bins)
    da, dh = np.diff(area_bins), np.diff(height_bins)
    vs = float(np.sum(valence))
    return {"nA_std": float(np.sqrt(np.nansum(area_pdf * (ca - 1.0) ** 2 * da))),
            "nH_dev": float(np.nansum(height_pdf * np.abs(ch - 1.0) * dh)),
            "valence6": float(valence[6] / vs) if vs else float("nan")}


def mesh_quality(d: dict) -> list[dict]:
    """Per source (variant × level over valid surfaces, and "marching cubes" over the
    grains when the file has their distributions): mean PDFs, valence and metrics."""
    from ..campaign.store import AREA_BINS, HEIGHT_BINS

    rows = []
    for v in d["variants"]:
        for lv in d["levels"]:
            sel = d["valid"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)
            if not sel.any():
                continue
            pa = _nanmean(d["meshes/area_pdf"][sel])
            ph = _nanmean(d["meshes/height_pdf"][sel])
            h = d["meshes/valence_hist"][sel].sum(0).astype(float)
            rows.append({"source": v, "level": int(lv), "n": int(sel.sum()), "area_pdf": pa,
                         "height_pdf": ph, "valence": h,
                         **quality_metrics(pa, ph, h, AREA_BINS, HEIGHT_BINS)})
    if "grains/area_pdf" in d:
        sel = np.isfinite(d["grains/area_pdf"]).all(axis=1)
        if sel.any():
            pa = _nanmean(d["grains/area_pdf"][sel])
            ph = _nanmean(d["grains/height_pdf"][sel])
            h = d["grains/valence_hist"][sel].sum(0).astype(float)
            rows.append({"source": "marching cubes", "level": None, "n": int(sel.sum()),
                         "area_pdf": pa, "height_pdf": ph, "valence": h,
                         **quality_metrics(pa, ph, h, AREA_BINS, HEIGHT_BINS)})
    return rows


def plot_fig5(d: dict, path: Path) -> tuple[Path, list[dict]]:
    """Fig. 5: PDFs of n_A and n_H and the valence distribution per source."""
    from ..campaign.store import AREA_BINS, HEIGHT_BINS

    plt = _plt()
    rows = mesh_quality(d)
    fig, ax = plt.subplots(1, 3, figsize=(10, 2.9), squeeze=False)
    styles = ("-", "--", ":", "-.")
    colour = {v: f"C{i}" for i, v in enumerate(d["variants"])}
    colour["marching cubes"] = "k"
    for r in rows:
        ls = styles[d["levels"].index(r["level"]) % 4] if r["level"] is not None else "-"
        lab = r["source"] if r["level"] is None else f"{r['source']} {r['level']}"
        kw = {"color": colour[r["source"]], "ls": ls, "lw": 1.0}
        ax[0, 0].plot(_centres(AREA_BINS), r["area_pdf"], label=lab, **kw)
        ax[0, 1].plot(_centres(HEIGHT_BINS), r["height_pdf"], label=lab, **kw)
        h = r["valence"]
        ax[0, 2].plot(np.arange(h.size), h / max(h.sum(), 1), marker="o", ms=3, label=lab, **kw)
    for a, t, xl in zip(ax[0], ("n_A", "n_H", "valence"),
                        ("n_A = A / mean A", "n_H = √3 e_min² / 4A", "vertex valence"),
                        strict=True):
        a.set_title(t, fontsize=9)
        a.set_xlabel(xl)
        a.set_ylabel("PDF" if t != "valence" else "fraction of vertices")
    ax[0, 0].set_xlim(0, 3)
    ax[0, 1].set_xlim(0, 3)
    ax[0, 2].set_xlim(2, 10)
    if rows:
        ax[0, 2].legend(fontsize=6)
    if not any(r["source"] == "marching cubes" for r in rows):
        ax[0, 0].text(0.98, 0.95, "marching cubes: not in this file", ha="right", va="top",
                      fontsize=7, color="C3", transform=ax[0, 0].transAxes)
    fig.suptitle("Fig. 5: surface-mesh quality (valid surfaces)", fontsize=9)
    return _save(fig, plt, path), rows


def nominal_level(n_triangles: int) -> int:
    """The geodesic size 20·4^k nearest (in log) to a count of surface triangles."""
    k = max(0, round(math.log(max(n_triangles, 1) / 20.0, 4)))
    return int(20 * 4**k)


def crush_label(cd) -> str:
    """"≈320 (318 tri), <law>, <nm>/step" for a crush directory with its fields read."""
    s = cd.summary
    law = s.get("cohesive_law", {}).get("law", "") if isinstance(s.get("cohesive_law"),
                                                                  dict) else ""
    step = s.get("platen_step_m")
    parts = [f"≈{nominal_level(cd.n_surface_triangles)} ({cd.n_surface_triangles} tri)"]
    if law:
        parts.append(str(law))
    if step:
        parts.append(f"{step * 1e9:g} nm/step")
    return ", ".join(parts)


def plot_fig6(spheres: list, path: Path) -> Path:
    """Fig. 6: force [N] against platen displacement [mm] of the sphere per mesh size.

    ``spheres``: :class:`~hpcfdem.report.crush_dirs.CrushDir` with fields, any order.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    for cd in sorted(spheres, key=lambda c: c.n_surface_triangles):
        ax.plot(cd.disp * 1e3, cd.force, lw=0.9, label=crush_label(cd))
    ax.set_xlabel("displacement [mm]")
    ax.set_ylabel("load [N]")
    ax.set_title("Fig. 6: 1 mm sphere, per surface mesh size", fontsize=9)
    ax.legend(fontsize=6)
    return _save(fig, plt, path)


def raw_curve(d: dict, r: int) -> tuple[np.ndarray, np.ndarray]:
    """The stored raw (displacement [m], force [N]) series of task row ``r``."""
    x, f = d["crush/raw_disp"][r], d["crush/raw_force"][r]
    keep = np.isfinite(x) & np.isfinite(f)
    return x[keep], f[keep]


def pick_grain(d: dict, name: str | None = None) -> int | None:
    """Grain index of Fig. 7: ``name``, else the first grain crushed at every level in
    both variants, else the one with the most finished crushes (None: no crush)."""
    gi, ok = d["meta/grain_index"], d["ok"]
    if name is not None:
        rows = np.flatnonzero(d["meta/grain"] == name)
        return int(gi[rows[0]]) if rows.size else None
    full = len(d["variants"]) * len(d["levels"])
    counts = {int(g): int(np.sum(ok & (gi == g))) for g in np.unique(gi[ok])}
    if not counts:
        return None
    best = [g for g in sorted(counts) if counts[g] == full]
    return best[0] if best else max(sorted(counts), key=counts.get)


def plot_fig7(d: dict, path: Path, grain: str | None = None) -> tuple[Path, str | None]:
    """Fig. 7: load–displacement of one grain per level, one panel per variant."""
    plt = _plt()
    g = pick_grain(d, grain)
    V = len(d["variants"])
    fig, ax = plt.subplots(1, V, figsize=(4.4 * V, 3.3), squeeze=False, sharey=True)
    name = None
    for i, v in enumerate(d["variants"]):
        a = ax[0, i]
        if g is not None:
            name = d["meta/grain"][d["meta/grain_index"] == g][0]
            for lv in d["levels"]:
                rows = np.flatnonzero(d["ok"] & (d["meta/grain_index"] == g)
                                      & (d["meta/variant"] == v) & (d["meta/level"] == lv))
                if rows.size:
                    x, f = raw_curve(d, rows[0])
                    a.plot(x * 1e3, f, lw=0.8, label=f"{lv} triangles")
        a.set_title(f"Fig. 7: {name or 'no crushed grain'}, {v}", fontsize=9)
        a.set_xlabel("displacement [mm]")
        a.set_ylabel("load [N]")
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    return _save(fig, plt, path), name


def fluctuation(disp: np.ndarray, force: np.ndarray) -> float:
    """Excess variation of the force before its peak: Σ|ΔF| / (F_peak − F_0) − 1 over the
    samples up to the peak (0 for a monotone rise, dimensionless). NaN when F_peak ≤ F_0."""
    if len(force) < 3:
        return float("nan")
    k = int(np.argmax(force))
    rise = float(force[k] - force[0])
    if rise <= 0:
        return float("nan")
    return float(np.sum(np.abs(np.diff(force[: k + 1]))) / rise - 1.0)


def plot_strength(d: dict, path: Path) -> tuple[Path, list[dict]]:
    """Weibull plot of σ = F_peak/d² [MPa] per variant (panels) and level (series), with
    McDowell's 1 mm quartz (m = 3.3, mean 59 N over (1 mm)²) as a dashed line.

    Returns the fits: variant, level, modulus, scale_MPa, mean_force_N, n.
    """
    plt = _plt()
    V = len(d["variants"])
    fig, ax = plt.subplots(1, V, figsize=(4.4 * V, 3.4), squeeze=False, sharey=True)
    sigma = d["crush:strength_Pa"] / 1e6
    fits = []
    s0 = mcdowell_scale_Pa() / 1e6
    for i, v in enumerate(d["variants"]):
        a = ax[0, i]
        for lv in d["levels"]:
            sel = d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)
            w = _weibull_series(a, sigma[sel], f"{lv} tri")
            if w is not None:
                fits.append({"variant": v, "level": int(lv), "modulus": w.modulus,
                             "scale_MPa": w.scale, "r2": w.r2, "n": w.n,
                             "mean_force_N": float(np.nanmean(d["crush:peak_force_N"][sel]))})
        xx = np.log(s0) + np.linspace(-2.5, 1.5, 10) / MCDOWELL_MODULUS   # ln ln 1/P -2.5..1.5
        a.plot(xx, MCDOWELL_MODULUS * (xx - np.log(s0)), "k--", lw=0.9,
               label=f"McDowell m={MCDOWELL_MODULUS}, {MCDOWELL_MEAN_N:g} N")
        a.set_title(f"crushing strength σ = F/d², {v}", fontsize=9)
        a.set_xlabel("ln σ [MPa]")
        a.set_ylabel("ln ln(1/P_s)")
        a.legend(fontsize=6)
    return _save(fig, plt, path), fits


def size_effect(d: dict) -> list[dict]:
    """Mean peak force and strength per variant × level × size of the valid crushes.

    Rows: variant, level, size_m [m], n (crushes), mean_peak_N, mean_strength_Pa
    (σ = F/d², d the initial platen gap) and mcdowell_N (McDowell's mean at that size,
    :data:`MCDOWELL_SIZE_MEANS`, NaN at other sizes).
    """
    known = dict(MCDOWELL_SIZE_MEANS)
    rows = []
    ok = d["ok_all_sizes"] & _valid_any_size(d)
    for v in d["variants"]:
        for lv in d["levels"]:
            for size in d["sizes_m"]:
                sel = (ok & (d["meta/variant"] == v) & (d["meta/level"] == lv)
                       & np.isclose(d["meta/size_m"], size))
                f = d["crush:peak_force_N"][sel]
                st = d["crush:strength_Pa"][sel]
                good = np.isfinite(f)
                if not good.any():
                    continue
                mc = next((n for s_, n in known.items() if math.isclose(s_, size)), math.nan)
                rows.append({"variant": v, "level": int(lv), "size_m": float(size),
                             "n": int(good.sum()), "mean_peak_N": float(f[good].mean()),
                             "mean_strength_Pa": float(np.nanmean(st[good])),
                             "mcdowell_N": mc})
    return rows


def _valid_any_size(d: dict) -> np.ndarray:
    """(T,) bool: the task's SH surface was not found invalid (any size)."""
    if "shapes/valid" in d:
        return np.asarray(d["shapes/valid"]) != 0
    return np.ones(d["meta/done"].shape, bool)


def plot_size_effect(d: dict, path) -> tuple[Path, list[dict]]:
    """Mean peak force against grain size per variant and level (log–log), with
    McDowell's means and the line F ∝ d² of a size-independent strength through the
    1 mm value. Returns (path, :func:`size_effect` rows)."""
    plt = _plt()
    rows = size_effect(d)
    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    for k, v in enumerate(d["variants"]):
        for j, lv in enumerate(d["levels"]):
            rr = [r for r in rows if r["variant"] == v and r["level"] == lv]
            if not rr:
                continue
            ax.plot([r["size_m"] * 1e3 for r in rr], [r["mean_peak_N"] for r in rr],
                    ["o-", "s--", "^-.", "d:"][j % 4], color=f"C{k}", ms=4,
                    label=f"{v}, {lv} tri")
    xs = np.array([s for s, _ in MCDOWELL_SIZE_MEANS])
    ax.plot(xs * 1e3, [n for _, n in MCDOWELL_SIZE_MEANS], "k*", ms=9, label="McDowell")
    ax.plot(xs * 1e3, MCDOWELL_MEAN_N * (xs / 1e-3) ** 2, "k:", lw=0.8,
            label="F ∝ d² (no size effect)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("grain size d [mm]")
    ax.set_ylabel("mean peak force [N]")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path), rows

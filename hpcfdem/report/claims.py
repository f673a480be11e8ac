"""The study's claims against what one campaign file measured: the table of results.md.

Each claim of Wei, Zhao & Gan (2022) gets one row: the claim, the measured figures, and a
verdict from :data:`VERDICTS`. A verdict compares the measurement with the criterion
written beside the claim (:data:`CRITERIA`); several sub-measurements (variants, levels)
that all agree give "supports" or "contradicts", disagreeing ones "partly", and a claim
whose data the file does not hold is "not measured in this file" with what is missing.
Shape statistics count valid surfaces only, crush statistics finished crushes only.

Public
------
VERDICTS, CRITERIA                 the verdict words; claim key → criterion text
judge(holds)                       list of True / False / None (partly) → verdict
claims_table(d, spheres, fields, ctx) -> list[dict]   claim, measured, verdict, key
counts_table(d) -> list[dict]      tasks / valid / excluded / crushed per variant × level
"""

from __future__ import annotations

import warnings

import numpy as np

from .study import (
    INDEX_KEYS,
    INDEX_LABELS,
    datasets_of,
    fluctuation,
    mesh_quality,
    nmax_errors,
    raw_curve,
)

SUPPORTS, CONTRADICTS, PARTLY = "supports", "contradicts", "partly"
NOT_MEASURED = "not measured in this file"
VERDICTS = (SUPPORTS, CONTRADICTS, PARTLY, NOT_MEASURED)
STUDY_PEAK_N = 55.0        # the study's peak force [N]
PEAK_TOLERANCE = 0.2       # "≈": within ±20 %

CRITERIA = {
    "ar5": "mean relative error of Ar < 5 % at nmax = 5, each variant and data set",
    "rest10": "worst mean relative error of R, S, CX < 5 % at nmax = 10, each variant and "
              "data set",
    "all15": "worst mean relative error of Ar, R, S, CX < 3 % at nmax = 15, each variant "
             "and data set",
    "bumps": "on non-star grains, spherical SH has more invalid surfaces than Cartesian "
             "and a larger median max distance / d_eq (valid pairs of the same grain and "
             "level)",
    "quality_sc": "spherical SH has a smaller std of n_A and a smaller mean |n_H − 1| than "
                  "Cartesian SH, at every level",
    "quality_mc": "both SH variants have a smaller std of n_A and mean |n_H − 1| than the "
                  "marching-cubes sources",
    "round320": "mean roundness at 320 triangles above the reference (the source surfaces, "
                "else the finest level) by more than 5 % (0..5 %: partly), same grains",
    "round1280": "mean roundness at 1280 and 5120 triangles within 2 %, same grains",
    "stiff_grains": "median initial stiffness falls from each level to the next finer one, "
                    "each variant",
    "stiff_sphere": "initial stiffness of the sphere falls with each finer mesh",
    "peak_grains": f"median peak force within ±{PEAK_TOLERANCE:.0%} of {STUDY_PEAK_N:g} N "
                   "at the finest level, each variant",
    "peak_sphere": f"peak force of each sphere mesh within ±{PEAK_TOLERANCE:.0%} of "
                   f"{STUDY_PEAK_N:g} N",
    "fracture": "median number of fragments (and failed faces of the rendered meshes) "
                "smaller at the coarsest level than at the finest (equal: partly)",
    "fluct": "median over grains of (Cartesian − spherical) excess force variation before "
             "the peak is positive, at every level",
}


def judge(holds) -> str:
    """Verdict of sub-measurements: True holds, False contradicts, None partly."""
    holds = list(holds)
    if not holds:
        return NOT_MEASURED
    if all(h is True for h in holds):
        return SUPPORTS
    if all(h is False for h in holds):
        return CONTRADICTS
    return PARTLY


def _pct(x) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"


def _median(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def _row(key: str, claim: str, measured: str, verdict: str) -> dict:
    return {"key": key, "claim": claim, "measured": measured, "verdict": verdict,
            "criterion": CRITERIA[key]}


def counts_table(d: dict) -> list[dict]:
    """Per variant × level: tasks, finished, valid surfaces, invalid surfaces (excluded),
    not validated (the task failed before the surface check), crushed ok."""
    rows = []
    done = d["meta/done"] == 1
    for v in d["variants"]:
        for lv in d["levels"]:
            sel = (d["meta/variant"] == v) & (d["meta/level"] == lv)
            rows.append({
                "variant": v, "level": int(lv), "tasks": int(sel.sum()),
                "finished": int((sel & done).sum()), "valid": int((sel & d["valid"]).sum()),
                "invalid": int((sel & done & d["valid_known"] & ~d["valid"]).sum()),
                "not_validated": int((sel & done & ~d["valid_known"]).sum()),
                "crushed": int((sel & d["ok"]).sum())})
    return rows


def _nmax_rows(d: dict) -> list[dict]:
    ne = nmax_errors(d)
    claims = (("ar5", "Ar within 5 % at nmax = 5", 5, ("aspect_ratio",), 0.05),
              ("rest10", "R, S, CX within 5 % at nmax ≈ 10", 10,
               ("roundness", "sphericity", "convexity"), 0.05),
              ("all15", "all indices < 3 % at nmax = 15", 15, INDEX_KEYS, 0.03))
    out = []
    for key, claim, n, keys, tol in claims:
        if ne["method"] != "indices":
            what = {"rms:truncation": "it holds the rms distance of truncations of the nmax "
                                  "fit, not the indices of a refit at each nmax",
                    "rms:refit": "it holds the rms distance of the refits at each nmax, not "
                             "their indices", None: "it holds no error against nmax"}.get(
                ne["method"], f"it holds the rms distance ({ne['method']}), not the indices")
            if ne["method"] and n in ne["degrees"]:
                k = int(np.flatnonzero(ne["degrees"] == n)[0])
                at = ", ".join(f"{v} {_pct(e['rms_dist'][k])}" for v, e in ne["errors"].items())
                what += f" (rms distance / d_eq at n = {n}: {at})"
            out.append(_row(key, claim, what, NOT_MEASURED))
            continue
        if n not in ne["degrees"]:
            out.append(_row(key, claim, f"the file's refits stop at nmax = "
                            f"{int(ne['degrees'].max())}", NOT_MEASURED))
            continue
        k = int(np.flatnonzero(ne["degrees"] == n)[0])
        parts, holds = [], []
        # judged per data set (real sands and fragments differ), each variant
        sets = datasets_of(d)
        for ds in sets:
            nd = nmax_errors(d, ds) if len(sets) > 1 else ne
            for v, errs in nd["errors"].items():
                e = {kk: errs[kk][k] for kk in keys}
                worst = max(e, key=lambda kk: e[kk] if np.isfinite(e[kk]) else -1.0)
                if not nd["n"].get(v) or not np.isfinite(e[worst]):
                    continue
                where = f"{ds} {v}" if len(sets) > 1 else v
                parts.append(f"{where}: {_pct(e[worst])} ({INDEX_LABELS[worst]}, "
                             f"{nd['n'][v]} grains)")
                holds.append(bool(e[worst] < tol))
        out.append(_row(key, claim, "; ".join(parts) or "no valid refit", judge(holds)))
    return out


def _paired(d: dict, values: np.ndarray, mask: np.ndarray, a: tuple, b: tuple):
    """Values of rows matching ``a`` and ``b`` for the same grain: a = (variant, level)."""
    out = []
    gi = d["meta/grain_index"]
    for g in np.unique(gi[mask]):
        ra = np.flatnonzero(mask & (gi == g) & (d["meta/variant"] == a[0])
                            & (d["meta/level"] == a[1]))
        rb = np.flatnonzero(mask & (gi == g) & (d["meta/variant"] == b[0])
                            & (d["meta/level"] == b[1]))
        if ra.size and rb.size and np.isfinite(values[ra[0]]) and np.isfinite(values[rb[0]]):
            out.append((values[ra[0]], values[rb[0]]))
    return np.array(out).reshape(-1, 2)


def _bumps_row(d: dict) -> dict:
    claim = "spherical SH makes bumps on non-star fragments"
    done = d["meta/done"] == 1
    nonstar = done & (d["shapes/star_shaped"] == 0)
    if not nonstar.any() or not {"spherical", "cartesian"} <= set(d["variants"]):
        return _row("bumps", claim, "no non-star grain with both variants in this file",
                    NOT_MEASURED)
    known = nonstar & d["valid_known"]
    frac, parts = {}, []
    for v in ("spherical", "cartesian"):
        s = known & (d["meta/variant"] == v)
        frac[v] = float(np.sum(s & ~d["valid"]) / max(s.sum(), 1))
        parts.append(f"{v} invalid {int(np.sum(s & ~d['valid']))}/{int(s.sum())}")
    holds = [frac["spherical"] > frac["cartesian"]]
    md = d["shapes/fit"][:, d["shapes/fit@columns"].index("max_dist")]
    pairs = np.concatenate([_paired(d, md, nonstar & d["valid"], ("spherical", lv),
                                    ("cartesian", lv)) for lv in d["levels"]])
    if len(pairs):
        sph, car = _median(pairs[:, 0]), _median(pairs[:, 1])
        parts.append(f"median max distance / d_eq {_pct(sph)} spherical vs {_pct(car)} "
                     f"Cartesian ({len(pairs)} valid pairs)")
        holds.append(bool(sph > car))
    n_grains = len(np.unique(d["meta/grain_index"][nonstar]))
    return _row("bumps", claim, f"{n_grains} non-star grains: " + "; ".join(parts),
                judge(holds))


def _quality_rows(d: dict) -> list[dict]:
    q = mesh_quality(d)
    by = {(r["source"], r["level"]): r for r in q}
    fmt = "std n_A {nA_std:.3f}, mean |n_H−1| {nH_dev:.3f}"
    holds, parts = [], []
    for lv in d["levels"]:
        s, c = by.get(("spherical", lv)), by.get(("cartesian", lv))
        if s and c:
            holds += [s["nA_std"] < c["nA_std"], s["nH_dev"] < c["nH_dev"]]
            parts.append(f"{lv}: spherical {fmt.format(**s)}; Cartesian {fmt.format(**c)}")
    out = [_row("quality_sc", "spherical-SH surface meshes are better than Cartesian",
                "; ".join(parts) or "no level with valid surfaces of both variants",
                judge(holds))]
    mc = by.get(("marching cubes", None))
    claim = "both SH variants mesh better than marching cubes"
    if mc is None:
        out.append(_row("quality_mc", claim, "the file holds no mesh-quality distributions "
                        "of the source (marching-cubes) surfaces", NOT_MEASURED))
    else:
        holds = [r[m] < mc[m] for r in q if r["source"] != "marching cubes"
                 for m in ("nA_std", "nH_dev")]
        out.append(_row("quality_mc", claim, f"marching cubes {fmt.format(**mc)} "
                        f"({mc['n']} grains); SH as above", judge(holds)))
    return out


def _roundness_rows(d: dict) -> list[dict]:
    R = d["shapes/indices"][:, d["shapes/indices@columns"].index("roundness")]
    gi = d["meta/grain_index"]
    levels = sorted(d["levels"])
    ref_orig = ("grains/indices" in d)
    out = []
    claim = "320 triangles inflate roundness"
    parts, holds = [], []
    if 320 in levels and (ref_orig or levels[-1] > 320):
        for v in d["variants"]:
            s320 = d["valid"] & (d["meta/variant"] == v) & (d["meta/level"] == 320)
            if ref_orig:
                g = gi[s320]
                ref = d["grains/indices"][g, d["grains/indices@columns"].index("roundness")]
                pairs = np.stack([R[s320], ref], axis=1)
                pairs = pairs[np.isfinite(pairs).all(axis=1)]
                what = "the source surfaces"
            else:
                pairs = _paired(d, R, d["valid"], (v, 320), (v, levels[-1]))
                what = f"{levels[-1]} triangles"
            if not len(pairs):
                continue
            rel = pairs[:, 0].mean() / pairs[:, 1].mean() - 1.0
            parts.append(f"{v}: mean R {pairs[:, 0].mean():.3f} vs {pairs[:, 1].mean():.3f} "
                         f"at {what} ({100 * rel:+.1f} %, {len(pairs)} grains)")
            holds.append(True if rel > 0.05 else (None if rel > 0 else False))
    out.append(_row("round320", claim, "; ".join(parts) or
                    "the file lacks level 320 or a reference (source indices or a finer "
                    "level)", judge(holds)))
    claim = "roundness at 1280 triangles ≈ 5120"
    parts, holds = [], []
    if {1280, 5120} <= set(levels):
        for v in d["variants"]:
            pairs = _paired(d, R, d["valid"], (v, 1280), (v, 5120))
            if len(pairs):
                rel = pairs[:, 0].mean() / pairs[:, 1].mean() - 1.0
                parts.append(f"{v}: {100 * rel:+.1f} % ({len(pairs)} grains)")
                holds.append(bool(abs(rel) < 0.02))
    out.append(_row("round1280", claim, "; ".join(parts) or "the file lacks level 1280 or "
                    "5120 (or valid surfaces of the same grains at both)", judge(holds)))
    return out


def _trend_rows(d: dict, spheres: list, fields: list) -> list[dict]:
    out = []
    levels = sorted(d["levels"])
    k = d["crush:initial_stiffness_N_per_m"]
    parts, holds = [], []
    for v in d["variants"]:
        med = [_median(k[d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)])
               for lv in levels]
        fin = [(lv, m) for lv, m in zip(levels, med, strict=True) if np.isfinite(m)]
        if len(fin) >= 2:
            parts.append(f"{v}: " + ", ".join(f"{lv}: {m / 1e6:.3g} N/µm" for lv, m in fin))
            holds += [b[1] < a[1] for a, b in zip(fin, fin[1:], strict=False)]
    out.append(_row("stiff_grains", "more surface elements → lower initial stiffness "
                    "(grains)", "; ".join(parts) or "fewer than two levels with finished "
                    "crushes", judge(holds)))
    sp = sorted(spheres, key=lambda c: c.n_surface_triangles)
    ks = [(c.n_surface_triangles, c.summary.get("initial_stiffness_N_per_m", np.nan))
          for c in sp]
    out.append(_row("stiff_sphere", "more surface elements → lower initial stiffness "
                    "(1 mm sphere)", ", ".join(f"{n} tri: {x / 1e6:.3g} N/µm" for n, x in ks)
                    if len(ks) >= 2 else "no sphere crushes given (--spheres)",
                    judge([b[1] < a[1] for a, b in zip(ks, ks[1:], strict=False)])))
    f = d["crush:peak_force_N"]
    parts, holds = [], []
    for v in d["variants"]:
        for lv in levels[::-1]:
            sel = d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)
            m = _median(f[sel])
            if np.isfinite(m):
                parts.append(f"{v} at {lv}: median {m:.1f} N ({int(sel.sum())} grains)")
                holds.append(bool(abs(m / STUDY_PEAK_N - 1.0) <= PEAK_TOLERANCE))
                break
    out.append(_row("peak_grains", "peak force ≈ 55 N (grains)",
                    "; ".join(parts) or "no finished crush", judge(holds)))
    pk = [(c.n_surface_triangles, c.summary.get("peak_force_N", np.nan)) for c in sp]
    out.append(_row("peak_sphere", "peak force ≈ 55 N (1 mm sphere)",
                    ", ".join(f"{n} tri: {x:.1f} N" for n, x in pk) if pk
                    else "no sphere crushes given (--spheres)",
                    judge([bool(abs(x / STUDY_PEAK_N - 1) <= PEAK_TOLERANCE) for _, x in pk])))
    nf = d["crush:n_fragments"]
    parts, holds = [], []
    if len(levels) >= 2:
        for v in d["variants"]:
            lo, hi = (_median(nf[d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)])
                      for lv in (levels[0], levels[-1]))
            if np.isfinite(lo) and np.isfinite(hi):
                parts.append(f"{v}: median fragments {lo:g} at {levels[0]}, {hi:g} at "
                             f"{levels[-1]}")
                holds.append(True if lo < hi else (None if lo == hi else False))
    fl = sorted(fields, key=lambda c: c.n_surface_triangles)
    if len(fl) >= 2:
        fi = [(c.n_surface_triangles, c.summary.get("failed_interfaces", np.nan)) for c in fl]
        parts.append("rendered meshes: " + ", ".join(f"{n} tri: {x} failed faces"
                                                     for n, x in fi))
        holds.append(True if fi[0][1] < fi[-1][1] else (None if fi[0][1] == fi[-1][1]
                                                        else False))
    out.append(_row("fracture", "fewer elements → simpler fracture", "; ".join(parts)
                    or "fewer than two levels with finished crushes", judge(holds)))
    return out


def _fluct_row(d: dict) -> dict:
    claim = "Cartesian meshes → more fluctuation before the peak"
    if not {"spherical", "cartesian"} <= set(d["variants"]):
        return _row("fluct", claim, "the file holds one variant only", NOT_MEASURED)
    fl = np.full(len(d["ok"]), np.nan)
    for r in np.flatnonzero(d["ok"]):
        fl[r] = fluctuation(*raw_curve(d, r))
    parts, holds = [], []
    for lv in sorted(d["levels"]):
        pairs = _paired(d, fl, d["ok"], ("cartesian", lv), ("spherical", lv))
        if len(pairs):
            diff = _median(pairs[:, 0] - pairs[:, 1])
            parts.append(f"{lv}: median Cartesian − spherical {diff:+.3g} (medians "
                         f"{_median(pairs[:, 0]):.3g} / {_median(pairs[:, 1]):.3g}, "
                         f"{len(pairs)} grains)")
            holds.append(bool(diff > 0))
    return _row("fluct", claim, "; ".join(parts) or "no grain crushed in both variants at "
                "one level", judge(holds))


def claims_table(d: dict, spheres: list | None = None, fields: list | None = None) -> list:
    """Every claim of the study with the measured figures and the verdict.

    ``d`` from :func:`hpcfdem.report.campaign.load`; ``spheres`` and ``fields``:
    :class:`~hpcfdem.report.crush_dirs.CrushDir` (with fields) of the sphere crushes and
    of the rendered grain crushes. Rows: key, claim, measured, verdict, criterion.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return [*_nmax_rows(d), _bumps_row(d), *_quality_rows(d), *_roundness_rows(d),
                *_trend_rows(d, spheres or [], fields or []), _fluct_row(d)]

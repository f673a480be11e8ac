"""``hpcfdem report campaign FILE --out DIR``: the study's figures, results.md, summary.

One command regenerates every figure and the claims table from one campaign file::

    hpcfdem report campaign FILE --out DIR [--results docs/results.md]
        [--spheres DIR ...] [--fields DIR ...] [--grain NAME]

Figures (small PNGs, matplotlib Agg) in ``DIR``:

* ``fig3_error_vs_nmax.png``  :func:`hpcfdem.report.study.plot_fig3` (or its fallback)
* ``fig4_weibull_indices.png``  :func:`hpcfdem.report.study.plot_fig4`
* ``fig5_mesh_quality.png``   :func:`hpcfdem.report.study.plot_fig5`
* ``fig6_sphere_curves.png``  :func:`hpcfdem.report.study.plot_fig6` (with ``--spheres``:
  ``hpcfdem crush`` output directories of the 1 mm sphere, one per mesh)
* ``fig7_grain_curves.png``   :func:`hpcfdem.report.study.plot_fig7` (``--grain`` or the
  first grain crushed at every level in both variants)
* ``fig8_fields.png``         :func:`hpcfdem.report.render.plot_fig8` (with ``--fields``:
  crush output directories of one grain per level, or the directories a campaign file
  names in ``meta/fields_dir``)
* ``strength_weibull.png``    :func:`hpcfdem.report.study.plot_strength`
* ``curves.png``, ``fragments_vs_level.png``, ``peak_force_vs_level.png``: every crushed
  grain per variant and level

``results.md`` (``--results``, default ``DIR/results.md``): the surfaces counted, the
claims table of :mod:`hpcfdem.report.claims`, McDowell's reference, the figures and the
datasets this file lacks (:mod:`hpcfdem.report.results`). ``summary.md``: tasks done /
failed with the errors, runs, and **error against run time per mesh level** (per variant
and level, the median relative error of peak force and of initial stiffness against the
finest level of the same grain, beside the median task and crush wall times).

Public
------
load(path)                        the campaign file as arrays (finished / valid rows flagged)
error_vs_time_table(data)         rows of the error-against-run-time table
make_report(path, out, ...) -> dict   every figure, results.md and summary.md
regenerate_command(...)           the command line that makes them again
register(subparsers)              ``hpcfdem report campaign``
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# optional datasets whose attributes name their columns or method (read when present)
_OPTIONAL_ATTRS = (("shapes/nmax_indices", "columns"), ("grains/indices", "columns"),
                   ("shapes/nmax_indices", "method"), ("shapes/nmax_rms_dist", "method"))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _validity(d: dict) -> tuple[np.ndarray, np.ndarray]:
    """(known, valid) (T,) bool of the finished tasks' SH surfaces: ``shapes/valid``
    (1 valid, 0 invalid, −1 not checked), and for rows it does not give, the ``valid``
    field of ``shapes/stats_json``."""
    done = d["meta/done"] == 1
    v = np.asarray(d.get("shapes/valid", np.full(done.shape, -1)))
    known, valid = v >= 0, v == 1
    for r, text in enumerate(d["shapes/stats_json"]):
        if known[r]:
            continue
        try:
            st = json.loads(text) if text else {}
        except ValueError:
            st = {}
        if "valid" in st:
            known[r], valid[r] = True, bool(st["valid"])
    return done & known, done & valid


def load(path) -> dict:
    """Read the campaign file (:func:`hpcfdem.campaign.store.read_campaign`) and add
    ``ok`` (finished without error), ``valid_known`` / ``valid`` (the SH surface was
    checked / passed), ``variants``, ``levels``, named crush columns ``crush:<name>`` and
    the attributes of optional datasets (``<dataset>@columns``, ``<dataset>@method``)."""
    import h5py

    from ..campaign.store import CRUSH_COLUMNS, read_campaign
    from ..campaign.tasks import REFERENCE_SIZE_M

    d = read_campaign(path)
    # an optional dataset a stage never filled (e.g. no refits in a synthetic campaign)
    # is absent for the report: said "not in this file", never drawn from NaN
    for name in ("shapes/nmax_indices", "grains/indices", "grains/area_pdf",
                 "grains/height_pdf", "meta/fields_dir"):
        a = d.get(name)
        if a is not None and not (np.isfinite(a).any() if a.dtype.kind == "f"
                                  else (a != "").any()):
            del d[name]
    d["ok_all_sizes"] = (d["meta/done"] == 1) & (d["meta/status"] == 1)
    # with a size axis every other figure is the study's, of the 1 mm grains
    d["ok"] = d["ok_all_sizes"] & np.isclose(d["meta/size_m"], REFERENCE_SIZE_M)
    d["valid_known"], d["valid"] = _validity(d)
    d["valid"] &= np.isclose(d["meta/size_m"], REFERENCE_SIZE_M)
    d["sizes_m"] = tuple(sorted(set(np.round(d["meta/size_m"], 12).tolist())))
    cfg = d["attrs"]["config"]
    d["variants"] = tuple(cfg["shape"]["variants"])
    d["levels"] = tuple(cfg["shape"]["levels"])
    for i, c in enumerate(CRUSH_COLUMNS):
        d[f"crush:{c}"] = d["crush/summary"][:, i]
    with h5py.File(path, "r") as f:
        for name, attr in _OPTIONAL_ATTRS:
            if name in f and attr in f[name].attrs:
                val = f[name].attrs[attr]
                val = val.decode() if isinstance(val, bytes) else str(val)
                d[f"{name}@{attr}"] = tuple(json.loads(val)) if attr == "columns" else val
    return d


def _rel_to_finest(d: dict, key: str) -> np.ndarray:
    """|x − x_finest| / |x_finest| per task, against the same grain and variant."""
    x = d[f"crush:{key}"]
    out = np.full(x.shape, np.nan)
    finest = max(d["levels"])
    for r in np.flatnonzero(d["ok"]):
        ref = np.flatnonzero(d["ok"] & (d["meta/grain_index"] == d["meta/grain_index"][r])
                             & (d["meta/variant"] == d["meta/variant"][r])
                             & (d["meta/level"] == finest))
        if ref.size and x[ref[0]] != 0 and np.isfinite(x[ref[0]]):
            out[r] = abs(x[r] - x[ref[0]]) / abs(x[ref[0]])
    return out


def error_vs_time_table(d: dict) -> list[dict]:
    """Per variant and level: tasks, median peak force, stiffness, their median relative
    error against the finest level, and the median task / crush wall time [s]."""
    e_f = _rel_to_finest(d, "peak_force_N")
    e_k = _rel_to_finest(d, "initial_stiffness_N_per_m")
    rows = []
    for v in d["variants"]:
        for lv in d["levels"]:
            sel = d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)

            def med(a, sel=sel):
                a = a[sel]
                a = a[np.isfinite(a)]
                return float(np.median(a)) if a.size else float("nan")

            rows.append({
                "variant": v, "level": int(lv), "tasks": int(sel.sum()),
                "peak_force_N": med(d["crush:peak_force_N"]),
                "stiffness_N_per_m": med(d["crush:initial_stiffness_N_per_m"]),
                "peak_error": med(e_f), "stiffness_error": med(e_k),
                "fragments": med(d["crush:n_fragments"]),
                "task_wall_s": med(d["meta/wall_s"]), "crush_wall_s": med(d["meta/crush_s"]),
            })
    return rows


def _grid_axes(plt, nrows, ncols, w=3.2, h=2.6):
    fig, ax = plt.subplots(nrows, ncols, figsize=(w * ncols, h * nrows), squeeze=False)
    return fig, ax


def plot_curves(d: dict, path: Path) -> Path:
    """Force–displacement curves per variant (rows) and level (columns)."""
    plt = _plt()
    grid = d["crush/disp_grid"] * 1e3
    fig, ax = _grid_axes(plt, len(d["variants"]), len(d["levels"]))
    for i, v in enumerate(d["variants"]):
        for j, lv in enumerate(d["levels"]):
            a = ax[i, j]
            sel = np.flatnonzero(d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv))
            for r in sel:
                a.plot(grid, d["crush/force"][r], lw=0.6, alpha=0.5)
            if sel.size:
                with np.errstate(all="ignore"):
                    import warnings

                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", RuntimeWarning)
                        med = np.nanmedian(d["crush/force"][sel], axis=0)
                a.plot(grid, med, "k", lw=1.8, label="median")
                a.legend(fontsize=7)
            a.set_title(f"{v}, {lv} triangles ({sel.size})", fontsize=9)
            a.set_xlabel("platen displacement [mm]")
            a.set_ylabel("force [N]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_vs_level(d: dict, key: str, ylabel: str, path: Path, logy: bool = False) -> Path:
    """One crush quantity against level, per variant: every grain and the median."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.6, 3.4))
    for k, v in enumerate(d["variants"]):
        xs, meds = [], []
        for lv in d["levels"]:
            sel = d["ok"] & (d["meta/variant"] == v) & (d["meta/level"] == lv)
            y = d[f"crush:{key}"][sel]
            y = y[np.isfinite(y)]
            jitter = lv * (1 + 0.04 * (k - 0.5))
            ax.plot(np.full(y.size, jitter), y, ".", alpha=0.4, color=f"C{k}")
            if y.size:
                xs.append(jitter)
                meds.append(np.median(y))
        ax.plot(xs, meds, "o-", color=f"C{k}", label=f"{v} (median)")
    ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("surface triangles")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _fmt(x, f="{:.3g}"):
    return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f.format(x)


def _crush_dirs(paths, fields: bool) -> list:
    from .crush_dirs import read_crush_dir

    return [read_crush_dir(p, fields=fields) for p in paths]


def _campaign_fields_dirs(d: dict, path: Path) -> list[Path]:
    """Crush directories named by ``meta/fields_dir`` (relative to the file's folder)."""
    names = d.get("meta/fields_dir")
    if names is None:
        return []
    return [path.parent / n for n in np.asarray(names)[d["ok"]] if n]


def regenerate_command(path, out, spheres=(), fields=(), grain=None, results=None) -> str:
    """The ``hpcfdem report campaign`` command line of these arguments, as given."""
    parts = [f"hpcfdem report campaign {path}", f"--out {out}"]
    if results:
        parts.append(f"--results {results}")
    if spheres:
        parts.append("--spheres " + " ".join(map(str, spheres)))
    if fields:
        parts.append("--fields " + " ".join(map(str, fields)))
    if grain:
        parts.append(f"--grain {grain}")
    return " \\\n    ".join(parts)


def make_report(path, out, spheres=(), fields=(), grain: str | None = None,
                results=None) -> dict:
    """Write every figure, ``results.md`` and ``summary.md`` for the campaign file ``path``.

    ``out`` the figure folder; ``spheres`` / ``fields`` crush output directories (Fig. 6 /
    Fig. 8); ``grain`` the grain of Fig. 7; ``results`` the path of results.md (default
    ``out/results.md``). Returns the written files and counts.
    """
    from . import study
    from .claims import claims_table, counts_table
    from .render import plot_fig8
    from .results import write_results

    path, out = Path(path), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = load(path)
    sph = _crush_dirs(spheres, fields=True)
    fld = _crush_dirs(list(fields) or _campaign_fields_dirs(d, path), fields=True)
    p3, ne = study.plot_fig3(d, out / "fig3_error_vs_nmax.png")
    p4, _ = study.plot_fig4(d, out / "fig4_weibull_indices.png")
    p5, _ = study.plot_fig5(d, out / "fig5_mesh_quality.png")
    figs = {"fig3": p3, "fig4": p4, "fig5": p5}
    if sph:
        figs["fig6"] = study.plot_fig6(sph, out / "fig6_sphere_curves.png")
    figs["fig7"], grain_name = study.plot_fig7(d, out / "fig7_grain_curves.png", grain)
    if fld:
        figs["fig8"] = plot_fig8(fld, out / "fig8_fields.png")
    figs["strength"], fits = study.plot_strength(d, out / "strength_weibull.png")
    figs["curves"] = plot_curves(d, out / "curves.png")
    figs["fragments"] = plot_vs_level(d, "n_fragments", "fragments",
                                      out / "fragments_vs_level.png")
    figs["peak"] = plot_vs_level(d, "peak_force_N", "peak force [N]",
                                 out / "peak_force_vs_level.png")
    if len(d["sizes_m"]) > 1:
        figs["size"], size_rows = study.plot_size_effect(d, out / "size_effect.png")
    files = list(figs.values())
    claims = claims_table(d, sph, fld)
    res_path = Path(results) if results else out / "results.md"
    write_results(res_path, d, path, claims=claims, counts=counts_table(d), figures=figs,
                  strength_fits=fits, nmax=ne, grain=grain_name, spheres=sph, fields=fld,
                  command=regenerate_command(path, out, spheres, fields, grain, results))
    table = error_vs_time_table(d)
    a = d["attrs"]
    done, ok = int(d["meta/done"].sum()), int(d["ok"].sum())
    failed = np.flatnonzero((d["meta/done"] == 1) & (d["meta/status"] == 2))
    nonstar = int(np.sum(d["ok"] & (d["shapes/star_shaped"] == 0)
                         & (d["meta/variant"] == "spherical")))
    lines = [
        f"# Campaign `{a['name']}`", "",
        f"File `{path.name}`: {len(d['meta/done'])} tasks, {done} finished, {ok} ok, "
        f"{failed.size} failed, {len(d['meta/done']) - done} pending. "
        f"Code {a['hpcfdem_version']} at `{a['git_hash']}`, created {a['created_utc']}.",
        f"Spherical-SH tasks on non-star grains (run and flagged): {nonstar}.", "",
        "## Error against run time per mesh level", "",
        "Median over grains of |x_level − x_finest| / x_finest (same grain and variant; "
        f"finest = {max(d['levels'])} triangles), beside the median wall times.", "",
        "| variant | level | tasks | peak force [N] | peak error | stiffness [N/m] | "
        "stiffness error | fragments | task wall [s] | crush wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        lines.append(
            f"| {r['variant']} | {r['level']} | {r['tasks']} | {_fmt(r['peak_force_N'])} | "
            f"{_fmt(r['peak_error'], '{:.1%}')} | {_fmt(r['stiffness_N_per_m'])} | "
            f"{_fmt(r['stiffness_error'], '{:.1%}')} | {_fmt(r['fragments'])} | "
            f"{_fmt(r['task_wall_s'])} | {_fmt(r['crush_wall_s'])} |")
    if "size" in figs:
        lines += ["", "## Size effect", "",
                  "Mean peak force of the valid crushes per equivalent diameter, beside "
                  "McDowell's means for quartz sand.", "",
                  "| variant | level | size [mm] | crushes | mean peak [N] | mean σ = F/d² "
                  "[MPa] | McDowell [N] |", "|---|---|---|---|---|---|---|"]
        for r in size_rows:
            lines.append(f"| {r['variant']} | {r['level']} | {r['size_m'] * 1e3:g} | "
                         f"{r['n']} | {_fmt(r['mean_peak_N'])} | "
                         f"{_fmt(r['mean_strength_Pa'] / 1e6)} | {_fmt(r['mcdowell_N'])} |")
    lines += ["", f"The crushing-strength Weibull fits and the study's claims: "
              f"`{res_path.name}`."]
    runs = a.get("runs", [])
    if runs:
        lines += ["", "## Runs", "", "| # | ranks | policy | ran | wall [s] | imbalance | "
                  "efficiency |", "|---|---|---|---|---|---|---|"]
        for i, r in enumerate(runs):
            if r.get("status") == "started":       # killed or still running: no figures
                lines.append(f"| {i} | {r.get('ranks', '')} | {r.get('policy', '')} | "
                             f"stopped before its end (started {r.get('started_utc')}, "
                             f"code {str(r.get('git_hash'))[:10]}) | | | |")
                continue
            lines.append(f"| {i} | {r['ranks']} | {r['policy']} | {r['ran_now']} | "
                         f"{r['wall_s']} | {r['imbalance']:.1%} | {r['efficiency']:.1%} |")
    if failed.size:
        lines += ["", "## Failed tasks", ""]
        for r in failed[:50]:
            lines.append(f"- task {d['meta/task_index'][r]} ({d['meta/grain'][r]}, "
                         f"{d['meta/variant'][r]}, {d['meta/level'][r]}): "
                         f"{d['meta/error'][r]}")
    lines += ["", "## Figures", ""] + [f"- `{p.name}`" for p in files]
    md = out / "summary.md"
    md.write_text("\n".join(lines) + "\n")
    return {"summary": str(md), "results": str(res_path),
            "figures": [str(p) for p in files], "tasks_ok": ok, "failed": int(failed.size),
            "verdicts": {c["key"]: c["verdict"] for c in claims}}


def _run(args) -> int:
    print(json.dumps(make_report(args.file, args.out, spheres=args.spheres,
                                 fields=args.fields, grain=args.grain,
                                 results=args.results)))
    return 0


def register(sub) -> None:
    """Add ``hpcfdem report campaign``."""
    p = sub.add_parser("campaign", help="the study's figures, results.md and summary.md "
                                        "of a campaign file")
    p.add_argument("file", help="campaign HDF5 file")
    p.add_argument("--out", required=True, help="output folder of the figures")
    p.add_argument("--results", default=None,
                   help="path of the generated claims document (default OUT/results.md)")
    p.add_argument("--spheres", nargs="+", default=[], metavar="DIR",
                   help="`hpcfdem crush --out` directories of the 1 mm sphere, one per mesh "
                        "size (Fig. 6, and the sphere claims)")
    p.add_argument("--fields", nargs="+", default=[], metavar="DIR",
                   help="`hpcfdem crush --out` directories of one grain per level, rendered "
                        "in Fig. 8 (default: the file's meta/fields_dir, if any)")
    p.add_argument("--grain", default=None, help="grain of Fig. 7 (default: the first "
                                                 "grain crushed at every level, both variants)")
    p.set_defaults(func=_run)


register_campaign = register

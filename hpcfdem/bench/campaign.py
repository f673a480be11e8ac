"""``hpcfdem bench campaign``: campaign throughput on 1 and 2 ranks, and the projected
time of the full 1024-task campaign from the measured per-task costs.

The fixed reduced campaign: 2 grains (the first of ``lbs82`` and of ``frag46`` when the
data sets are installed, else 2 synthetic ellipsoids) × both SH variants × all four
levels (80, 320, 1280, 5120) = 16 tasks, the full shape stage and an FDEM crush cut to
``--steps`` platen steps. It runs once on one rank to compile the kernels (numba
cache), then under ``mpiexec -n R`` for each R of ``--ranks`` (the benchmark launches
mpiexec itself, one thread per rank); tasks/hour = finished tasks / driver wall time.
The machine's load average at the start is reported: on a shared machine the 2-rank
figure is only meaningful when the cores are otherwise idle.

``--measured FILE.h5`` runs nothing: it projects the 1024 tasks from the task times of a
real campaign (:func:`project_measured`), cell by cell, and names the cells it has not
measured yet.

Projection (from the 1-rank run's rows): for each variant and level the median of

    shape (without the SH fit) + tets + crush set-up + s_per_step · steps_full
    + extra_contact(level) · contact_fraction · steps_full

with steps_full = 0.06 mm / 2 nm = 30 000 and s_per_step the solver's measured time-loop
cost before any interface fails; the fragment-contact part comes from a probe (the same
grains at 80 and 320 triangles crushed over the full travel on one rank,
:func:`contact_model`) and is extrapolated to 1280 and 5120 as a power of the level.
One SH fit per grain and variant is added (median fit and parameterisation time). The
1024 task costs (128 grains) are scheduled largest-first on R workers (the driver's
rule) to give the projected wall time.
"""

from __future__ import annotations

import heapq
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

STEP_M = 2e-9
FULL_TRAVEL_M = 6e-5
PAPER_GRAINS = 128


def _job_toml(dataset_pairs: list[tuple[str, int]], steps: int, levels: list[int],
              overrides: tuple[str, ...] = ()) -> str:
    """A reduced campaign: crushes cut to ``steps`` platen steps of 2 nm (the scene's
    ``overrides`` apply, except the platen speed: the travel per step is what the short
    crushes measure the cost of)."""
    grains = ", ".join(f'{{dataset = "{d}", count = {n}}}' for d, n in dataset_pairs)
    over = ", ".join(json.dumps(o) for o in overrides)
    return (
        'name = "bench"\nstage = "full"\n'
        f"grains = [{grains}]\n"
        f"[shape]\nnmax = 15\nlevels = {levels}\n"
        f"[crush]\nmax_displacement_m = {steps * STEP_M!r}\noverrides = [{over}]\n"
        "[schedule]\nprogress_every_s = 1e9\n"
    )


def _launch(ranks: int, job: Path, out: Path, timeout: float) -> float:
    from .machine import mpiexec

    cmd, env = mpiexec(ranks)
    cmd += [sys.executable, "-m", "mpi4py", "-m", "hpcfdem.cli", "campaign", str(job),
           "--out", str(out), "--quiet"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    if r.returncode != 0:
        from ..errors import ParallelError

        raise ParallelError(f"bench campaign on {ranks} ranks failed: {r.stderr[-2000:]}")
    return time.perf_counter() - t0


def lpt_makespan(costs, workers: int) -> float:
    """Wall time of ``costs`` [s] dealt largest-first to the least-loaded of ``workers``."""
    heap = [0.0] * workers
    for c in sorted(costs, reverse=True):
        heapq.heappush(heap, heapq.heappop(heap) + c)
    return max(heap)


def _stats(data: dict, key: str) -> np.ndarray:
    return np.array([json.loads(s or "{}").get("crush", {}).get(key, np.nan)
                     for s in data["shapes/stats_json"]], dtype=float)


def contact_model(short: dict, probe: dict) -> dict:
    """Extra cost per step once fragment contact is on, from full-travel probe runs.

    For each probe task (full travel, levels 80 and 320): mean s/step m over N steps with
    contact from step n_c on, and the pre-contact s/step s0 of the same grain, variant
    and level from the short runs: m·N = s0·n_c + s1·(N − n_c), extra = s1 − s0. The
    extra cost is fitted as a power of the level, extra ∝ level^p, and the median
    fraction of steps with contact on is reported.
    """
    steps_p = probe["crush/summary"][:, 6]
    m = _stats(probe, "s_per_step")
    n_c = _stats(probe, "contact_on_step")
    s0_short = _stats(short, "s_per_step")
    extra, frac, lev = [], [], []
    for r in np.flatnonzero((probe["meta/done"] == 1) & (probe["meta/status"] == 1)):
        same = np.flatnonzero((short["meta/grain"] == probe["meta/grain"][r])
                              & (short["meta/variant"] == probe["meta/variant"][r])
                              & (short["meta/level"] == probe["meta/level"][r]))
        if not same.size or not n_c[r] > 0:
            continue
        N, s0 = steps_p[r], s0_short[same[0]]
        s1 = (m[r] * N - s0 * n_c[r]) / (N - n_c[r])
        extra.append(max(s1 - s0, 0.0))
        frac.append((N - n_c[r]) / N)
        lev.append(int(probe["meta/level"][r]))
    extra, lev = np.array(extra), np.array(lev)
    by = {int(lv): float(np.median(extra[lev == lv])) for lv in sorted(set(lev))}
    p = 1.0
    if len(by) >= 2 and min(by.values()) > 0:
        lo, hi = min(by), max(by)
        p = float(np.log(by[hi] / by[lo]) / np.log(hi / lo))
    return {"extra_s_per_step": by, "exponent": round(p, 3),
            "contact_fraction": float(np.median(frac)) if frac else 0.0,
            "probe_tasks": len(extra)}


def project(data: dict, n_grains: int = PAPER_GRAINS, ranks=(1, 2),
            contact: dict | None = None, speed: float = 0.0) -> dict:
    """Projected cost of the full campaign from a finished campaign file's rows.

    ``data`` from :func:`hpcfdem.campaign.store.read_campaign` (short crushes);
    ``contact`` from :func:`contact_model` adds the fragment-contact cost
    extra(level) · contact_fraction · steps_full, extra(level) = extra(ref) ·
    (level/ref)^p. ``speed`` [m/s] > 0: the full crush runs at that platen speed, so
    steps_full = 0.06 mm / (speed · dt) with each task's own stable dt; 0: the study's
    2 nm per step. Returns per-task medians [s] by variant and level, the fit cost per
    grain and variant, the serial total and the largest-first makespan per rank count [h].
    """
    from ..campaign.store import FIT_COLUMNS, column

    ok = (data["meta/done"] == 1) & (data["meta/status"] == 1)
    var, lev = data["meta/variant"], data["meta/level"]
    fit_s = (data["shapes/fit"][:, FIT_COLUMNS.index("fit_time_s")]
             + data["shapes/fit"][:, FIT_COLUMNS.index("param_time_s")])
    steps = column(data, "crush/summary", "steps")
    s_step = _stats(data, "s_per_step")
    reused = data["meta/fit_reused"] == 1
    shape_wo_fit = data["meta/shape_s"] - np.where(reused, 0.0, fit_s)
    setup = data["meta/crush_s"] - s_step * steps
    if speed > 0:
        full_steps = FULL_TRAVEL_M / (speed * column(data, "crush/summary", "dt_s"))
    else:
        full_steps = np.full(steps.shape, FULL_TRAVEL_M / STEP_M)
    task = shape_wo_fit + data["meta/mesh_s"] + setup + s_step * full_steps
    if contact and contact["extra_s_per_step"]:
        ref = max(contact["extra_s_per_step"])
        e_ref = contact["extra_s_per_step"][ref]
        extra = e_ref * (lev / ref) ** contact["exponent"]
        task = task + extra * contact["contact_fraction"] * full_steps
    per: dict = {}
    fits: dict = {}
    costs: list[float] = []
    levels = sorted(set(lev[ok]))
    for v in sorted(set(var[ok])):
        fits[v] = float(np.median(fit_s[ok & (var == v)]))
        for lv in levels:
            sel = ok & (var == v) & (lev == lv)
            c = float(np.median(task[sel]))
            per[f"{v}_{lv}"] = {"task_s": round(c, 3),
                                "steps_full": int(np.median(full_steps[sel])),
                                "s_per_step_no_contact": float(np.median(s_step[sel])),
                                "tets": int(np.median(data["meshes/n_tets"][sel]))}
            # the fit of a grain x variant is paid once, by its largest (first) task
            costs += [c + (fits[v] if lv == levels[-1] else 0.0)] * n_grains
    out = {"per_task": per, "fit_s": {k: round(x, 3) for k, x in fits.items()},
           "contact": contact, "tasks": len(costs),
           "serial_h": round(float(np.sum(costs)) / 3600, 3),
           "largest_task_s": round(max(costs), 1) if costs else 0.0}
    for r in ranks:
        out[f"makespan_{r}rank_h"] = round(lpt_makespan(costs, r) / 3600, 3)
    return out


PAPER_SETS = (("lbs82", 82), ("frag46", 46))
PAPER_LEVELS = (80, 320, 1280, 5120)


def project_measured(data: dict, ranks=(2, 256), sets=PAPER_SETS,
                     levels=PAPER_LEVELS) -> dict:
    """Projected cost of the paper campaign (every grain of ``sets`` × both variants ×
    ``levels``) from the measured task times of a real campaign file.

    Each cell (data set, variant, level) costs its number of grains × the median
    ``meta/wall_s`` of the cell's finished tasks (ok or failed: a failed task costs its
    time too), the whole task as the campaign ran it (shape stage, refits, tets, crush).
    The tasks are dealt largest-first to R workers (the driver's rule); the largest task
    bounds the makespan of any R. Cells with no finished task are listed in
    ``not_measured`` and left out of the sums, which are then lower bounds
    (``complete`` false). Times were measured on the file's host under its load.
    """
    done = data["meta/done"] == 1
    ds, var, lev = data["meta/dataset"], data["meta/variant"], data["meta/level"]
    wall = data["meta/wall_s"]
    cells, missing, costs = {}, [], []
    for dset, n in sets:
        for v in ("spherical", "cartesian"):
            for lv in levels:
                sel = done & (ds == dset) & (var == v) & (lev == lv) & np.isfinite(wall)
                key = f"{dset}_{v}_{lv}"
                if not sel.any():
                    missing.append(key)
                    continue
                med = float(np.median(wall[sel]))
                cells[key] = {"measured_tasks": int(sel.sum()), "median_task_s": round(med, 2),
                              "p90_task_s": round(float(np.percentile(wall[sel], 90)), 2),
                              "tasks": n}
                costs += [med] * n
    out = {"cells": cells, "not_measured": missing, "complete": not missing,
           "tasks_projected": len(costs),
           "tasks_total": 2 * len(levels) * sum(n for _, n in sets),
           "serial_h": round(float(np.sum(costs)) / 3600, 3),
           "largest_task_s": round(max(costs), 1) if costs else 0.0}
    for r in ranks:
        out[f"makespan_{r}rank_h"] = round(lpt_makespan(costs, r) / 3600, 3)
    return out


def run(args) -> int:
    from ..campaign.store import read_campaign
    from .machine import machine_info, peak_rss_mb

    if args.measured:
        d = read_campaign(args.measured)
        res = {"benchmark": "campaign", "projection_from": str(args.measured),
               "file_git_hash": d["attrs"].get("git_hash"),
               "file_config": d["attrs"]["config"]["crush"],
               "runs": d["attrs"]["runs"],
               "projection_1024": project_measured(d, ranks=(1, 2, 256)),
               "machine": machine_info()}
        print(json.dumps(res, indent=None if args.json else 2, default=str))
        return 0

    ranks = [int(x) for x in args.ranks.split(",")]
    sets, grains_text = [("lbs82", 1), ("frag46", 1)], "lbs82[0] + frag46[0]"
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    work.mkdir(parents=True, exist_ok=True)
    levels = [80, 320, 1280, 5120]
    job = work / "bench.toml"
    over = tuple(args.set)
    job.write_text(_job_toml(sets, args.steps, levels, over))
    warm = work / "warmup.toml"
    warm.write_text(_job_toml([(sets[0][0], 1)], 20, [80]))
    t_warm = _launch(1, warm, work / "warmup.h5", args.timeout)
    result: dict = {"benchmark": "campaign", "grains": grains_text,
                    "load_average_at_start": list(os.getloadavg()),
                    "tasks": None, "levels": levels, "steps_per_crush": args.steps,
                    "warmup_s": round(t_warm, 2), "runs": {}}
    data1 = None
    for r in ranks:
        out = work / f"bench_{r}.h5"
        wall_proc = _launch(r, job, out, args.timeout)
        d = read_campaign(out)
        run_rec = d["attrs"]["runs"][-1]
        n_ok = int(np.sum((d["meta/done"] == 1) & (d["meta/status"] == 1)))
        result["tasks"] = int(len(d["meta/done"]))
        result["runs"][str(r)] = {
            "ranks": r, "wall_s": run_rec["wall_s"], "process_wall_s": round(wall_proc, 2),
            "tasks_ok": n_ok, "failed": run_rec["failed"],
            "tasks_per_hour": round(n_ok / run_rec["wall_s"] * 3600, 1),
            "imbalance": run_rec["imbalance"], "efficiency": run_rec["efficiency"],
            "busy_s": run_rec["busy_s"], "cpu_s": run_rec.get("cpu_s"),
            "fits_computed": run_rec["fits_computed"],
        }
        if r == 1:
            data1 = d
    if "1" in result["runs"]:
        base = result["runs"]["1"]["tasks_per_hour"]
        for rec in result["runs"].values():
            rec["speedup"] = round(rec["tasks_per_hour"] / base, 3) if base else None
    if data1 is not None:
        contact = None
        if args.probe:
            probe_job = work / "probe.toml"
            probe_job.write_text(_job_toml(sets, int(FULL_TRAVEL_M / STEP_M), [80, 320], over))
            t_probe = _launch(1, probe_job, work / "probe.h5", args.timeout)
            contact = contact_model(data1, read_campaign(work / "probe.h5"))
            contact["probe_wall_s"] = round(t_probe, 1)
        proj = project(data1, PAPER_GRAINS, tuple(ranks), contact, args.speed)
        n_full = (f"0.06 mm / ({args.speed:g} m/s x each task's dt) steps" if args.speed > 0
                  else "30000 steps (0.06 mm at 2 nm/step)")
        proj["speed_m_per_s"] = args.speed or None
        proj["overrides"] = list(over)
        proj["assumptions"] = (
            f"crush cost = set-up + measured pre-contact s/step x {n_full} + "
            "fragment-contact extra s/step x contact fraction x the same steps, the "
            "extra measured on full-travel crushes at 80 and 320 triangles and extrapolated"
            " as a power of the level"
            + ("" if contact else " (probe skipped: contact cost NOT included)")
            + f"; per-task medians of {grains_text} stand for all 128 grains; "
            "largest-first on R ranks")
        result["projection_1024"] = proj
        result["target_8h_on_2_ranks"] = bool(proj.get("makespan_2rank_h", 1e9) <= 8.0)
    result["peak_rss_mb_driver"] = round(peak_rss_mb(), 1)
    result["machine"] = machine_info()
    print(json.dumps(result, indent=None if args.json else 2))
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def register(sub) -> None:
    """Add ``hpcfdem bench campaign``."""
    p = sub.add_parser("campaign", help="campaign tasks/hour on 1 and 2 ranks, 1024-task "
                                        "projection (JSON)")
    p.add_argument("--json", action="store_true", help="one-line JSON")
    p.add_argument("--measured", metavar="FILE.h5",
                   help="no benchmark run: project the 1024-task campaign from the task "
                        "times of a real campaign file")
    p.add_argument("--ranks", default="1,2", help="rank counts to measure [1,2]")
    p.add_argument("--steps", type=int, default=500,
                   help="platen steps per crush in the reduced campaign [500]")
    p.add_argument("--timeout", type=float, default=1800.0, help="per launch [s]")
    p.add_argument("--keep", help="keep the files in this folder")
    p.add_argument("--speed", type=float, default=0.0,
                   help="project full crushes at this platen speed [m/s] (default: the "
                        "study's 2 nm per step)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scene override of the crushes, e.g. timestep.pair_mass_scaling="
                        "0.25 (repeatable)")
    p.add_argument("--no-probe", dest="probe", action="store_false",
                   help="skip the full-travel contact probe (levels 80, 320, 1 rank)")
    p.set_defaults(func=run)

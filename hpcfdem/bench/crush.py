"""``hpcfdem bench crush``: the cost of a whole crush at a platen speed, and its answer.

One run of the FDEM crush to the scene's end (0.06 mm by default) at ``--speed`` m/s,
serial or over ``--ranks`` ranks (the benchmark launches ``mpiexec`` itself), timed whole
and by regime from the record steps:

    intact       no node pair failed yet (damage may grow: the grain is whole)
    loaded       node pairs failed, the grain still one piece
    fragmented   two fragments or more

With ``--converge`` the same run at half the speed follows, and the JSON gives both
peaks: a speed is rate-converged when the peak changes by less than 3 % at half of it.
One pair of runs cannot tell that: the peak of a brittle crush scatters with the fracture
path, which the mesh fixes. ``--seeds N`` samples it: each run is repeated on N meshes of
the same solid, the interior nodes jittered by ``--jitter`` of their shortest edge
(``grain.jitter``, ``grain.seed`` = 1 … N; :mod:`hpcfdem.meshing.perturb`), and
``rate_convergence`` gives the mean peak F̄ and its standard error SE = s/√N at V and at
V/2, and the difference Δ = F̄(V) − F̄(V/2) with its standard error, both relative to
F̄(V/2). The seeds are the same meshes at both speeds, so SE_Δ is that of the per-seed
differences Δ_s = F_s(V) − F_s(V/2) (their mean is Δ); a path that changes with the speed
on one mesh shows in their spread. The verdict (:func:`verdict`)::

    rate-converged at 3 %       |Δ| + k SE_Δ < 3 % · F̄(V/2)     (resolved: inside the bar)
    not rate-converged at 3 %   |Δ| − k SE_Δ > 3 % · F̄(V/2)     (resolved: outside it)
    unresolved at 3 %           otherwise (the interval straddles the bar: more seeds)

with k = ``RESOLVE_K`` standard errors. ``--jobs J`` runs J of the runs at a time (each in
its own process, its CPU time its own). ``--set KEY=VALUE`` overrides the scene (e.g.
``timestep.pair_mass_scaling=0.25``), so one command A/Bs a lever on the same mesh.
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

CRITERION = 0.03  # the rate-convergence bar: |peak(V) − peak(V/2)| < 3 % of peak(V/2)
RESOLVE_K = 2.0  # standard errors of the difference that must clear the bar either way
DEFAULT_JITTER = 0.2  # --seeds: interior nodes moved by ≤ 0.2 of their shortest edge
# the columns of the table in docs/physics.md, averaged over the seeds of one speed
SEED_FIELDS = ("peak_force_N", "peak_force_top_N", "disp_at_peak_m", "drop_5um",
               "drop_10um", "n_fragments", "largest_fragment_fraction",
               "second_fragment_fraction", "first_failure_axis_R", "first_failure_platen_R",
               "first_failure_disp_m", "energy_balance_worst", "cpu_s", "steps")


def register(sub) -> None:
    """Add ``hpcfdem bench crush`` to the CLI."""
    p = sub.add_parser("crush", help="cost and result of a whole crush at a speed (JSON)")
    _arguments(p)
    p.set_defaults(func=run_bench)


def _arguments(p) -> None:
    p.add_argument("--mesh", default="data/bench/sphere_1280.msh", help="tet or surface mesh")
    p.add_argument("--speed", type=float, default=1.0, help="platen speed [m/s]")
    p.add_argument("--ranks", type=int, default=1, help="ranks (mpiexec -n) of the run")
    p.add_argument("--converge", action="store_true",
                   help="also run at half the speed: peak_force_half_speed_N, peak_change")
    p.add_argument("--seeds", type=int, default=0,
                   help="repeat each run on N jittered meshes (grain.seed = 1…N): mean, SE")
    p.add_argument("--jitter", type=float, default=DEFAULT_JITTER,
                   help="with --seeds: grain.jitter, interior moves in shortest edges")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time (processes)")
    p.add_argument("--max-displacement", type=float, default=None,
                   help="platen travel [m] (default: the scene's, 0.06 mm)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scene override (repeatable)")
    p.add_argument("--json", action="store_true", help="JSON output (the default)")
    p.add_argument("--timeout", type=float, default=7200.0, help="per run [s]")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)


class RegimeClock:
    """A run hook: wall and CPU seconds and steps spent in each regime (module
    docstring), from one record step to the next (collective: every rank calls it)."""

    def __init__(self):
        self.s = {k: 0.0 for k in ("intact", "loaded", "fragmented")}
        self.cpu = dict(self.s)
        self.steps = {k: 0 for k in self.s}
        self._last = None

    def _regime(self, stepper) -> str:
        if stepper.failed_pairs == 0:
            return "intact"
        if stepper.n_fragments_now() > 1:
            return "fragmented"
        return "loaded"

    def on_start(self, stepper) -> None:
        self._last = (time.perf_counter(), time.process_time(), stepper.step_index)

    def on_record(self, stepper) -> None:
        w, c, n = time.perf_counter(), time.process_time(), stepper.step_index
        w0, c0, n0 = self._last
        reg = self._regime(stepper)
        self.s[reg] += w - w0
        self.cpu[reg] += c - c0
        self.steps[reg] += n - n0
        self._last = (w, c, n)

    def per_step(self) -> dict:
        return {k: (self.s[k] / self.steps[k] if self.steps[k] else None) for k in self.s}


def one_run(mesh: str, speed: float, sets: list[str], max_disp: float | None,
            comm=None) -> dict | None:
    """Crush ``mesh`` at ``speed`` m/s (collective with ``comm``); the figures on the root."""
    from ..fdem.scene import load_scene
    from ..fdem.solver import build_stepper, run

    over = list(sets) + [f"platens.velocity={speed}", "output.snapshots=0"]
    if max_disp is not None:
        over.append(f"platens.max_displacement={max_disp}")
    scene = load_scene(None, over)
    c0, w0 = time.process_time(), time.perf_counter()
    st = build_stepper(scene, mesh, comm)
    setup_s = time.perf_counter() - w0
    clock = RegimeClock()
    try:
        res = run(st, hooks=(clock,))
    finally:
        st.free()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if comm is not None:
        from ..parallel.comm import allgather_list

        cpu = float(sum(allgather_list(comm, cpu)))  # every rank's CPU time
    if res is None:
        return None
    s = res.summary
    info = st.dt_info
    fv = s.get("fragment_volume_fractions") or []
    return {**curve_figures(res),
            "second_fragment_fraction": fv[1] if len(fv) > 1 else 0.0,
            "first_failure": s.get("first_failure"),
            **_first_failure_figures(s.get("first_failure")),
        "speed_m_per_s": speed, "ranks": int(s["ranks"]), "status": s["status"],
        "reason": s.get("reason", ""), "wall_s": wall, "cpu_s": cpu, "setup_s": setup_s,
        "loop_wall_s": s["wall_s"], "steps": int(s["steps"]), "dt_s": float(s["dt_s"]),
        "dt_constraint": info.constraint,
        "dt_tets_s": info.components.get("dt_tets_s"),
        "dt_interfaces_s": info.components.get("dt_interfaces_s"),
        "mass_scaling": {k: v for k, v in info.components.items()
                         if k in ("mass_scaling", "beta_max", "scaled_node_fraction",
                                  "added_relative_mass_fraction")},
        "s_per_step": s["wall_s"] / max(int(s["steps"]), 1),
        "s_per_step_by_regime": clock.per_step(),
        "phase_s": s.get("phase_s"),
        "steps_by_regime": clock.steps,
        "cpu_s_by_regime": clock.cpu,
        "peak_force_N": float(s["peak_force_N"]),
        "peak_force_top_N": float(s["peak_force_top_N"]),
        "disp_at_peak_m": float(s["disp_at_peak_m"]),
        "n_fragments": int(s["n_fragments"]),
        "largest_fragment_fraction": (s["fragment_volume_fractions"][0]
                                      if s.get("fragment_volume_fractions") else None),
        "energy_balance_error": float(s["energy_balance_error"]),
        "max_platen_penetration_m": s.get("max_platen_penetration_m"),
    }


def curve_figures(res, after=(5e-6, 10e-6), half_window: float = 0.25e-6,
                  work_floor: float = 1e-3) -> dict:
    """The drop after the peak and the worst energy balance of a CrushResult.

    ``drop_5um``, ``drop_10um``: F̄(D_pk + a) / F_pk for a in ``after`` [m], F̄ the mean of
    both platen forces averaged over D_pk + a ± ``half_window`` (which filters the
    ringing), F_pk its peak at D_pk; None past the end of the run.
    ``energy_balance_worst``: max |balance error| over the record steps once the platen
    work passed ``work_floor`` of its final value (before it, the error of a tiny
    supplied energy is noise).
    """
    d = np.asarray(res.curve["disp_m"])
    fm = 0.5 * (np.asarray(res.curve["force_top_N"]) + np.asarray(res.curve["force_bot_N"]))
    out = {}
    if fm.size:
        ip = int(np.argmax(fm))
        for a, key in zip(after, ("drop_5um", "drop_10um"), strict=True):
            sel = np.abs(d - (d[ip] + a)) <= half_window
            ok = fm[ip] > 0 and sel.any() and d[-1] >= d[ip] + a
            out[key] = float(fm[sel].mean() / fm[ip]) if ok else None
    e = res.energy
    worst = None
    if "balance_error" in e and len(e["balance_error"]):
        w = np.asarray(e["platen_work"])
        sel = w > work_floor * w[-1]
        if sel.any():
            worst = float(np.abs(np.asarray(e["balance_error"])[sel]).max())
    out["energy_balance_worst"] = worst
    return out


def _first_failure_figures(ff: dict | None) -> dict:
    """Median distances of the first fully failed interfaces from the axis and the nearer
    platen [grain radii] and the travel then [m] (None if none failed)."""
    if not ff:
        return {"first_failure_axis_R": None, "first_failure_platen_R": None,
                "first_failure_disp_m": None}
    return {"first_failure_axis_R": ff["axis_distance_R"][1],
            "first_failure_platen_R": ff["platen_distance_R"][1],
            "first_failure_disp_m": ff["disp_m"]}


def _run_spec(spec: dict) -> dict:
    """One run of ``spec`` (mesh, speed, sets, max_disp, ranks, timeout): in this process
    (1 rank) or under ``mpiexec -n ranks``. Top level, so a process pool can call it."""
    if spec["ranks"] <= 1:
        return one_run(spec["mesh"], spec["speed"], spec["sets"], spec["max_disp"])
    from .machine import mpiexec

    cmd, env = mpiexec(spec["ranks"])
    cmd += [sys.executable, "-m", "mpi4py", "-m", "hpcfdem.bench.crush", "--worker",
            "--mesh", str(spec["mesh"]), "--speed", repr(spec["speed"])]
    if spec["max_disp"] is not None:
        cmd += ["--max-displacement", repr(spec["max_disp"])]
    for s in spec["sets"]:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env,
                       timeout=spec["timeout"])
    if r.returncode != 0:
        from ..errors import ParallelError

        raise ParallelError(f"bench crush on {spec['ranks']} ranks failed: {r.stderr[-2000:]}")
    return json.loads([ln for ln in r.stdout.splitlines() if ln.startswith("{")][-1])


def _run_all(specs: list[dict], jobs: int) -> list[dict]:
    """Every spec's run, in order; ``jobs`` > 1: that many at a time, each in a fresh
    (spawned) process, so each run's CPU time is its own."""
    if jobs <= 1 or len(specs) <= 1:
        return [_run_spec(sp) for sp in specs]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=ctx) as pool:
        return list(pool.map(_run_spec, specs))


def _mean_se(values) -> tuple[float | None, float | None, int]:
    """Mean, standard error s/√n (s with n − 1; None for n < 2) and n of the non-None
    values."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return None, None, 0
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else None
    return float(v.mean()), se, int(v.size)


def seed_statistics(runs: list[dict]) -> dict:
    """Mean, standard error and the values over the seeds of one speed, per figure of
    :data:`SEED_FIELDS`: ``{field: {"mean", "se", "n", "values"}}``."""
    out = {}
    for k in SEED_FIELDS:
        vals = [r.get(k) for r in runs]
        m, se, n = _mean_se(vals)
        out[k] = {"mean": m, "se": se, "n": n, "values": vals}
    out["status"] = [r["status"] for r in runs]
    return out


def verdict(rel: float, rel_se: float | None, criterion: float = CRITERION,
            k: float = RESOLVE_K) -> str:
    """The rate-convergence verdict of a relative peak difference ``rel`` with its
    standard error ``rel_se`` (module docstring): converged when |rel| + k·SE < criterion,
    not converged when |rel| − k·SE > criterion, unresolved otherwise (and without an SE)."""
    pct = f"{criterion:.0%}".replace("%", " %")
    if rel_se is None or not math.isfinite(rel_se):
        return f"unresolved at {pct} (no standard error: one seed)"
    if abs(rel) + k * rel_se < criterion:
        return f"rate-converged at {pct}"
    if abs(rel) - k * rel_se > criterion:
        return f"not rate-converged at {pct}"
    return f"unresolved at {pct} (|diff| ± {k:g} SE straddles it: more seeds)"


def rate_convergence(peaks: list[float], peaks_half: list[float],
                     criterion: float = CRITERION, k: float = RESOLVE_K) -> dict:
    """The seeded rate-convergence statistic of the peaks [N] at V and at V/2, one per
    seed and in the same seed order (the same meshes):

        Δ_s = F_s(V) − F_s(V/2),  Δ = mean Δ_s = F̄(V) − F̄(V/2),  SE_Δ = sd(Δ_s)/√N,
        rel = Δ / F̄(V/2),  SE_rel = SE_Δ / F̄(V/2)

    ``unpaired_difference_se_N`` = √(SE_V² + SE_V/2²) is the SE the two means would give
    as independent samples (larger when a seed's path survives the change of speed).
    """
    if len(peaks) != len(peaks_half):
        raise ValueError("rate_convergence: one peak per seed at each speed")
    m1, se1, n1 = _mean_se(peaks)
    m2, se2, _ = _mean_se(peaks_half)
    diff, se_d, _ = _mean_se([a - b for a, b in zip(peaks, peaks_half, strict=True)])
    rel = diff / m2
    rel_se = se_d / m2 if se_d is not None else None
    return {"n_seeds": n1, "peak_mean_N": m1, "peak_se_N": se1,
            "peak_half_mean_N": m2, "peak_half_se_N": se2, "difference_N": diff,
            "difference_se_N": se_d, "relative_difference": rel,
            "relative_difference_se": rel_se,
            "unpaired_difference_se_N": (math.hypot(se1, se2) if se1 is not None
                                         and se2 is not None else None),
            "criterion": criterion, "resolve_k_se": k,
            "verdict": verdict(rel, rel_se, criterion, k)}


def run_bench(args) -> int:
    """Run the crush (and with ``--converge`` the one at half speed, with ``--seeds N``
    both on N jittered meshes); print the JSON."""
    from .machine import machine_info

    load0 = os.getloadavg()
    seeds = int(getattr(args, "seeds", 0) or 0)
    jitter = float(getattr(args, "jitter", DEFAULT_JITTER))
    speeds = [args.speed] + ([0.5 * args.speed] if args.converge else [])
    seed_list = list(range(1, seeds + 1)) if seeds > 0 else [None]
    specs = []
    for v in speeds:
        for sd in seed_list:
            sets = list(args.set)
            if sd is not None:
                sets += [f"grain.jitter={jitter}", f"grain.seed={sd}"]
            specs.append({"mesh": str(args.mesh), "speed": v, "sets": sets,
                          "max_disp": args.max_displacement, "ranks": args.ranks,
                          "timeout": args.timeout, "seed": sd})
    runs = _run_all(specs, int(getattr(args, "jobs", 1) or 1))
    by_speed = [runs[i * len(seed_list):(i + 1) * len(seed_list)] for i in range(len(speeds))]
    out = {"bench": "crush", "mesh": str(args.mesh), "overrides": list(args.set),
           "command": "hpcfdem bench crush " + " ".join(sys.argv[3:])}
    if seeds == 0:
        main, out = by_speed[0][0], {**out, **by_speed[0][0]}
        if args.converge:
            half = by_speed[1][0]
            out["peak_force_half_speed_N"] = half["peak_force_N"]
            out["wall_half_speed_s"] = half["wall_s"]
            out["cpu_half_speed_s"] = half["cpu_s"]
            out["peak_change"] = ((main["peak_force_N"] - half["peak_force_N"])
                                  / half["peak_force_N"])
            out["rate_converged_3pct"] = abs(out["peak_change"]) <= CRITERION
            out["half_speed"] = half
    else:
        out.update({"speed_m_per_s": args.speed, "seeds": seed_list, "jitter": jitter,
                    "speeds_m_per_s": speeds,
                    "statistics": {repr(v): seed_statistics(r)
                                   for v, r in zip(speeds, by_speed, strict=True)},
                    "runs": [{"seed": sp["seed"], **r}
                             for sp, r in zip(specs, runs, strict=True)]})
        if args.converge:
            out["rate_convergence"] = rate_convergence(
                [r["peak_force_N"] for r in by_speed[0]],
                [r["peak_force_N"] for r in by_speed[1]])
    out["load_average_before_after"] = [round(load0[0], 2), round(os.getloadavg()[0], 2)]
    out["machine"] = machine_info()
    print(json.dumps(out, indent=1))
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (what ``--ranks N`` launches under mpiexec)."""
    p = argparse.ArgumentParser(prog="python -m hpcfdem.bench.crush")
    _arguments(p)
    args = p.parse_args(argv)
    if args.worker:
        from ..parallel.comm import init_mpi

        res = one_run(args.mesh, args.speed, args.set, args.max_displacement, init_mpi())
        if res is not None:
            print(json.dumps(res))
        return 0
    return run_bench(args)


if __name__ == "__main__":
    sys.exit(main())

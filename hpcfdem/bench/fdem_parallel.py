"""``hpcfdem bench fdem --ranks 1,2``: seconds per domain-decomposed FDEM step on N ranks.

For each rank count the benchmark launches ``mpiexec -n N`` itself (one thread per rank)
on this module's worker, which builds the partitioned grain (``--partition``, default
auto), compiles and warms up (plus ``--advance`` untimed crushing steps), then times
``--steps`` steps twice: plain (the figure, max over ranks of the wall time between two
barriers) and with per-phase timers (where the time goes: interior forces,
halo wait, halo compute, gather, platens + reduction, contact, integration). Halo bytes
per step are the bytes of the ghost-position and halo-force messages every rank sends.
Prints one JSON object with the speed-up against the first rank count and the machine
load seen before and after (the machine is shared). A third pass times the same phases on
the thread's CPU clock: ``speedup_cpu_compute`` (compute CPU of 1 rank / the busiest
rank's compute CPU) is what the wall-clock speed-up tends to when every rank has a core
and the halo messages are hidden; it is reported next to, never instead of, the wall
clock figure. ``s_per_step_p10`` / ``speedup_p10``: the 10th percentile over the steps
of the slowest rank's step time, and ``s_per_step_min`` / ``speedup_min`` its fastest
step: the wall clock of the steps in which the scheduler left the ranks alone (robust on a
shared machine; reported beside the mean, never instead of it).

The 1-rank launch also times the serial Stepper on the same mesh
(``serial_s_per_step``, ``speedup_vs_serial_stepper``): the decomposed code on one rank
is slower than the serial solver (slot lists, delivery flags), so the speed-up against
the serial solver is the lower, honest figure of what a second core buys.

Stand-alone: ``python -m hpcfdem.bench.fdem_parallel --ranks 1,2 --mesh M --json``.
Hook into ``hpcfdem bench fdem``: ``add_ranks_argument(parser)`` in its ``register`` and,
first thing in its run function, ``if getattr(args, "ranks", None): return run_ranks(args)``.

Public
------
add_ranks_argument(parser)    the --ranks / --bind options
run_ranks(args) -> int        launch the workers, print the JSON
worker(args) -> dict | None   the measurement on one communicator (rank 0 gets the dict)
project_step(...) -> dict     modelled s/step of one grain on P ranks (docs/scaling.md)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from ..parallel.partition import DEFAULT_PARTITION, PARTITION_METHODS

PHASES = ("interior", "halo_wait", "halo_compute", "gather", "platens", "reduce", "contact",
          "integrate")


def add_ranks_argument(p) -> None:
    """Add ``--ranks`` (comma list, e.g. 1,2), ``--bind`` and ``--partition`` to a bench
    parser."""
    p.add_argument("--ranks", default=None,
                   help="rank counts to measure with mpiexec, e.g. 1,2 (domain decomposition)")
    p.add_argument("--bind", default="core", choices=("core", "none"),
                   help="mpiexec --bind-to (default core)")
    p.add_argument("--partition", default=DEFAULT_PARTITION, choices=PARTITION_METHODS,
                   help=f"partitioner of the decomposed runs (default {DEFAULT_PARTITION})")


def untimed_steps(args) -> int:
    """Steps run before timing: the warm-up (≥ 1, it compiles) plus ``--advance``."""
    return max(args.warmup, 1) + max(args.advance, 0)


def worker(args) -> dict | None:
    """Time the decomposed Stepper on COMM_WORLD; rank 0 returns the figures."""
    import numpy as np

    from ..fdem.scene import load_scene
    from ..fdem.solver import build_stepper
    from ..parallel.comm import allreduce_and, allreduce_max_array, init_mpi
    from .machine import peak_rss_mb

    comm = init_mpi()
    scene = load_scene(None, list(args.set))
    t0 = time.perf_counter()
    st = build_stepper(scene, args.mesh, comm, args.partition)
    stats = st.decomposition.stats
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(untimed_steps(args)):
        st.step()
    warm_s = time.perf_counter() - t0
    n = int(args.steps)
    wall, per_step = _time_steps(st, n, comm.Barrier)
    # per step, the slowest rank (the steps are synchronised by the halo messages)
    step_max = allreduce_max_array(comm, per_step)
    st.timing = True
    for _ in range(n):
        st.step()
    wall_phases = st.phase_report()
    # the same phases on the CPU clock of this thread: what a rank costs when it has a core
    # to itself (a shared, oversubscribed machine inflates the wall clock, not this)
    st.timers = dict.fromkeys(st.timers, 0.0)
    st.clock = time.thread_time
    for _ in range(n):
        st.step()
    cpu_phases = st.phase_report()
    cpu_compute = sum(v for k, v in cpu_phases.items() if k not in ("halo_wait", "reduce"))
    serial = _serial_step_times(scene, args, n) if comm.Get_size() == 1 else None
    pl = st.decomposition.plan
    mine = {
        "tets": int(pl.tets.shape[0]),
        "interior_interfaces": int(pl.interior_slots.shape[0]),
        "halo_compute_interfaces": int(pl.halo_slots.shape[0]),
        "halo_receive_interfaces": int(sum(r.shape[0] for r in pl.recv_force_slots)),
        "ghost_nodes": int(pl.n_nodes - pl.n_owned),
        "halo_bytes_per_step": int(st.decomposition.halo_bytes_per_step),
        "phase_s_per_step": {k: wall_phases[k] / n for k in PHASES},
        "phase_cpu_s_per_step": {k: cpu_phases[k] / n for k in PHASES},
        "cpu_compute_s_per_step": cpu_compute / n,
        "peak_rss_mb": peak_rss_mb(),
    }
    per_rank = comm.gather(mine, root=0)
    finite = allreduce_and(comm, np.isfinite(st.state.x).all())
    st.free()
    if comm.Get_rank() != 0:
        return None
    ph = {k: [r["phase_s_per_step"][k] for r in per_rank] for k in PHASES}
    return {
        "ranks": comm.Get_size(),
        "s_per_step": wall / n,
        "s_per_step_min": float(step_max.min()),
        "s_per_step_p10": float(np.percentile(step_max, 10)),
        "s_per_step_median": float(np.median(step_max)),
        "steps": n,
        "tets": st.decomposition.n_tets,
        "interfaces": st.decomposition.n_interfaces,
        "partition": stats,
        "halo_bytes_per_step": int(sum(r["halo_bytes_per_step"] for r in per_rank)),
        "halo_bytes_per_step_per_rank": [r["halo_bytes_per_step"] for r in per_rank],
        "phase_s_per_step_max": {k: max(v) for k, v in ph.items()},
        "phase_s_per_step_mean": {k: sum(v) / len(v) for k, v in ph.items()},
        "cpu_compute_s_per_step_max": max(r["cpu_compute_s_per_step"] for r in per_rank),
        "per_rank": per_rank,
        "dt_s": st.dt,
        "setup_s": setup_s,
        "warmup_s_incl_compile": warm_s,
        "finite": bool(finite),
        "serial_stepper": serial,
    }


def _time_steps(stepper, n: int, sync=None):
    """(wall clock of ``n`` steps [s], (n,) each step's time [s]); ``sync`` (a barrier) is
    called before and after."""
    import numpy as np

    per_step = np.empty(n)
    if sync is not None:
        sync()
    t0 = time.perf_counter()
    for i in range(n):
        ts = time.perf_counter()
        stepper.step()
        per_step[i] = time.perf_counter() - ts
    if sync is not None:
        sync()
    return time.perf_counter() - t0, per_step


def _serial_step_times(scene, args, n: int) -> dict:
    """The serial Stepper (:mod:`hpcfdem.fdem.solver`) on the same mesh, timed like the
    worker's plain pass (wall clock of ``n`` steps after the warm-up): the baseline
    against which a decomposed run must be judged, next to the decomposed code on one
    rank (which carries the slot indirection and per-slot delivery flags)."""
    import numpy as np

    from ..fdem.solver import build_stepper

    ser = build_stepper(scene, args.mesh)
    for _ in range(untimed_steps(args)):
        ser.step()
    wall, per_step = _time_steps(ser, n)
    return {"s_per_step": wall / n, "s_per_step_min": float(per_step.min()),
            "s_per_step_p10": float(np.percentile(per_step, 10))}


def project_step(n_tets: float, ranks: int, s_per_tet: float, *, cut_coeff: float = 4.5,
                 bytes_per_cut: float = 72.0, neighbours: int = 17, latency_s: float = 2e-6,
                 bandwidth_Bps: float = 1e9, allreduce_latency_s: float = 3e-6,
                 imbalance: float = 1.03) -> dict:
    """Modelled seconds per step of one grain of ``n_tets`` on ``ranks`` ranks.

    compute  = imbalance · s_per_tet · n_tets / P          (measured per-tet cost)
    cut      = cut_coeff · (n_tets / P)^(2/3)              halo interfaces of the busiest
                                                           rank (METIS, fitted; the
                                                           auto choice above 16 ranks)
    message  = 2 · neighbours · latency + cut · bytes_per_cut / bandwidth   (each way:
               ghosts out + forces back, both sized by the cut)
    ghosts are hidden behind the interior forces when their message time is shorter; the
    force return is counted in full (only the early gather overlaps it)
    reduce   = allreduce_latency · log2 P                  (24-byte Allreduce per step)
    step     = compute + max(0, ghost message − interior share of compute)
               + force message + reduce
    """
    import math

    t_r = n_tets / ranks
    compute = imbalance * s_per_tet * t_r
    if ranks == 1:
        return {"ranks": 1, "tets_per_rank": t_r, "compute_s": compute, "halo_s": 0.0,
                "reduce_s": 0.0, "s_per_step": compute, "efficiency": 1.0,
                "halo_bytes_per_rank": 0.0}
    cut = cut_coeff * t_r ** (2.0 / 3.0)
    one_way = neighbours * latency_s + cut * bytes_per_cut / bandwidth_Bps
    interior_share = max(0.0, 1.0 - 2.0 * cut / (3.9 * t_r))  # ~3.9 interface sides per tet
    ghost_exposed = max(0.0, one_way - interior_share * compute)
    reduce = allreduce_latency_s * math.log2(ranks)
    step = compute + ghost_exposed + one_way + reduce
    serial = s_per_tet * n_tets
    return {"ranks": ranks, "tets_per_rank": t_r, "compute_s": compute,
            "halo_s": ghost_exposed + one_way, "reduce_s": reduce, "s_per_step": step,
            "efficiency": serial / (ranks * step), "halo_bytes_per_rank": 2 * cut * bytes_per_cut}


def _launch(ranks: int, args) -> dict:
    from .machine import mpiexec

    cmd, env = mpiexec(ranks)
    cmd += ["--bind-to", getattr(args, "bind", "core"), sys.executable, "-m", "mpi4py", "-m",
           "hpcfdem.bench.fdem_parallel", "--worker", "--mesh", str(args.mesh),
           "--steps", str(args.steps), "--warmup", str(args.warmup),
           "--advance", str(args.advance), "--partition", args.partition]
    for s in args.set:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env,
                       timeout=getattr(args, "timeout", 1800.0))
    if r.returncode != 0:
        from ..errors import ParallelError

        raise ParallelError(f"bench fdem on {ranks} ranks failed: {r.stderr[-2000:]}")
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("{")][-1]
    return json.loads(line)


def run_ranks(args) -> int:
    """Measure every rank count of ``args.ranks`` under mpiexec; print one JSON object."""
    from .machine import machine_info

    ranks = [int(x) for x in str(args.ranks).split(",") if x.strip()]
    load0 = os.getloadavg()
    runs = []
    for r in ranks:
        runs.append(_launch(r, args))
    load1 = os.getloadavg()
    base = runs[0]["s_per_step"] * ranks[0]
    ser = runs[0].get("serial_stepper")
    out = {
        "bench": "fdem_parallel",
        "mesh": str(args.mesh),
        "tets": runs[0]["tets"],
        "interfaces": runs[0]["interfaces"],
        "steps": int(args.steps),
        "advance": int(args.advance),
        "partition_method": args.partition,
        "bind": getattr(args, "bind", "core"),
        "ranks": ranks,
        "s_per_step": {str(r["ranks"]): r["s_per_step"] for r in runs},
        "speedup": {str(r["ranks"]): base / r["s_per_step"] for r in runs},
        "s_per_step_p10": {str(r["ranks"]): r["s_per_step_p10"] for r in runs},
        "speedup_p10": {str(r["ranks"]): runs[0]["s_per_step_p10"] * ranks[0]
                        / r["s_per_step_p10"] for r in runs},
        "s_per_step_min": {str(r["ranks"]): r["s_per_step_min"] for r in runs},
        "speedup_min": {str(r["ranks"]): runs[0]["s_per_step_min"] * ranks[0]
                        / r["s_per_step_min"] for r in runs},
        "parallel_efficiency": {str(r["ranks"]): base / r["s_per_step"] / r["ranks"]
                                for r in runs},
        "cpu_compute_s_per_step_max": {str(r["ranks"]): r["cpu_compute_s_per_step_max"]
                                       for r in runs},
        "speedup_cpu_compute": {str(r["ranks"]): runs[0]["cpu_compute_s_per_step_max"]
                                * ranks[0] / r["cpu_compute_s_per_step_max"] for r in runs},
        "halo_bytes_per_step": {str(r["ranks"]): r["halo_bytes_per_step"] for r in runs},
        "time_split_s_per_step_max": {str(r["ranks"]): r["phase_s_per_step_max"]
                                      for r in runs},
        "edge_cut": {str(r["ranks"]): r["partition"]["edge_cut"] for r in runs},
        "imbalance": {str(r["ranks"]): r["partition"]["imbalance"] for r in runs},
        "target_speedup_2_ge_1.8": (runs[-1]["ranks"] == 2 and ranks[0] == 1
                                    and base / runs[-1]["s_per_step"] >= 1.8),
        # against the serial Stepper, timed in the 1-rank launch right after it
        "serial_s_per_step": ser and ser["s_per_step"],
        "speedup_vs_serial_stepper": ser and {str(r["ranks"]): ser["s_per_step"]
                                              / r["s_per_step"] for r in runs},
        "load_average_before_after": [round(load0[0], 2), round(load1[0], 2)],
        "runs": runs,
        "machine": machine_info(),
    }
    print(json.dumps(out, indent=1))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The stand-alone entry's arguments (also what the launched workers parse)."""
    p = argparse.ArgumentParser(prog="python -m hpcfdem.bench.fdem_parallel")
    p.add_argument("--mesh", default="data/bench/sphere_5120.msh")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--advance", type=int, default=0, help="untimed crushing steps first")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true", help="JSON output (the default)")
    p.add_argument("--timeout", type=float, default=1800.0, help="per launch [s]")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    add_ranks_argument(p)
    return p


def main(argv=None) -> int:
    """Stand-alone entry: ``--ranks 1,2`` launches mpiexec; ``--worker`` is one run."""
    args = build_parser().parse_args(argv)
    if args.worker:
        res = worker(args)
        if res is not None:
            print(json.dumps(res))
        return 0
    if not args.ranks:
        args.ranks = "1,2"
    return run_ranks(args)


if __name__ == "__main__":
    sys.exit(main())

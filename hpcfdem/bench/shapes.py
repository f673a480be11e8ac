"""``hpcfdem bench shapes --json``: SH reconstruction of every grain and fragment on 2 ranks.

For each surface of the data sets (default lbs82 + frag46, 128 surfaces): the sphere
parameterisation, the Cartesian SH fit and the spherical SH fit at nmax 15, each model
evaluated on a level-3 geodesic sphere. Surfaces are dealt to the ranks largest first
(greedy, by vertex count) and the per-surface records are gathered on rank 0, which
prints one JSON object: wall time of the parallel section, per-surface medians of the
parameterisation, the fits and the evaluations (wall and CPU time: on a shared machine
the CPU time is the figure that does not depend on the other jobs' load), the map quality
over all surfaces (flipped faces, bijective count, log-area-ratio spread), the median
share of the spherical fit's rays that cross the surface more than once per data set
and the machine.

Run from a plain shell, ``--ranks 2`` (default) re-launches itself under
``mpiexec -n 2`` with one BLAS thread per rank; under mpiexec it runs directly.

Public
------
register(sub)                       the CLI entry
bench_surface(surface, nmax, level) timings and quality of one surface (dict)
assign(costs, size)                 greedy largest-first split of work over ranks
run_bench(groups, nmax, level, comm) records of every surface, in data-set order
summarise(records, wall_s)          the medians and totals printed as JSON
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time


def register(sub) -> None:
    """Add ``hpcfdem bench shapes``."""
    p = sub.add_parser("shapes", help="SH fits + parameterisation of all grains (2 ranks)")
    p.add_argument("--json", action="store_true", help="print one JSON object (default)")
    p.add_argument("--ranks", type=int, default=2, help="MPI ranks to launch (default 2)")
    p.add_argument("--nmax", type=int, default=15)
    p.add_argument("--level", type=int, default=3)
    p.add_argument("--datasets", default="lbs82,frag46")
    p.add_argument("--limit", type=int, default=None, help="first N surfaces of each set")
    p.set_defaults(func=run)


def bench_surface(surface, nmax: int = 15, level: int = 3) -> dict:
    """Parameterise, fit both variants and evaluate them for one surface; times in s."""
    import warnings

    from ..shapes.geodesic import evaluate_on_geodesic
    from ..shapes.parameterise import parameterise
    from ..shapes.sh_fit import StarShapeWarning, fit_cartesian, fit_spherical

    clock = {}

    def timed(key, fn, *a, **k):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn(*a, **k)
        clock[key] = (time.perf_counter() - w0, time.process_time() - c0)
        return out

    pm = timed("param", parameterise, surface.vertices, surface.faces)
    cart = timed("fit_cartesian", fit_cartesian, surface, nmax, pm.points)
    timed("eval_cartesian", evaluate_on_geodesic, cart, level)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StarShapeWarning)
        sph = timed("fit_spherical", fit_spherical, surface, nmax)
    timed("eval_spherical", evaluate_on_geodesic, sph, level)
    st = pm.stats
    return {
        "grain": surface.name,
        "n_vertices": surface.n_vertices,
        "param_time_s": clock["param"][0],
        "fit_cartesian_s": clock["fit_cartesian"][0],
        "fit_spherical_s": clock["fit_spherical"][0],
        "eval_cartesian_s": clock["eval_cartesian"][0],
        "eval_spherical_s": clock["eval_spherical"][0],
        **{f"{k}_cpu": v[1] for k, v in clock.items()},
        "flipped_faces": st["flipped_faces"],
        "bijective": st["bijective"],
        "log_area_ratio_std": st["log_area_ratio_std"],
        "log_area_ratio_max_abs": st["log_area_ratio_max_abs"],
        "area_within_2x": st["area_fraction_within_2x"],
        "param_iterations": st["iterations"],
        "param_weights": st["weights"],
        "cond_cartesian": cart.stats["condition_number"],
        "cond_spherical": sph.stats["condition_number"],
        "star_shaped": sph.stats["star_shaped"],
        "multi_hit_fraction": sph.stats.get("multi_hit_fraction", float("nan")),
    }


def assign(costs, size: int) -> list[list[int]]:
    """Greedy largest-first: item indices per rank, each rank's list in ascending order."""
    load = [0.0] * size
    out: list[list[int]] = [[] for _ in range(size)]
    for i in sorted(range(len(costs)), key=lambda k: (-costs[k], k)):
        r = min(range(size), key=lambda q: (load[q], q))
        out[r].append(i)
        load[r] += costs[i]
    return [sorted(x) for x in out]


def run_bench(groups: dict, nmax: int = 15, level: int = 3, comm=None) -> list[dict]:
    """Records of every surface of ``groups`` ({name: [Surface]}) in order; rank 0 gets all.

    With ``comm`` (size > 1) each rank works on its share (:func:`assign`) and the records
    are gathered on rank 0 (other ranks return an empty list).
    """
    items = [(g, s) for g, surfs in groups.items() for s in surfs]
    rank, size = (comm.Get_rank(), comm.Get_size()) if comm is not None else (0, 1)
    share = assign([s.n_vertices for _, s in items], size)[rank]
    mine = {}
    for i in share:
        rec = bench_surface(items[i][1], nmax, level)
        rec["group"] = items[i][0]
        rec["rank"] = rank
        mine[i] = rec
    if size > 1:
        parts = comm.gather(mine, root=0)
        if rank != 0:
            return []
        mine = {k: v for p in parts for k, v in p.items()}
    return [mine[i] for i in range(len(items))]


def _median(xs):
    import numpy as np

    return float(np.median(xs)) if len(xs) else float("nan")


def summarise(records: list[dict], wall_s: float) -> dict:
    """Medians per surface, totals and map quality of the bench records."""
    import numpy as np

    out = {
        "surfaces": len(records),
        "by_group": {g: sum(r["group"] == g for r in records)
                     for g in dict.fromkeys(r["group"] for r in records)},  # fmt: skip
        "wall_s": wall_s,
        "median_param_s": _median([r["param_time_s"] for r in records]),
        "median_fit_cartesian_s": _median([r["fit_cartesian_s"] for r in records]),
        "median_fit_spherical_s": _median([r["fit_spherical_s"] for r in records]),
        "median_eval_cartesian_s": _median([r["eval_cartesian_s"] for r in records]),
        "median_eval_spherical_s": _median([r["eval_spherical_s"] for r in records]),
        "median_param_cpu_s": _median([r["param_cpu"] for r in records]),
        "median_fit_cartesian_cpu_s": _median([r["fit_cartesian_cpu"] for r in records]),
        "median_fit_spherical_cpu_s": _median([r["fit_spherical_cpu"] for r in records]),
        "sum_cpu_s": float(sum(sum(v for k, v in r.items() if k.endswith("_cpu"))
                               for r in records)),
        "sum_param_s": float(sum(r["param_time_s"] for r in records)),
        "sum_fits_s": float(sum(r["fit_cartesian_s"] + r["fit_spherical_s"] for r in records)),
        "flipped_faces_total": int(sum(r["flipped_faces"] for r in records)),
        "bijective_maps": int(sum(bool(r["bijective"]) for r in records)),
        "median_log_area_ratio_std": _median([r["log_area_ratio_std"] for r in records]),
        "median_area_fraction_within_2x": _median([r["area_within_2x"] for r in records]),
        "min_area_fraction_within_2x": float(min((r["area_within_2x"] for r in records),
                                                 default=float("nan"))),
        "max_log_area_ratio_std": float(max((r["log_area_ratio_std"] for r in records),
                                            default=float("nan"))),
        "median_cond_cartesian": _median([r["cond_cartesian"] for r in records]),
        "median_cond_spherical": _median([r["cond_spherical"] for r in records]),
        "non_star": int(sum(not r["star_shaped"] for r in records)),
        "mean_value_weights_used": int(sum(r["param_weights"] != "cotan" for r in records)),
    }
    for g in out["by_group"]:
        sel = [r for r in records if r["group"] == g]
        out[f"{g}_median_param_s"] = _median([r["param_time_s"] for r in sel])
        out[f"{g}_median_log_area_ratio_std"] = _median([r["log_area_ratio_std"] for r in sel])
        out[f"{g}_median_multi_hit_fraction"] = _median([r["multi_hit_fraction"] for r in sel])
    out["per_rank_work_s"] = {
        int(k): float(np.sum([r["param_time_s"] + r["fit_cartesian_s"] + r["fit_spherical_s"]
                              + r["eval_cartesian_s"] + r["eval_spherical_s"]
                              for r in records if r["rank"] == k]))
        for k in sorted({r["rank"] for r in records})
    }
    return out


def _load(names, limit):
    from ..shapes.datasets import load_dataset

    groups = {}
    for n in names:
        s = list(load_dataset(n))
        groups[n] = s[:limit] if limit else s
    return groups


def _relaunch(args) -> int:
    """Run this benchmark under ``mpiexec -n ranks`` and print its JSON (plus launch time)."""
    from ..errors import ParallelError

    cmd = ["mpiexec", "-n", str(args.ranks), "--oversubscribe", sys.executable, "-m",
           "hpcfdem.cli", "bench", "shapes", "--json", "--ranks", str(args.ranks),
           "--nmax", str(args.nmax), "--level", str(args.level), "--datasets", args.datasets]
    if args.limit:
        cmd += ["--limit", str(args.limit)]
    env = dict(os.environ)
    env.update({"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
                "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1200)
    except FileNotFoundError:
        raise ParallelError("mpiexec not found; run `make setup` or use --ranks 1") from None
    except subprocess.TimeoutExpired:
        raise ParallelError("bench shapes under mpiexec did not finish in 1200 s") from None
    launch = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise ParallelError(f"bench shapes under mpiexec failed ({proc.returncode}): "
                            + " | ".join(tail))
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    data["wall_s_including_launch"] = launch
    print(json.dumps(data))
    return 0


def run(args) -> int:
    """Entry point: relaunch under mpiexec, or run the parallel section and print JSON."""
    from ..parallel.comm import is_parallel_run

    if not is_parallel_run() and args.ranks > 1:
        return _relaunch(args)
    from .machine import machine_info, peak_rss_mb

    comm = None
    if is_parallel_run():
        from ..parallel.comm import init_mpi

        comm = init_mpi()
    rank = comm.Get_rank() if comm is not None else 0
    names = [x.strip() for x in args.datasets.split(",") if x.strip()]
    t0 = time.perf_counter()
    groups = _load(names, args.limit) if rank == 0 else None
    if comm is not None:
        groups = comm.bcast(groups, root=0)
    t_load = time.perf_counter() - t0
    # warm the JIT caches outside the timed section (numba loads compiled kernels)
    first = next(s for v in groups.values() for s in v)
    bench_surface(first, min(args.nmax, 2), 1)
    if comm is not None:
        comm.Barrier()
    t0 = time.perf_counter()
    records = run_bench(groups, args.nmax, args.level, comm)
    wall = time.perf_counter() - t0
    rss = peak_rss_mb()
    if comm is not None:
        from ..parallel.comm import reduce_max

        rss = reduce_max(comm, rss)
    if rank != 0:
        return 0
    out = {
        "benchmark": "shapes",
        "nmax": args.nmax,
        "level": args.level,
        "ranks": comm.Get_size() if comm is not None else 1,
        "datasets": names,
        "load_s": t_load,
        "load_average_1min": os.getloadavg()[0],
        **summarise(records, wall),
        "target_wall_s": 60.0,
        "peak_rss_mb_max_rank": rss,
        "machine": machine_info(),
    }
    print(json.dumps(out))
    return 0

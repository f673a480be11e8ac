"""``hpcfdem bench fdem``: seconds per explicit step of the full crush physics, one rank.

Builds the cohesive sphere (interfaces on every internal face, platen contact), compiles
and warms up the kernels, then times ``--repeats`` blocks of ``--steps`` steps plain (the
figure: their median, and the fastest as ``s_per_step_min``) and one block with per-phase
timers (where the time goes). Prints one JSON object, with the
modelled bytes per step and the fraction of the STREAM triad bandwidth (measured in the
same run) the step achieves (:mod:`hpcfdem.bench.traffic`). On a shared
machine ``cpu_s_per_step`` (process CPU time) and ``load_average_1min`` say how much of
``s_per_step`` (wall time, the figure) other jobs took.

The step is then set against Akantu's on the same mesh, in the same run
(:mod:`hpcfdem.bench.akantu_ref`): intrinsic and extrinsic cohesive elements, the blocks
alternated with hpcfdem's, as ``speedup_vs_akantu_intrinsic`` / ``_extrinsic`` (Akantu's
s/step over hpcfdem's). On by default when akantu imports, since issue 24 asks every
``bench fdem`` for the ratio; ``--no-akantu`` skips it (it adds Akantu's set-up time and
its models' memory, the latter after hpcfdem's memory figures are taken).

Three probes say how fast this machine was in the same minute (:mod:`.traffic`): the
triad (memory), ``core_latency_ns`` (clock), and the core's throughput: ``core_fma_gflops``
and ``tet_kernel_l2_ns_per_tet``, the step's tet kernel on an L2-resident slice of the
grain, to set against ``tet_kernel_ns_per_tet_in_step``.
"""

from __future__ import annotations

import gc
import json
import os
import time


def register(sub) -> None:
    """Add ``hpcfdem bench fdem`` to the CLI."""
    p = sub.add_parser("fdem", help="seconds per FDEM step on one rank (JSON)")
    p.add_argument("--mesh", default="data/bench/sphere_5120.msh", help="tet or surface mesh")
    p.add_argument("--steps", type=int, default=200, help="timed steps (after warm-up)")
    p.add_argument("--warmup", type=int, default=20, help="untimed steps first")
    p.add_argument("--repeats", type=int, default=3,
                   help="timed blocks of --steps steps: s_per_step is their median, "
                        "s_per_step_min the fastest (the machine's noise shows in the spread)")
    p.add_argument("--advance", type=int, default=0,
                   help="untimed crushing steps before timing (measure a loaded, damaged "
                        "state instead of the first steps)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scene override (repeatable)")
    p.add_argument("--json", action="store_true", help="JSON output (the default)")
    p.add_argument("--no-akantu", dest="akantu", action="store_false",
                   help="skip the Akantu 5.0.7 reference (on by default when akantu imports)")
    p.add_argument("--akantu-steps", type=int, default=10,
                   help="steps per Akantu block (each mode, --repeats blocks, alternated "
                        "with hpcfdem blocks of a quarter of --steps)")
    from .fdem_parallel import add_ranks_argument

    add_ranks_argument(p)
    p.set_defaults(func=run_bench)


def _fast_path_share(s, cohesive) -> float:
    """Share of interfaces that are intact with K|Δ| ≤ min strength (the kernel's fast
    path) in the current state."""
    import numpy as np

    if s.n_interfaces == 0:
        return 0.0
    d = s.x[s.iface[:, 3:]] - s.x[s.iface[:, :3]]
    k_open = s.stiff[:, None] * np.linalg.norm(d, axis=2)
    smin = min(cohesive.sigma_n, cohesive.tau_1, cohesive.tau_2)
    ok = np.all(s.dmg == 0, axis=1) & np.all(k_open <= smin, axis=1)
    return float(ok.mean())


def _compile_full_law(st) -> None:
    """Compile, on a throw-away stepper ``st`` (split, with interfaces), the kernels a
    crush reaches only once a pair leaves the linear range: the hand-over (flags to
    pairs, the pair law, the active-list merge) and the block law. The baseline's three
    steps did not reach them, so on a cold numba cache their compilation (~140 MB peak)
    fell into the timed mesh's memory figure: 3.5 kB per tet against 1.6 kB warm."""
    pt = getattr(st, "_pairs", None)
    if pt is None or st.state.n_interfaces == 0:
        return
    pt.viol[0] = 1  # pair 0 of interface 0, as the linear kernel would flag it
    st._full_law_phase(pt, pt.active, 1, 0.0)  # hand-over; interface 0 becomes active
    st._full_law_phase(pt, pt.active, 0, 0.0)  # the block law on the active list


def run_bench(args) -> int:
    """Run the benchmark described by the parsed ``args``; print JSON.

    With ``--ranks 1,2`` the domain-decomposed step is timed under mpiexec at each rank
    count instead (:func:`hpcfdem.bench.fdem_parallel.run_ranks`).
    """
    if getattr(args, "ranks", None):
        from .fdem_parallel import run_ranks

        return run_ranks(args)
    import numpy as np

    from ..fdem.scene import load_scene
    from ..fdem.solver import build_stepper
    from ..fdem.state import state_bytes
    from .fdem_parallel import untimed_steps
    from .machine import machine_info, peak_rss_mb, reset_peak_rss, rss_mb

    scene = load_scene(None, list(args.set))
    # baseline: interpreter + libraries + compiled kernels (a few steps on the bundled
    # 320-level sphere), so the per-tet memory below is what the mesh itself costs
    from pathlib import Path

    small = Path(__file__).resolve().parents[2] / "data/bench/sphere_320.msh"
    if small.exists():
        tiny = build_stepper(scene, small)
        for _ in range(3):
            tiny.step()
        _compile_full_law(tiny)
        del tiny
    gc.collect()
    # the peak restarts here: compiling on a cold cache peaks above the mesh's own state
    peak_reset = reset_peak_rss()
    rss0 = rss_mb() if peak_reset else peak_rss_mb()
    t0 = time.perf_counter()
    st = build_stepper(scene, args.mesh)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(untimed_steps(args)):
        st.step()
    warm_s = time.perf_counter() - t0
    n = int(args.steps)
    walls, cpus = [], []
    for _ in range(max(int(getattr(args, "repeats", 1)), 1)):
        t0 = time.perf_counter()
        c0 = time.process_time()
        for _ in range(n):
            st.step()
        walls.append((time.perf_counter() - t0) / n)
        cpus.append((time.process_time() - c0) / n)
    wall = float(np.median(walls)) * n
    cpu = float(np.median(cpus)) * n
    st.timing = True
    st.clock = time.process_time  # CPU time per phase: waiting for the CPU not counted
    for _ in range(n):
        st.step()
    phases = {k: v / n for k, v in st.timers.items()}
    s = st.state
    s_per_step = wall / n
    fast = _fast_path_share(s, scene.cohesive)
    from .traffic import (
        cached_tet_ns,
        core_fma_gflops,
        core_latency_ns,
        step_bytes,
        triad_bandwidth,
    )

    pairs = getattr(st, "_pairs", None)
    traffic = step_bytes(s, 0 if pairs is None else int(pairs.active.size))
    rss_peak = peak_rss_mb()  # before the triad arrays (192 MB) raise it
    triad = triad_bandwidth()
    chain_ns = core_latency_ns()
    fma = core_fma_gflops()
    tet_l2 = cached_tet_ns(st) if not s.shared else None
    out = {
        "bench": "fdem",
        "mesh": str(args.mesh),
        "tets": s.n_tets,
        "interfaces": s.n_interfaces,
        "nodes": s.n_nodes,
        "surface_nodes": int(s.snodes.size),
        "steps": n,
        "s_per_step": s_per_step,
        "s_per_step_min": float(min(walls)),
        "s_per_step_repeats": walls,
        "cpu_s_per_step": cpu / n,
        "load_average_1min": os.getloadavg()[0],
        "element_steps_per_s": (s.n_tets + s.n_interfaces) / s_per_step,
        "phase_cpu_s_per_step": phases,
        "phase_fraction": {k: v / sum(phases.values()) for k, v in phases.items()},
        "interface_fast_path_share": fast,
        "interfaces_active": 0 if pairs is None else int(pairs.active.size),
        "bytes_per_step": traffic["total"],
        "bytes_per_step_by_phase": traffic,
        "triad_bandwidth_gb_per_s": triad / 1e9,
        "bandwidth_fraction": traffic["total"] / s_per_step / triad,
        "s_per_step_at_triad_bandwidth": traffic["total"] / triad,
        "core_latency_ns": chain_ns,
        "core_fma_gflops": fma,
        "tet_kernel_l2_ns_per_tet": tet_l2,
        "tet_kernel_ns_per_tet_in_step": phases["tets"] / s.n_tets * 1e9,
        "disp_at_timing_m": st.disp,
        "platen_force_N": st.f_top,
        "dt_s": st.dt,
        "dt_constraint": st.dt_info.constraint,
        "setup_s": setup_s,
        "warmup_s_incl_compile": warm_s,
        "state_mb": state_bytes(s) / 2**20,
        "state_bytes_per_tet": state_bytes(s) / s.n_tets,
        "peak_rss_mb": rss_peak,
        "baseline_rss_mb": rss0,
        "rss_above_baseline_bytes_per_tet": (rss_peak - rss0) * 2**20 / s.n_tets,
        "peak_rss_reset_after_baseline": peak_reset,
        "finite": bool(np.isfinite(s.x).all()),
        "machine": machine_info(),
    }
    st.timing = False
    out.update(_akantu_reference(args, st, scene, n))
    print(json.dumps(out, indent=1))
    return 0


def _akantu_reference(args, st, scene, n: int) -> dict:
    """The Akantu keys of the JSON (:func:`hpcfdem.bench.akantu_ref.compare`), with ``st``'s
    blocks of n/4 steps alternated with Akantu's; {"akantu": why not} when skipped, not
    installed or failed (the hpcfdem figures are kept in every case).

    A quarter of the timed block: the platen keeps moving in these blocks, and at full
    length they would carry the grain from the regime ``s_per_step`` measured into the
    loaded one, while Akantu's models stay intact."""
    if not getattr(args, "akantu", True):
        return {"akantu": "skipped (--no-akantu)"}
    import numpy as np

    from .akantu_ref import compare

    def block(k):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(k):
            st.step()
        return (time.perf_counter() - t0) / k, (time.process_time() - c0) / k

    s = st.state
    if s.n_interfaces == 0:
        return {"akantu": "skipped: the scene has no cohesive interfaces"}
    sizes = {"tets": s.n_tets, "interfaces": s.n_interfaces, "nodes": s.n_nodes,
             "mesh_nodes": int(st.mesh.points.shape[0]),
             "dt_tets_s": st.dt_info.components.get("dt_tets_s")}
    try:
        out = compare(st.mesh, scene.material, scene.cohesive, block, sizes,
                      penalty=float(np.median(s.stiff)), dt=st.dt,
                      rounds=max(int(getattr(args, "repeats", 1)), 1),
                      steps=int(getattr(args, "akantu_steps", 10)),
                      hpcfdem_steps=max(n // 4, 1))
    except Exception as exc:  # noqa: BLE001 - the reference must not cost the hpcfdem figures
        return {"akantu": f"failed: {type(exc).__name__}: {exc}"}
    if isinstance(out.get("akantu"), dict):  # hpcfdem kept crushing in its blocks
        pairs = getattr(st, "_pairs", None)
        out["akantu"]["hpcfdem_disp_after_m"] = st.disp
        out["akantu"]["hpcfdem_interfaces_active_after"] = (
            0 if pairs is None else int(pairs.active.size))
    return out

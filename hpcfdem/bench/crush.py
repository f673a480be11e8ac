"""``hpcfdem bench crush``: the cost of a whole crush at a platen speed, and its answer.

One run of the FDEM crush to the scene's end (0.06 mm by default) at ``--speed`` m/s,
serial or over ``--ranks`` ranks (the benchmark launches ``mpiexec`` itself), timed whole
and by regime from the record steps:

    intact       no node pair failed yet (damage may grow: the grain is whole)
    loaded       node pairs failed, the grain still one piece
    fragmented   two fragments or more

With ``--converge`` the same run at half the speed follows, and the JSON gives both
peaks: a speed is rate-converged when the peak changes by less than 3 % at half of it.
``--set KEY=VALUE`` overrides the scene (e.g. ``timestep.pair_mass_scaling=0.25``), so
one command A/Bs a lever on the same mesh. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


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
    return {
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


def _launch(args, speed: float) -> dict:
    """One run: in this process (1 rank) or under ``mpiexec -n ranks``."""
    if args.ranks <= 1:
        return one_run(args.mesh, speed, args.set, args.max_displacement)
    from .machine import mpiexec

    cmd, env = mpiexec(args.ranks)
    cmd += [sys.executable, "-m", "mpi4py", "-m", "hpcfdem.bench.crush", "--worker",
           "--mesh", str(args.mesh), "--speed", repr(speed)]
    if args.max_displacement is not None:
        cmd += ["--max-displacement", repr(args.max_displacement)]
    for s in args.set:
        cmd += ["--set", s]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=args.timeout)
    if r.returncode != 0:
        from ..errors import ParallelError

        raise ParallelError(f"bench crush on {args.ranks} ranks failed: {r.stderr[-2000:]}")
    return json.loads([ln for ln in r.stdout.splitlines() if ln.startswith("{")][-1])


def run_bench(args) -> int:
    """Run the crush (and with ``--converge`` the one at half speed); print the JSON."""
    from .machine import machine_info

    load0 = os.getloadavg()
    main = _launch(args, args.speed)
    out = {"bench": "crush", "mesh": str(args.mesh), "overrides": list(args.set),
           "command": "hpcfdem bench crush " + " ".join(sys.argv[3:]), **main}
    if args.converge:
        half = _launch(args, 0.5 * args.speed)
        out["peak_force_half_speed_N"] = half["peak_force_N"]
        out["wall_half_speed_s"] = half["wall_s"]
        out["cpu_half_speed_s"] = half["cpu_s"]
        out["peak_change"] = (main["peak_force_N"] - half["peak_force_N"]) / half["peak_force_N"]
        out["rate_converged_3pct"] = abs(out["peak_change"]) <= 0.03
        out["half_speed"] = half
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

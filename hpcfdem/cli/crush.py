"""``hpcfdem crush SCENE.toml --out DIR [--mesh FILE] [--set key=value ...]``.

Parse, build the stepper (:func:`hpcfdem.fdem.solver.build_stepper`), run it, write the
outputs, print one JSON line. Under mpiexec/srun with more than one rank the same code
splits the grain over all ranks (``build_stepper(..., comm)``).
The heavy imports (numba, meshio, h5py) happen inside ``run``.
"""

from __future__ import annotations


def register(sub, help_: str) -> None:
    """Add ``hpcfdem crush`` to the CLI."""
    from ..parallel.partition import DEFAULT_PARTITION, PARTITION_METHODS

    p = sub.add_parser("crush", help=help_)
    p.add_argument("scene", help="scene TOML (jobs/sphere_crush.toml, ...)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--mesh", default=None, help="surface or tet mesh replacing the grain")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any scene key, e.g. --set material.E=90e9 (repeatable)")
    p.add_argument("--max-steps", type=int, default=None, help="cap on the number of steps")
    p.add_argument("--quiet", action="store_true",
                   help="no progress line (default: one on stderr every 5 s)")
    p.add_argument("--partition", default=DEFAULT_PARTITION, choices=PARTITION_METHODS,
                   help="how the grain's tets are split over the ranks of an MPI run "
                        "(default auto: sectors around the loading axis up to 16 ranks, "
                        "METIS above; see hpcfdem.parallel.partition)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the crush described by the parsed ``args``: on this process, or split over
    every rank when launched by mpiexec/srun with more than one rank (collective; the
    root writes the serial outputs and prints the line, every rank its rows of
    fields.h5)."""
    import json
    from pathlib import Path

    import numpy as np

    from ..errors import SimulationError
    from ..fdem.output import ProgressHook, SnapshotHook, write_crush_outputs
    from ..fdem.scene import load_scene
    from ..fdem.solver import build_stepper
    from ..fdem.solver import run as run_loop
    from ..parallel.comm import init_mpi, is_parallel_run
    from ..parallel.partition import DEFAULT_PARTITION

    comm = init_mpi() if is_parallel_run() else None
    scene = load_scene(args.scene, list(args.set))
    out = Path(args.out)
    stepper = build_stepper(scene, args.mesh, comm,
                            getattr(args, "partition", DEFAULT_PARTITION))
    try:
        n_max = int(np.ceil(scene.platens.max_displacement / stepper.d_step)) + 1
        if args.max_steps:
            n_max = min(n_max, args.max_steps)
        hooks = ([SnapshotHook(out, scene.output.snapshots, n_max, xdmf=scene.output.xdmf)]
                 if scene.output.snapshots else [])
        if not getattr(args, "quiet", False):
            hooks.append(ProgressHook(n_max))
        result = run_loop(stepper, max_steps=args.max_steps, hooks=hooks)
        write_crush_outputs(result, stepper, out, scene)
    finally:
        stepper.free()
    if result is not None:  # the root rank
        print(json.dumps(result.summary.headline(), default=float))
    reason = stepper.aborted_reason
    if reason:  # everything up to that step is written; the one-line error, exit 2
        raise SimulationError(f"{reason} (outputs up to that step in {out})")
    return 0

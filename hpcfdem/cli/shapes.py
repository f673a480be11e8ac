"""``hpcfdem shapes reconstruct | convergence | indices``.

    hpcfdem shapes reconstruct FILE --variant spherical|cartesian --nmax 15 --level 3
                               --out OUT.stl [--model OUT.h5] [--anm OUT.anm] [--json]
    hpcfdem shapes convergence --dataset lbs82[,frag46] --variants spherical,cartesian
                               --nmax 1:15 [--level 4] [--out DIR] [--json]
    hpcfdem shapes indices FILE... [--json] [--unit U] [--no-roundness]

``reconstruct`` fits one grain file, writes the geodesic surface (and optionally the SH
model as HDF5 / anm) and prints the fit statistics. ``convergence`` runs the error
against run time study (:mod:`hpcfdem.shapes.convergence`) and writes records.json,
table.csv and convergence.png into DIR; under mpiexec the grains are shared over ranks.
``indices`` prints, per file, volume_m3, area_m2, d_eq_m, L, I, S, elongation, flatness,
aspect_ratio, sphericity, convexity, roundness, inscribed_radius_m (definitions in
docs/shape_indices.md); files are read with :func:`hpcfdem.shapes.io.read_surface` (STL,
OBJ, PLY, OFF, VTK, VTU, anm).
"""

from __future__ import annotations


def register(sub, help_: str) -> None:
    """Add ``hpcfdem shapes`` and its subcommands to the CLI."""
    from . import register_group

    register_group(sub, "shapes", help_, (_register_fits, _register_indices),
                   "shapes_command")


def _register_fits(sub) -> None:
    """Add ``reconstruct`` and ``convergence`` to the ``hpcfdem shapes`` subparsers."""
    p = sub.add_parser("reconstruct", help="SH fit of one grain, written as a geodesic mesh")
    p.add_argument("file", metavar="FILE", help="surface file (stl, obj, ply, off, vtk, anm)")
    p.add_argument("--variant", choices=("spherical", "cartesian"), default="cartesian")
    p.add_argument("--nmax", type=int, default=15, help="maximum SH degree (default 15)")
    p.add_argument("--level", type=int, default=3,
                   help="geodesic level: 20*4^level triangles (default 3: 1280)")
    p.add_argument("--out", required=True, help="output mesh (suffix picks the format)")
    p.add_argument("--model", default=None, help="also write the SH model (HDF5)")
    p.add_argument("--anm", default=None, help="also write anm text (spherical only)")
    p.add_argument("--centre", choices=("mean", "volume"), default="mean",
                   help="spherical SH centre: mean of vertices (default) or volume centroid")
    p.add_argument("--unit", type=float, default=None, help="metres per file unit")
    p.add_argument("--json", action="store_true", help="print the statistics as JSON")
    p.set_defaults(func=run_reconstruct)

    c = sub.add_parser("convergence", help="SH error against nmax and run time (JSON, PNG)")
    c.add_argument("--dataset", default="lbs82,frag46",
                   help="comma-separated data sets (default lbs82,frag46)")
    c.add_argument("--variants", default="spherical,cartesian")
    c.add_argument("--nmax", default="1:15", help="a:b (inclusive) or a comma list")
    c.add_argument("--level", type=int, default=4, help="geodesic level (default 4: 5120)")
    c.add_argument("--limit", type=int, default=None, help="first N grains of each set")
    c.add_argument("--out", default="shapes_convergence", help="output directory")
    c.add_argument("--json", action="store_true", help="print the aggregate table as JSON")
    c.set_defaults(func=run_convergence)


def parse_nmax(text: str) -> list[int]:
    """'1:15' → [1..15]; '2,5,9' → [2, 5, 9]."""
    from ..errors import ConfigError

    try:
        if ":" in text:
            a, b = text.split(":", 1)
            out = list(range(int(a), int(b) + 1))
        else:
            out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--nmax {text!r}: use a:b or a comma list of integers") from None
    if not out or min(out) < 0:
        raise ConfigError(f"--nmax {text!r}: needs at least one degree >= 0")
    return out


def run_reconstruct(args) -> int:
    """Fit, discretise and write one grain; print a summary or JSON."""
    import json

    from ..shapes.io import read_surface, write_surface
    from ..shapes.reconstruct import reconstruct
    from ..shapes.sh_model import write_anm, write_model_h5
    from ..shapes.warn import collected_warnings

    with collected_warnings() as caught:  # the reader's warnings too, one line each
        surface = read_surface(args.file, unit=args.unit)
        model, out, stats = reconstruct(surface, args.variant, args.nmax, args.level,
                                        centre=args.centre, errors=True)  # fmt: skip
        write_surface(out, args.out)
        if args.model:
            write_model_h5(model, args.model)
        if args.anm:
            write_anm(model, args.anm)
    stats["file"] = args.file
    stats["out"] = args.out
    stats["warnings"] = caught
    if args.json:
        print(json.dumps(stats, indent=1, default=float))
    else:
        for msg in caught:
            print(f"warning: {msg}")
        print(f"{surface.name}: {args.variant} SH nmax={args.nmax} -> {args.out} "
              f"({out.n_faces} triangles)")
        print(f"  fit {stats['fit_time_s'] * 1e3:.1f} ms, parameterisation "
              f"{stats['param_time_s'] * 1e3:.1f} ms, condition {stats['condition_number']:.3g}")
        print(f"  residual rms {stats['residual_rms_rel']:.3e} d_eq, distance rms "
              f"{stats['rms_dist']:.3e} max {stats['max_dist']:.3e} d_eq, volume error "
              f"{stats['volume_error']:+.3e}")
        print(f"  two-sided: mean {stats['mean_dist_sym']:.3e} Hausdorff "
              f"{stats['hausdorff_dist']:.3e} d_eq; "
              + ("valid" if stats["valid"] else "INVALID: " + "; ".join(stats["defects"])))
        if "repair" in stats:
            rep = stats["repair"]
            print("  repair: " + ("applied, " if rep["repaired"] else "not applied, ")
                  + rep["reason"])
        if args.variant == "cartesian":
            print(f"  map: {stats['flipped_faces']} flipped faces, degree {stats['degree']:.6f}, "
                  f"log area ratio std {stats['log_area_ratio_std']:.3f}")
    return 0


def _load_groups(names: list[str], limit: int | None) -> dict:
    from ..shapes.datasets import load_dataset

    groups = {}
    for name in names:
        surfs = list(load_dataset(name))
        groups[name] = surfs[:limit] if limit else surfs
    return groups


def run_convergence(args) -> int:
    """The error against run time study over data sets; rank 0 writes and prints."""
    import csv
    import json
    import time
    from pathlib import Path

    from ..parallel.comm import is_parallel_run
    from ..shapes.convergence import aggregate, plot_study, run_study

    comm = None
    if is_parallel_run():
        from ..parallel.comm import init_mpi

        comm = init_mpi()
    rank = comm.Get_rank() if comm is not None else 0
    names = [x.strip() for x in args.dataset.split(",") if x.strip()]
    variants = [x.strip() for x in args.variants.split(",") if x.strip()]
    from ..errors import ConfigError

    for v in variants:
        if v not in ("spherical", "cartesian"):
            raise ConfigError(f"--variants: unknown variant {v!r} (spherical, cartesian)")
    nmaxs = parse_nmax(args.nmax)
    t0 = time.perf_counter()
    groups = _load_groups(names, args.limit) if rank == 0 else None
    if comm is not None:
        groups = comm.bcast(groups, root=0)
    t_load = time.perf_counter() - t0
    from ..shapes.warn import collected_warnings

    with collected_warnings() as caught:
        records = run_study(groups, variants, nmaxs, args.level, comm)
    wall = time.perf_counter() - t0
    if rank != 0:
        return 0
    rows = aggregate(records)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "records.json").write_text(json.dumps(records, indent=0, default=float))
    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_study(records, out / "convergence.png")
    summary = {
        "datasets": {k: len(v) for k, v in groups.items()},
        "variants": variants,
        "nmax": nmaxs,
        "level": args.level,
        "ranks": comm.Get_size() if comm is not None else 1,
        "load_time_s": t_load,
        "wall_time_s": wall,
        "records": len(records),
        "flipped_faces_total": int(sum(r.get("flipped_faces", 0) for r in records)),
        "files": {"records": str(out / "records.json"), "table": str(out / "table.csv"),
                  "plot": str(out / "convergence.png")},
        "aggregate": rows,
        "warnings": caught,  # rank 0's
    }
    if args.json:
        print(json.dumps(summary, indent=1, default=float))
    else:
        for msg in caught:
            print(f"warning: {msg}")
        print(f"{len(records)} records in {wall:.1f} s -> {out}")
        for r in rows:
            print(f"  {r['group']:8s} {r['variant']:9s} nmax={r['nmax']:2d} "
                  f"rms {r['rms_dist_median']:.2e} max {r['max_dist_median']:.2e} "
                  f"fit {r['fit_time_s_median'] * 1e3:.1f} ms")
    return 0


def _register_indices(sub) -> None:
    """Add ``indices`` to the ``hpcfdem shapes`` subparsers."""
    p = sub.add_parser("indices", help="shape indices of surface files (table or JSON)")
    p.add_argument("files", nargs="+", metavar="FILE", help="surface files (stl, obj, ply, anm…)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object: {file: {index: value}} (+ warnings if any)")
    p.add_argument(
        "--unit",
        type=float,
        default=None,
        help="metres per file unit (mesh files default 1.0, anm files micrometres)",
    )
    p.add_argument(
        "--no-roundness",
        action="store_true",
        help="skip the inscribed sphere and roundness (faster; printed as NaN)",
    )
    p.add_argument(
        "--curvature",
        choices=("mean", "k1"),
        default="mean",
        help="curvature used to find the corners (default: mean curvature H)",
    )
    p.set_defaults(func=run_indices)


def run_indices(args) -> int:
    """Compute and print the indices of every file; returns 0."""
    import json
    import math

    from ..shapes.indices import INDEX_KEYS, shape_indices
    from ..shapes.io import read_surface
    from ..shapes.roundness import RoundnessParams
    from ..shapes.warn import collected_warnings

    params = RoundnessParams(curvature=args.curvature)
    results, warned = {}, {}
    for path in args.files:
        with collected_warnings() as caught:  # one line each, in the file's record
            surface = read_surface(path, unit=args.unit)
            results[path] = shape_indices(
                surface, roundness_params=params, with_roundness=not args.no_roundness
            )
        warned[path] = caught
    if args.json:
        clean = {
            p: {k: (None if isinstance(x, float) and math.isnan(x) else x) for k, x in d.items()}
            for p, d in results.items()
        }
        for p, w in warned.items():
            if w:  # the key is there only when the file drew a warning
                clean[p]["warnings"] = w
        print(json.dumps(clean, indent=1))
        return 0
    for path, d in results.items():
        print(path)
        for msg in warned[path]:
            print(f"  warning: {msg}")
        for k in INDEX_KEYS:
            print(f"  {k:20s} {d[k]:.6g}")
    return 0

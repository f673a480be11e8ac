"""``hpcfdem grains list | export | check | from-ct``: grain data sets, file validation, CT.

list      the bundled data sets (counts, star-shapedness, aspect ratios)
export    every surface of a data set to mesh files
check     validate grain files, one line each, exit 2 if any is bad
from-ct   a CT voxel stack (TIFF, folder of slices, .npy, HDF5) to one validated surface
          file per labelled grain plus manifest.json (:func:`hpcfdem.shapes.ct.export_ct_grains`)

Kept light: the heavy modules are imported inside the run functions.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}


def register(sub, help_: str) -> None:
    """Add ``hpcfdem grains`` and its subcommands to the CLI."""
    p = sub.add_parser("grains", help=help_)
    inner = p.add_subparsers(dest="grains_command", metavar="SUBCOMMAND")

    pl = inner.add_parser("list", help="data sets, counts, star-shapedness (builds if needed)",
                          description="Counts, aspect ratios, build time and two star tests "
                          "per data set: non_star_fraction (rays from the centroid, folds "
                          "under 2 %% of the radius ignored) and strict (20000 rays, every "
                          "fold counts: hpcfdem.shapes.nonstar).")  # fmt: skip
    pl.add_argument("--json", action="store_true", help="one JSON object")
    pl.add_argument("--rebuild", action="store_true", help="ignore the cache")
    pl.set_defaults(func=_run_list)

    pe = inner.add_parser("export", help="write every surface of a data set")
    pe.add_argument("name", help="data set (lbs82, frag46)")
    pe.add_argument("--format", default="stl", choices=["stl", "obj", "ply", "off", "vtk",
                                                         "vtu"])  # fmt: skip
    pe.add_argument("--out", required=True, help="output folder")
    pe.add_argument("--unit", default="m", choices=sorted(UNITS), help="unit of the files")
    pe.set_defaults(func=_run_export)

    pc = inner.add_parser("check", help="validate grain files (one line each; exit 2 if bad)")
    pc.add_argument("files", nargs="+", help="surface / anm files or folders of them")
    pc.add_argument("--json", action="store_true", help="one JSON object")
    pc.add_argument("--unit", default=None, choices=sorted(UNITS),
                    help="unit of mesh files (default m; anm files default um)")
    pc.add_argument("--shells", default="largest", choices=["largest", "error"],
                    help="several shells: keep the largest (warning) or fail")
    pc.add_argument("--allow-genus", action="store_true", help="genus != 0 is only a warning")
    pc.add_argument("--rays", type=int, default=4000, help="rays of the star test")
    pc.set_defaults(func=_run_check)

    pf = inner.add_parser(
        "from-ct", help="CT voxel stack -> one validated surface per labelled grain + manifest",
        description="Segment a CT voxel stack (2-D median filter, Otsu or given threshold, "
        "26-connected labels, marching cubes, reduction to --target-faces triangles) and write "
        "OUT/grain_0001.FMT, ... (largest grain first, coordinates in metres) and "
        "OUT/manifest.json (file, voxel count, volume [m^3], equivalent diameter [m], valid, "
        "defects of every grain). Every surface is validated as written; an invalid one is "
        "written but flagged. Exit status 0 if all are valid, 1 if some are not, 2 on bad input.",
    )
    pf.add_argument("stack", help="a .tif/.tiff multi-page file, a folder of 2-D slices "
                    "(.tif, .png, .npy; sorted by name), a 3-D .npy, or .h5/.hdf5 "
                    "(FILE.h5:/dataset or --dataset)")  # fmt: skip
    pf.add_argument("--out", required=True, help="output folder")
    pf.add_argument("--voxel-size", type=float, default=None, metavar="M",
                    help="voxel edge [m]; required unless the file carries it: HDF5 attribute "
                    "voxel_size / voxel_size_m [m] or element_size_um / voxel_size_um / "
                    "pixel_size_um [um] on the dataset or a parent group; TIFF ImageJ unit + "
                    "XResolution, or XResolution with ResolutionUnit inch/cm (read by tifffile). "
                    "A given value wins over the file's")  # fmt: skip
    pf.add_argument("--dataset", default=None, help="HDF5 dataset (default: the only 3-D one)")
    pf.add_argument("--format", default="stl", choices=["stl", "ply", "obj"],
                    help="surface file format (binary STL / PLY; coordinates in metres)")
    pf.add_argument("--threshold", type=float, default=None,
                    help="grey-value threshold (default: Otsu's of the filtered stack)")
    pf.add_argument("--min-voxels", type=int, default=100,
                    help="smallest label kept as a grain [voxels]")
    pf.add_argument("--max-grains", type=int, default=None, help="keep the N largest grains")
    pf.add_argument("--median-size", type=int, default=3,
                    help="2-D median filter size per slice [voxels] (1 = none)")
    pf.add_argument("--target-faces", type=int, default=1500, help="triangles per surface")
    pf.add_argument("--json", action="store_true", help="print the manifest as JSON")
    pf.set_defaults(func=_run_from_ct)

    def _help(args):
        p.print_help()
        return 2

    p.set_defaults(func=_help)


def _run_list(args) -> int:
    from ..shapes.datasets import cache_path, dataset_names, dataset_summary, load_dataset

    rows = []
    for name in dataset_names():
        cached = cache_path(name).exists() and not args.rebuild
        if not cached:
            print(f"building {name} (cached afterwards) ...", file=sys.stderr, flush=True)
        if args.rebuild:
            _, info = load_dataset(name, rebuild=True, with_info=True)
        else:
            info = dataset_summary(name)
        row = {k: v for k, v in info.items() if k not in ("star_shaped", "multi_hit_fraction")}
        row["cached_before"] = cached
        row["cache_file"] = str(cache_path(name))
        rows.append(row)
    if args.json:
        print(json.dumps({"datasets": rows}, indent=1))
    else:
        for r in rows:
            a = r["aspect_ratio_L_over_S"]
            st = r.get("strict", {})
            strict = (f"  strict: >= 1 % multi-hit {st['at_least_1pc']:.2f}, median "
                      f"{100 * st['multi_hit_fraction_median']:.2f} %" if st else "")
            print(f"{r['name']:8s} {r['count']:4d} grains  non-star {r['non_star_fraction']:.2f}"
                  f"{strict}  L/S {a['min']:.2f}-{a['max']:.2f} (median {a['median']:.2f})  "
                  f"built in {r['build_seconds']:.0f} s")  # fmt: skip
    return 0


def _run_export(args) -> int:
    from ..shapes.datasets import export_dataset

    paths = export_dataset(args.name, args.out, fmt=args.format, unit=UNITS[args.unit])
    print(f"wrote {len(paths)} {args.format.upper()} files to {args.out}")
    return 0


def _expand(files: list[str]) -> list[Path]:
    out = []
    for f in files:
        p = Path(f)
        if p.is_dir():
            out.extend(sorted(q for q in p.iterdir() if q.is_file()))
        else:
            out.append(p)
    return out


def _check_one(path: Path, args) -> dict:
    from ..errors import HpcfdemError
    from ..shapes.io import read_surface_with_report
    from ..shapes.star import is_star_shaped

    unit = UNITS[args.unit] if args.unit else None
    try:
        s, rep = read_surface_with_report(path, unit=unit, shells=args.shells,
                                          require_genus0=not args.allow_genus)  # fmt: skip
        star, frac = is_star_shaped(s, n_rays=args.rays)
    except HpcfdemError as exc:
        return {"file": str(path), "ok": False, "error": str(exc)}
    except Exception as exc:  # never a traceback: report it as this file's problem
        return {"file": str(path), "ok": False,
                "error": f"{path}: internal error {type(exc).__name__}: {exc}"}  # fmt: skip
    return {"file": str(path), "ok": True, "genus": rep.genus, "n_vertices": rep.n_vertices,
            "n_faces": rep.n_faces, "shells": rep.n_shells, "volume_m3": rep.volume_m3,
            "equivalent_diameter_m": rep.equivalent_diameter_m, "star_shaped": star,
            "multi_hit_fraction": frac, "repairs": rep.notes,
            "warnings": rep.warnings}  # fmt: skip


def _run_check(args) -> int:
    results = [_check_one(p, args) for p in _expand(args.files)]
    bad = sum(not r["ok"] for r in results)
    if args.json:
        print(json.dumps({"files": results, "bad": bad, "checked": len(results)}, indent=1))
    else:
        for r in results:
            if not r["ok"]:
                err, name = r["error"], r["file"]
                rest = err[len(name):] if err.startswith(name + ":") else ": " + err
                print(f"BAD  {name}{rest}")
                continue
            extra = ""
            if r["repairs"]:
                extra += " | repaired: " + "; ".join(r["repairs"])
            if r["warnings"]:
                extra += " | warning: " + "; ".join(r["warnings"])
            print(f"OK   {r['file']}: genus {r['genus']}, {r['n_faces']} triangles, "
                  f"V = {r['volume_m3']:.4g} m^3, d_eq = {r['equivalent_diameter_m']:.4g} m, "
                  f"{'star' if r['star_shaped'] else 'NOT star'}-shaped (multi-hit "
                  f"{r['multi_hit_fraction']:.4f}){extra}")  # fmt: skip
        print(f"{len(results) - bad} of {len(results)} files valid", file=sys.stderr)
    return 2 if bad else 0


def _run_from_ct(args) -> int:
    from ..errors import GrainFileError
    from ..shapes.ct import export_ct_grains, read_voxel_size

    voxel_size, where = args.voxel_size, "--voxel-size"
    if voxel_size is None:
        voxel_size, where = read_voxel_size(args.stack, dataset=args.dataset)
        if voxel_size is None:
            raise GrainFileError(
                f"{args.stack}: the stack carries no voxel size (no HDF5 voxel_size / "
                "element_size_um attribute, no TIFF resolution tag); give --voxel-size METRES"
            )
    elif not voxel_size > 0:
        raise GrainFileError(f"{args.stack}: --voxel-size must be positive, got {voxel_size}")
    man = export_ct_grains(args.stack, args.out, voxel_size, dataset=args.dataset,
                           fmt=args.format, voxel_size_from=where, threshold=args.threshold,
                           min_voxels=args.min_voxels, max_grains=args.max_grains,
                           median_size=args.median_size,
                           target_faces=args.target_faces)  # fmt: skip
    bad = man["n_invalid"]
    if args.json:
        print(json.dumps(man, indent=1))
    else:
        for g in man["grains"]:
            state = "OK " if g["valid"] else "BAD"
            extra = "" if g["valid"] else " | " + "; ".join(g["defects"])
            print(f"{state} {g['file']}: {g['voxels']} voxels, V = {g['volume_m3']:.4g} m^3 "
                  f"(voxels {g['voxel_volume_m3']:.4g}), d_eq = "
                  f"{g['equivalent_diameter_m']:.4g} m, {g['n_faces']} triangles"
                  f"{extra}")  # fmt: skip
        for f in man["failed"]:
            print(f"SKIPPED label {f['label']} ({f['voxels']} voxels): {f['error']}")
    print(f"{man['n_grains']} grains from {args.stack} (voxel {voxel_size:g} m from {where}, "
          f"threshold {man['threshold']:.4g}) written to {args.out}; {bad} invalid, "
          f"{len(man['failed'])} skipped; manifest {man['manifest']}", file=sys.stderr)  # fmt: skip
    return 1 if bad else 0

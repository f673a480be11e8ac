"""Census of invalid SH outputs: every grain of the data sets × variant at one nmax, level.

    python -m hpcfdem.bench.census [--datasets lbs82,frag46] [--variants spherical,cartesian]
                                   [--nmax 15] [--level 4 | --levels 1,2,3,4] [--limit N]
                                   [--records FILE] [--indices]

Each surface is reconstructed by :func:`hpcfdem.shapes.reconstruct.reconstruct` (with
the two-sided errors) and its output judged by
:func:`hpcfdem.shapes.validate.surface_defects`, before and after the local repair of
folds (:func:`hpcfdem.shapes.repair.repair_output`). Prints one JSON object: per data set,
variant and level the number of surfaces, of invalid outputs as evaluated
(``invalid_as_evaluated``) and after the repair (``invalid``), of accepted repairs with the
largest index change among them, of invalid outputs that the old
extent/volume check calls ``sane``, the count per defect name, the median and maximum of
the one-sided max distance and of the Hausdorff distance (/ d_eq), and the grain of the
largest number of crossing pairs. ``--indices`` adds the relative errors
|x_SH − x_orig| / x_orig of :data:`INDEX_ERROR_KEYS` (the report's
:func:`hpcfdem.report.shapes.original_indices` and ``reconstruction_indices``, so the
figures are those of Fig. 3) and their median and mean over the valid outputs.
``--records`` also writes every surface's record.

Public
------
census_record(surface, group, variant, nmax, level, indices)   one surface's verdict, errors
summarise(records)                             the per data set × variant × level table
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

INDEX_ERROR_KEYS = ("aspect_ratio", "roundness", "sphericity", "convexity")


def _index_errors(surface, model, out) -> dict:
    """err_<key> of :data:`INDEX_ERROR_KEYS` (NaN where the indices cannot be computed)."""
    from ..errors import HpcfdemError
    from ..report.shapes import original_indices, reconstruction_indices, relative_errors

    try:
        e = relative_errors(original_indices(surface), reconstruction_indices(model, out),
                            INDEX_ERROR_KEYS)  # fmt: skip
    except HpcfdemError:  # an inverted output has no indices
        e = {k: math.nan for k in INDEX_ERROR_KEYS}
    return {f"err_{k}": v for k, v in e.items()}


def census_record(surface, group: str, variant: str, nmax: int, level: int,
                  indices: bool = False) -> dict:  # fmt: skip
    """Verdict and errors of one reconstruction (a dict of plain values): valid, defects,
    valid_as_evaluated (before the repair), repair (its record when attempted),
    self_intersecting_pairs, sane, the one- and two-sided distances / d_eq, the fit's
    condition_number and, for spherical SH, largest_gap_deg, multi_hit_fraction and
    miss_fraction of its sampling; ``indices`` adds the relative index errors err_<key>
    of :data:`INDEX_ERROR_KEYS`."""
    from ..shapes.reconstruct import reconstruct

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, out, st = reconstruct(surface, variant, nmax, level, errors=True, warn=False)
        rec = {"group": group, "grain": surface.name, "variant": variant, "nmax": nmax,
               "level": level, "valid": st["valid"], "defects": st["defects"],
               "valid_as_evaluated": st["valid_as_evaluated"],
               "self_intersecting_pairs": st["self_intersecting_pairs"], "sane": st["sane"],
               "rms_dist": st["rms_dist"], "max_dist": st["max_dist"],
               "mean_dist_sym": st["mean_dist_sym"], "hausdorff_dist": st["hausdorff_dist"],
               "condition_number": st["condition_number"]}
        if "repair" in st:
            rec["repair"] = st["repair"]
        for k in ("largest_gap_deg", "multi_hit_fraction", "miss_fraction"):
            if k in st:  # spherical SH: the sampling's coverage and folds
                rec[k] = st[k]
        if indices:
            rec.update(_index_errors(surface, model, out))
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def summarise(records: list[dict]) -> list[dict]:
    """Rows per (group, variant, level): counts of invalid outputs before and after the
    repair and of each defect name (after), the accepted repairs (count, vertices moved,
    largest index change), the median condition number and, for records with index
    errors, their median and mean over the valid outputs (err_<key>_median,
    err_<key>_mean)."""
    import numpy as np

    rows = []
    for g, v, lev in sorted({(r["group"], r["variant"], r["level"]) for r in records}):
        sel = [r for r in records if (r["group"], r["variant"], r["level"]) == (g, v, lev)]
        bad = [r for r in sel if not r["valid"]]
        fixed = [r["repair"] for r in sel if r.get("repair", {}).get("repaired")]
        tried = [r["repair"] for r in sel if r.get("repair", {}).get("attempted")]
        names: dict[str, int] = {}
        for r in bad:
            for n in sorted({d.split(":")[0] for d in r["defects"]}):
                names[n] = names.get(n, 0) + 1
        worst = max(sel, key=lambda r: r["self_intersecting_pairs"] or 0)
        row = {
            "group": g, "variant": v, "level": lev, "triangles": 20 * 4**lev,
            "surfaces": len(sel),
            "invalid_as_evaluated": sum(not r.get("valid_as_evaluated", r["valid"])
                                        for r in sel),
            "invalid": len(bad),
            "repairs_attempted": len(tried), "repaired": len(fixed),
            "repaired_vertices_max": max((x["moved_vertices"] for x in fixed), default=0),
            "repaired_index_change_max": max((x["max_index_change"] for x in fixed),
                                             default=None),
            "refused_index_change_min": min((x["max_index_change"] for x in tried
                                             if not x["repaired"]
                                             and x["max_index_change"] is not None),
                                            default=None),
            "invalid_but_sane": sum(r["sane"] for r in bad), "defects": names,
            "max_dist_median": float(np.median([r["max_dist"] for r in sel])),
            "max_dist_max": float(max(r["max_dist"] for r in sel)),
            "hausdorff_dist_median": float(np.median([r["hausdorff_dist"] for r in sel])),
            "hausdorff_dist_max": float(max(r["hausdorff_dist"] for r in sel)),
            "most_crossings": {"grain": worst["grain"],
                               "pairs": worst["self_intersecting_pairs"],
                               "rms_dist": worst["rms_dist"], "max_dist": worst["max_dist"],
                               "hausdorff_dist": worst["hausdorff_dist"]},
        }
        if all("condition_number" in r for r in sel):
            row["condition_number_median"] = float(np.median([r["condition_number"]
                                                              for r in sel]))
        for k in INDEX_ERROR_KEYS:
            e = np.array([r[f"err_{k}"] for r in sel if r["valid"] and f"err_{k}" in r], float)
            e = e[np.isfinite(e)]
            if e.size:
                row[f"err_{k}_median"] = float(np.median(e))
                row[f"err_{k}_mean"] = float(e.mean())
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the census and print the JSON summary; returns 0."""
    from ..shapes.datasets import load_dataset

    ap = argparse.ArgumentParser(prog="python -m hpcfdem.bench.census", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--datasets", default="lbs82,frag46")
    ap.add_argument("--variants", default="spherical,cartesian")
    ap.add_argument("--nmax", type=int, default=15)
    ap.add_argument("--level", type=int, default=4)
    ap.add_argument("--levels", default=None,
                    help="comma list of geodesic levels (overrides --level), e.g. 1,2,3,4")
    ap.add_argument("--limit", type=int, default=None, help="first N surfaces of each set")
    ap.add_argument("--records", default=None, help="also write every record (JSON)")
    ap.add_argument("--indices", action="store_true",
                    help="also the relative errors of Ar, roundness, sphericity, convexity")
    a = ap.parse_args(argv)
    levels = ([int(x) for x in a.levels.split(",") if x.strip()] if a.levels
              else [a.level])
    t0, c0 = time.perf_counter(), time.process_time()
    records = []
    for ds in [x for x in a.datasets.split(",") if x]:
        surfs = list(load_dataset(ds))[: a.limit]
        for var in [x for x in a.variants.split(",") if x]:
            records += [census_record(s, ds, var, a.nmax, lev, a.indices)
                        for s in surfs for lev in levels]
    if a.records:
        with open(a.records, "w") as fh:
            json.dump(records, fh, indent=0)
    print(json.dumps({"nmax": a.nmax, "levels": levels, "wall_s": time.perf_counter() - t0,
                      "cpu_s": time.process_time() - c0, "rows": summarise(records)},
                     indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Own geometry kernels against the library's, CPU time in one run, and their agreement.

    python -m hpcfdem.bench.geometry [--dataset frag46] [--limit 6] [--repeat 3]

On the first ``limit`` surfaces of a data set (each ~1500 triangles), every figure the CPU
time (``time.process_time``, the sum over ``repeat`` calls; on a shared machine it does
not depend on the other jobs' load) and the ratio own / library or old / new:

- ``star``: the depth-floored star test (:func:`hpcfdem.shapes.star.is_star_shaped`),
  one distance query per multi-hit ray (:func:`hpcfdem.shapes.star.pocket_depth`, the
  reference) against the batched test; ``same_fractions`` says the verdicts agree.
- ``gaussian``: the angle deficit 2π − Σθ summed over corners by numpy against trimesh's
  ``vertex_defects`` (:func:`hpcfdem.shapes.curvature.angle_deficits`); max difference.
- ``winding``: the numba generalised winding number
  (:func:`hpcfdem.shapes.inscribed.winding_numbers`) against ``Trimesh.contains`` on a
  grid of points over the bounding box; agreement of inside (w > 0.5) with contains.
- ``mean_curvature``: the cotangent mean curvature (:func:`hpcfdem.shapes.curvature.
  curvatures`) against ``trimesh.curvature.discrete_mean_curvature_measure`` at the
  vertices with a ball of the mean edge length, divided by the ball area; the
  correlation of the two estimators.

``Trimesh.contains`` and the mean-curvature measure need rtree, which the project does
not pin: without it those two report ``"library": "unavailable (needs rtree)"``.
Prints one JSON object.

Public
------
star_ray_by_ray(surface, n_rays, min_depth)   the star fraction, one query per ray
main(argv)   run and print
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def _cpu(fn, repeat):
    """(result of the last call, CPU seconds of ``repeat`` calls)."""
    c0 = time.process_time()
    for _ in range(repeat):
        out = fn()
    return out, time.process_time() - c0


def star_ray_by_ray(surface, n_rays=4000, min_depth=None):
    """The star fraction with one pocket_depth call per multi-hit ray (the reference)."""
    from ..shapes.star import MIN_DEPTH, fibonacci_directions, pocket_depth, ray_hits
    from ..shapes.surface import enclosed_volume, equivalent_diameter, volume_centroid

    min_depth = MIN_DEPTH if min_depth is None else min_depth
    c = volume_centroid(surface.vertices, surface.faces)
    dirs = fibonacci_directions(n_rays)
    counts, _ = ray_hits(surface, c, dirs)
    r_eq = 0.5 * equivalent_diameter(enclosed_volume(surface.vertices, surface.faces))
    multi = counts != 1
    for i in np.nonzero(counts > 1)[0]:
        multi[i] = pocket_depth(surface, c, dirs[i]) > min_depth * r_eq
    return float(np.count_nonzero(multi)) / n_rays


def _angle_deficit_numpy(v, f):
    """2π − Σθ per vertex by numpy (the formula the curvature module used)."""
    from ..shapes.curvature import _face_geometry

    angles = _face_geometry(v, f)[5]
    s = np.zeros(len(v))
    for c in range(3):
        np.add.at(s, f[:, c], angles[:, c])
    return 2.0 * np.pi - s


def _has_rtree() -> bool:
    try:
        import rtree  # noqa: F401
    except ImportError:
        return False
    return True


def _ratio(a, b):
    return float(a / b) if b > 0 else float("nan")


def main(argv: list[str] | None = None) -> int:
    """Run the comparisons and print one JSON object; returns 0."""
    import trimesh

    from ..bench.machine import machine_info
    from ..shapes.curvature import angle_deficits, curvatures
    from ..shapes.datasets import load_dataset
    from ..shapes.inscribed import winding_numbers
    from ..shapes.star import is_star_shaped

    ap = argparse.ArgumentParser(prog="python -m hpcfdem.bench.geometry", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="frag46")
    ap.add_argument("--limit", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--grid", type=int, default=12, help="winding test: grid points per axis")
    a = ap.parse_args(argv)
    surfs = list(load_dataset(a.dataset))[: a.limit]
    rtree = _has_rtree()
    # compile the numba kernels outside the timings
    is_star_shaped(surfs[0], n_rays=50)
    winding_numbers(surfs[0].vertices[:2], surfs[0].vertices, surfs[0].faces)
    t = dict.fromkeys(("star_old", "star_new", "gauss_old", "gauss_new", "wind_own",
                       "wind_lib", "mean_own", "mean_lib"), 0.0)  # fmt: skip
    same, gdiff, agree, corr = [], [], [], []
    for s in surfs:
        v, f = s.vertices, s.faces
        old, dt = _cpu(lambda s=s: star_ray_by_ray(s), 1)
        t["star_old"] += dt
        new, dt = _cpu(lambda s=s: is_star_shaped(s)[1], 1)
        t["star_new"] += dt
        same.append(old == new)
        g0, dt = _cpu(lambda v=v, f=f: _angle_deficit_numpy(v, f), a.repeat)
        t["gauss_old"] += dt
        g1, dt = _cpu(lambda v=v, f=f: angle_deficits(v, f), a.repeat)
        t["gauss_new"] += dt
        gdiff.append(float(np.abs(g0 - g1).max()))
        lo, hi = v.min(axis=0), v.max(axis=0)
        ax = [np.linspace(lo[k], hi[k], a.grid) for k in range(3)]
        p = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
        w, dt = _cpu(lambda p=p, v=v, f=f: winding_numbers(p, v, f), a.repeat)
        t["wind_own"] += dt
        h, dt = _cpu(lambda v=v, f=f: curvatures(v, f)["mean"], a.repeat)
        t["mean_own"] += dt
        if rtree:
            mesh = trimesh.Trimesh(v, f, process=False)
            inside, dt = _cpu(lambda p=p, v=v, f=f: trimesh.Trimesh(v, f, process=False)
                              .contains(p), a.repeat)  # fmt: skip
            t["wind_lib"] += dt
            agree.append(float(np.mean(inside == (w > 0.5))))
            rad = float(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean())
            hm, dt = _cpu(lambda v=v, f=f, rad=rad: trimesh.curvature
                          .discrete_mean_curvature_measure(trimesh.Trimesh(v, f, process=False),
                                                           v, rad), a.repeat)  # fmt: skip
            t["mean_lib"] += dt
            corr.append(float(np.corrcoef(h, hm / (np.pi * rad * rad))[0, 1]))
            del mesh
    unavailable = "unavailable (needs rtree)"
    out = {
        "dataset": a.dataset, "surfaces": len(surfs), "repeat": a.repeat,
        "faces_median": int(np.median([s.n_faces for s in surfs])),
        "star": {"ray_by_ray_cpu_s": t["star_old"], "batched_cpu_s": t["star_new"],
                 "speedup": _ratio(t["star_old"], t["star_new"]),
                 "same_fractions": bool(all(same))},
        "gaussian": {"numpy_cpu_s": t["gauss_old"], "trimesh_cpu_s": t["gauss_new"],
                     "numpy_over_trimesh": _ratio(t["gauss_old"], t["gauss_new"]),
                     "max_abs_diff_rad": max(gdiff)},
        "winding": {"points_per_surface": a.grid**3, "own_numba_cpu_s": t["wind_own"],
                    "library": (
                        {"trimesh_contains_cpu_s": t["wind_lib"],
                         "trimesh_over_own": _ratio(t["wind_lib"], t["wind_own"]),
                         "agreement": min(agree)} if rtree else unavailable)},
        "mean_curvature": {"own_cotangent_cpu_s": t["mean_own"],
                           "library": (
                               {"trimesh_measure_cpu_s": t["mean_lib"],
                                "trimesh_over_own": _ratio(t["mean_lib"], t["mean_own"]),
                                "correlation_min": min(corr)} if rtree else unavailable)},
        "trimesh": trimesh.__version__,
        "machine": machine_info(),
    }  # fmt: skip
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

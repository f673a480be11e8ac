"""Strict non-star census: rays from the centroid that cross the surface more than once.

Every fold counts. From the volume centroid c of a closed surface, ``n_rays`` near-uniform
(Fibonacci, :func:`hpcfdem.shapes.star.fibonacci_directions`) rays c + t·d, t > 0, are
intersected with the triangles by trimesh's ray–triangle test (ray–plane intersection,
then barycentric containment). Hits of one ray closer than
``merge_tol`` × the bounding-box diagonal are one crossing (a ray through a shared edge or
vertex hits two or more triangles at one point). A ray is *multi-hit* when its number of
distinct crossings is not 1 (several crossings: a fold or pocket in that direction; none:
c lies outside the solid), and

    multi_hit_fraction = (# multi-hit rays) / n_rays.

Unlike :func:`hpcfdem.shapes.star.is_star_shaped` there is no depth floor: a re-entrant
gap counts however shallow it is. A surface is called non-star here when
``multi_hit_fraction >= star_tol`` (default 1 / n_rays: one ray).

trimesh's own broad phase (``RayMeshIntersector``) queries an rtree index, which the
project does not pin, and loops over rays in Python. All rays here share one origin, so
the broad phase is a cone test instead (:func:`_candidate_pairs`: a cKDTree of the
directions queried with each triangle's angular cap); the narrow phase is trimesh's
(``trimesh.intersections.planes_lines``, ``trimesh.triangles.points_to_barycentric`` with
trimesh's tolerance), exactly as ``trimesh.ray.ray_triangle.ray_triangle_id`` runs it.

Public
------
multi_hit_fraction(surface, n_rays=20000, center=None) -> float
ray_crossings(surface, center, directions) -> (n,) distinct crossings per ray
census(surfaces, n_rays=20000) -> dict      non-star fraction, median multi-hit fraction
main(argv)   ``python -m hpcfdem.shapes.nonstar [--dataset frag46 | --file NPZ] [--rays N]
             [--json]``
"""

from __future__ import annotations

import numpy as np

from .surface import Surface, volume_centroid

N_RAYS = 20000  # 1 % of the rays = 200 rays: the census resolves 0.005 %
MERGE_TOL = 1e-7  # hits closer than this × bbox diagonal are one crossing
_WIDE = np.deg2rad(80.0)  # cone caps wider than this pair a triangle with every ray


def _candidate_pairs(tri: np.ndarray, c: np.ndarray, d: np.ndarray):
    """(ray, triangle) index pairs (k,), (k,) such that ray d[ray] may hit tri[triangle].

    A ray from c meets a triangle only inside the triangle's cone seen from c; the cone
    lies inside the spherical cap around the normalised mean of its vertex directions
    whose radius is the largest vertex angle (a cap narrower than a hemisphere is
    geodesically convex). Triangles whose cap is wider than ``_WIDE`` (c on or next to
    them) are paired with every ray.
    """
    from scipy.spatial import cKDTree

    u = tri - c
    u /= np.maximum(np.linalg.norm(u, axis=2), 1e-300)[..., None]
    m = u.sum(axis=1)
    m /= np.maximum(np.linalg.norm(m, axis=1), 1e-300)[:, None]
    cos_r = np.einsum("tkj,tj->tk", u, m).min(axis=1)
    wide = cos_r < np.cos(_WIDE)
    chord = np.sqrt(np.maximum(2.0 - 2.0 * cos_r, 0.0)) * (1 + 1e-9) + 1e-12
    tree = cKDTree(d)
    near = tree.query_ball_point(np.where(wide[:, None], 0.0, m), np.where(wide, 0.0, chord))
    sizes = np.array([len(x) for x in near])
    t_idx = np.repeat(np.arange(len(tri)), sizes)
    r_idx = np.concatenate([np.asarray(x, np.int64) for x in near] + [np.zeros(0, np.int64)])
    if wide.any():
        w = np.flatnonzero(wide)
        keep = ~wide[t_idx]
        t_idx = np.concatenate([t_idx[keep], np.repeat(w, len(d))])
        r_idx = np.concatenate([r_idx[keep], np.tile(np.arange(len(d)), len(w))])
    return r_idx, t_idx


def ray_crossings(
    surface: Surface, center: np.ndarray, directions: np.ndarray, merge_tol: float = MERGE_TOL
) -> np.ndarray:
    """Distinct crossings (n,) int of the rays ``center + t·d`` (t > 0) with the surface.

    ``center`` (3,) [m], ``directions`` (n, 3) unit vectors. Hits of one ray within
    ``merge_tol`` × the bounding-box diagonal of each other count once.
    """
    from trimesh.constants import tol as tm_tol
    from trimesh.intersections import planes_lines
    from trimesh.triangles import normals as tri_normals
    from trimesh.triangles import points_to_barycentric

    v = np.asarray(surface.vertices, np.float64)
    tri = v[np.asarray(surface.faces, np.int64)]
    c = np.asarray(center, np.float64)
    d = np.ascontiguousarray(directions, np.float64)
    normals, ok = tri_normals(tri)
    tri = tri[ok]  # trimesh returns normals of the non-degenerate triangles only
    ray, ti = _candidate_pairs(tri, c, d)
    # trimesh's narrow phase, as in trimesh.ray.ray_triangle.ray_triangle_id
    loc, valid = planes_lines(tri[ti, 0], normals[ti], np.broadcast_to(c, (len(ti), 3)), d[ray])
    ray, ti = ray[valid], ti[valid]
    bary = points_to_barycentric(tri[ti], loc)
    hit = ((bary > -tm_tol.zero) & (bary < 1 + tm_tol.zero)).all(axis=1)
    ray, loc = ray[hit], loc[hit]
    t = np.einsum("ij,ij->i", loc - c, d[ray])
    fwd = t > 0.0
    ray, t = ray[fwd], t[fwd]
    order = np.lexsort((t, ray))
    ray, t = ray[order], t[order]
    # a hit starts a new crossing unless it repeats the previous hit of the same ray
    gap = merge_tol * float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    new = np.ones(len(ray), bool)
    new[1:] = (ray[1:] != ray[:-1]) | (t[1:] - t[:-1] > gap)
    return np.bincount(ray[new], minlength=len(d))


def _counts(surface: Surface, n_rays: int, center) -> np.ndarray:
    from .star import fibonacci_directions

    c = volume_centroid(surface.vertices, surface.faces) if center is None else center
    return ray_crossings(surface, c, fibonacci_directions(n_rays))


def multi_hit_fraction(
    surface: Surface, n_rays: int = N_RAYS, center: np.ndarray | None = None
) -> float:
    """Fraction of ``n_rays`` Fibonacci rays from ``center`` (default: the volume
    centroid) whose number of distinct crossings is not 1 (module docstring)."""
    return float(np.count_nonzero(_counts(surface, n_rays, center) != 1)) / n_rays


def census(surfaces: list[Surface], n_rays: int = N_RAYS, star_tol: float | None = None) -> dict:
    """Strict non-star census of a list of closed surfaces, rays from each volume centroid.

    Returns ``count``, ``n_rays``, ``non_star_fraction`` (members with multi-hit fraction
    ≥ ``star_tol``, default one ray), ``at_least_1pc`` (members with ≥ 1 % multi-hit
    rays), ``centroid_outside`` (members whose centroid lies outside the solid: most rays
    cross an even number of times), ``multi_hit_fraction_median``, ``_p25``, ``_p75``,
    ``_max`` and the per-member ``multi_hit_fraction`` list; all fractions in [0, 1].
    """
    tol = 1.0 / n_rays if star_tol is None else star_tol
    fr, outside = [], []
    for s in surfaces:
        n = _counts(s, n_rays, None)
        fr.append(np.count_nonzero(n != 1) / n_rays)
        outside.append(np.count_nonzero(n % 2 == 0) > n_rays / 2)
    fr = np.array(fr)
    return {
        "count": len(surfaces),
        "n_rays": n_rays,
        "non_star_fraction": float(np.mean(fr >= tol)),
        "at_least_1pc": float(np.mean(fr >= 0.01)),
        "centroid_outside": float(np.mean(outside)),
        "multi_hit_fraction_median": float(np.median(fr)),
        "multi_hit_fraction_p25": float(np.percentile(fr, 25)),
        "multi_hit_fraction_p75": float(np.percentile(fr, 75)),
        "multi_hit_fraction_max": float(fr.max()),
        "multi_hit_fraction": [float(x) for x in fr],
    }


def main(argv: list[str] | None = None) -> int:
    """Print the strict census of a bundled data set (built and cached if needed), or of
    a data-set cache file (``--file``, e.g. an earlier build)."""
    import argparse
    import json

    from .datasets import cache_path, load_cache_file, load_dataset

    ap = argparse.ArgumentParser(prog="python -m hpcfdem.shapes.nonstar",
                                 description=__doc__.split("\n\n")[0])  # fmt: skip
    ap.add_argument("--dataset", default="frag46", help="bundled data set (default frag46)")
    ap.add_argument("--rays", type=int, default=N_RAYS, help="rays per surface")
    ap.add_argument("--file", default=None, metavar="NPZ",
                    help="a data-set cache file (data/cache/grains/NAME-HASH.npz) instead")
    ap.add_argument("--json", action="store_true", help="one JSON object, per-member list")
    args = ap.parse_args(argv)
    if args.file:
        surfaces, info = load_cache_file(args.file)
        name, where = info.get("name", args.dataset), args.file
    else:
        surfaces, info = load_dataset(args.dataset, with_info=True)
        name, where = args.dataset, str(cache_path(args.dataset))
    out = {"dataset": name, "cache_file": where, "build_seconds": info.get("build_seconds"),
           **census(surfaces, args.rays)}  # fmt: skip
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"{name}: {out['count']} surfaces, {args.rays} rays from the centroid; "
              f"non-star {out['non_star_fraction']:.2f}, >= 1 % multi-hit "
              f"{out['at_least_1pc']:.2f}, centroid outside {out['centroid_outside']:.2f}, "
              f"multi-hit fraction median "
              f"{100 * out['multi_hit_fraction_median']:.2f} % (quartiles "
              f"{100 * out['multi_hit_fraction_p25']:.2f}-"
              f"{100 * out['multi_hit_fraction_p75']:.2f} %, max "
              f"{100 * out['multi_hit_fraction_max']:.2f} %)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Named grain data sets, built from the project's coefficient files and cached.

``lbs82``  82 real grains: the first 82 Ottawa-sand ``anm`` files in sorted order
           (``data/vcctl/Ottawa-sand``; the source study used 82 Leighton Buzzard grains,
           a similar quartz sand). Each grain is scaled to a 1 mm volume-equivalent
           diameter (the file unit is taken as µm only for reporting), rendered by a
           virtual CT (:mod:`hpcfdem.shapes.voxelise`, 160 voxels across, PSF + noise) and
           run through :func:`hpcfdem.shapes.ct.ct_pipeline` to ~1500 triangles: the
           marching-cubes "original" that later stages reconstruct. The surface stays in
           the SH frame (origin = the anm expansion centre), so ``lbs82_coefficients()``
           scaled by ``meta["anm_scale_m_per_unit"]`` describes the same grain.
``frag46`` 46 angular fragments of the remaining 18 grains, cut by seeded fracture faces
           with a concave conchoidal scar, rib marks and self-affine roughness, rendered
           by the same virtual CT to ~1500 triangles (:mod:`hpcfdem.shapes.fragments`);
           every member is a valid genus-0 surface with a bijective sphere map, and most
           are clearly non-star (strict census: :mod:`hpcfdem.shapes.nonstar`).

Cache: ``data/cache/grains/<name>-<hash>.npz`` (git-ignored; ``HPCFDEM_CACHE`` overrides
the folder), the hash covering the procedure parameters, the code version of the
procedure and the SHA-256 of every input file, so a changed input or parameter rebuilds.
Builds use ``processes`` worker processes (default 2, ``HPCFDEM_BUILD_PROCESSES``).

Public
------
dataset_names() -> list[str]
dataset_params(name) -> dict
load_dataset(name, rebuild=False, processes=None) -> list[Surface]
load_cache_file(path) -> (list[Surface], info)   a cache file of any build
dataset_summary(name) -> dict        counts, star fractions (depth-floored and strict),
                                     aspect ratios, build time
lbs82_files(), frag46_parent_files()  the input anm files
lbs82_coefficients() -> list[(name, coeffs)]   complex (nmax+1)² arrays, file units
export_dataset(name, out_dir, fmt="stl") -> list[Path]
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError, GrainFileError
from .surface import Surface

ROOT = Path(__file__).resolve().parents[2]
CODE_VERSION = "grains-1"
SUMMARY_VERSION = 2  # 2: the strict (every fold) census of hpcfdem.shapes.nonstar

LBS82_PARAMS = {
    "procedure": "lbs82-v1",
    "count": 82,
    "d_eq_m": 1e-3,
    "voxels_across": 160,
    "noise": 0.05,
    "psf_sigma": 0.6,
    "median_size": 3,
    "target_faces": 1500,
    "seed": 82,
}


def data_dir() -> Path:
    """The project's data folder (``HPCFDEM_DATA`` overrides ``<repo>/data``)."""
    return Path(os.environ.get("HPCFDEM_DATA", ROOT / "data"))


def cache_dir() -> Path:
    """Where built data sets are cached (``HPCFDEM_CACHE`` or ``data/cache/grains``)."""
    env = os.environ.get("HPCFDEM_CACHE")
    return Path(env) if env else data_dir() / "cache" / "grains"


def ottawa_files() -> list[Path]:
    """All Ottawa-sand anm files, sorted by name."""
    d = data_dir() / "vcctl" / "Ottawa-sand"
    files = sorted(d.glob("*.dat"))
    if len(files) < 100:
        raise GrainFileError(f"{d}: expected 100 Ottawa-sand .dat files, found {len(files)}")
    return files


N_GRAIN_FILES = 82  # files 1..82 are lbs82, 83..100 the fragments' parents


def lbs82_files() -> list[Path]:
    """The first 82 Ottawa-sand files in sorted order (the ``lbs82`` grains)."""
    return ottawa_files()[:N_GRAIN_FILES][: LBS82_PARAMS["count"]]


def frag46_parent_files() -> list[Path]:
    """The 18 Ottawa-sand files not in ``lbs82`` (the fragments' parents)."""
    return ottawa_files()[N_GRAIN_FILES:]


def lbs82_coefficients() -> list[tuple[str, np.ndarray]]:
    """(name, coeffs) of every lbs82 grain: complex (nmax+1)² arrays in file units.

    Layout: :func:`hpcfdem.shapes.anm.anm_index`; multiply by a surface's
    ``meta["anm_scale_m_per_unit"]`` for metres.
    """
    from .anm import read_anm

    return [(_grain_name(p), read_anm(p)[1]) for p in lbs82_files()]


def _grain_name(p: Path) -> str:
    return "os" + p.stem.rsplit("-", 1)[-1]


def dataset_names() -> list[str]:
    """Names accepted by :func:`load_dataset`."""
    return ["lbs82", "frag46"]


def dataset_params(name: str) -> dict:
    """The procedure parameters of a data set (what the cache key hashes)."""
    from .fragments import FRAG46_PARAMS

    if name == "lbs82":
        return dict(LBS82_PARAMS)
    if name == "frag46":
        return dict(FRAG46_PARAMS)
    raise ConfigError(f"unknown data set {name!r}; known: {', '.join(dataset_names())}")


def _inputs(name: str) -> list[Path]:
    return lbs82_files() if name == "lbs82" else frag46_parent_files()


def cache_key(name: str) -> str:
    """SHA-256 over parameters, code version and input file contents."""
    h = hashlib.sha256()
    h.update(json.dumps({"name": name, "code": CODE_VERSION, "params": dataset_params(name)},
                        sort_keys=True).encode())  # fmt: skip
    for p in _inputs(name):
        h.update(p.name.encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def cache_path(name: str) -> Path:
    """The cache file of a data set (it may not exist yet)."""
    return cache_dir() / f"{name}-{cache_key(name)[:16]}.npz"


def subset_cache_path(name: str, first: int) -> Path:
    """The cache file of the first ``first`` members of a data set (may not exist yet)."""
    return cache_dir() / f"{name}-{cache_key(name)[:16]}-first{first}.npz"


def _build_lbs82_grain(args) -> Surface:
    index, path, params = args
    from .anm import anm_to_surface, read_anm
    from .ct import ct_pipeline
    from .surface import equivalent_diameter
    from .voxelise import voxelise_anm

    path = Path(path)
    _, coeffs = read_anm(path)
    ref = anm_to_surface(coeffs, level=5, unit=1.0)
    d_file = equivalent_diameter(ref.volume)
    scale = params["d_eq_m"] / d_file
    vol, h, origin = voxelise_anm(coeffs, scale, voxels_across=params["voxels_across"],
                                  noise=params["noise"], psf_sigma=params["psf_sigma"],
                                  seed=params["seed"] * 1000 + index)  # fmt: skip
    (s,) = ct_pipeline(vol, h, origin=origin, median_size=params["median_size"],
                       target_faces=params["target_faces"], max_grains=1,
                       name=_grain_name(path), source=str(path))  # fmt: skip
    meta = dict(s.meta)
    meta.update({"dataset": "lbs82", "index": index, "anm_file": path.name,
                 "anm_scale_m_per_unit": scale, "anm_d_eq_file_units": d_file,
                 "anm_volume_m3": ref.volume * scale**3})  # fmt: skip
    return Surface(s.vertices, s.faces, s.name, s.source, meta)


def _build_fragment(args) -> Surface:
    index, path, parent_index, k, params = args
    from .fragments import build_fragment

    s = build_fragment(path, parent_index, k, params)
    meta = dict(s.meta)
    meta.update({"dataset": "frag46", "index": index})
    return Surface(s.vertices, s.faces, s.name, s.source, meta)


def _jobs(name: str):
    params = dataset_params(name)
    if name == "lbs82":
        return _build_lbs82_grain, [(i, str(p), params) for i, p in enumerate(lbs82_files())]
    from .fragments import fragments_per_parent

    parents = frag46_parent_files()
    jobs = []
    for pi, nk in enumerate(fragments_per_parent(len(parents), params["count"])):
        for k in range(nk):
            jobs.append((len(jobs), str(parents[pi]), pi, k, params))
    return _build_fragment, jobs


def _default_processes() -> int:
    env = os.environ.get("HPCFDEM_BUILD_PROCESSES")
    if env:
        return max(1, int(env))
    import sys

    if "mpi4py.MPI" in sys.modules:  # never fork inside an MPI job
        return 1
    return max(1, min(2, os.cpu_count() or 1))


def build_dataset(name: str, processes: int | None = None,
                  first: int | None = None) -> tuple[list[Surface], float]:
    """Build a data set (or its first ``first`` members); returns ``(surfaces, seconds)``."""
    func, jobs = _jobs(name)
    if first is not None:
        jobs = jobs[:first]
    procs = _default_processes() if processes is None else max(1, processes)
    t0 = time.perf_counter()
    if procs == 1:
        out = [func(j) for j in jobs]
    else:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(procs) as pool:
            out = pool.map(func, jobs, chunksize=1)
    return out, time.perf_counter() - t0


def _save(path: Path, surfaces: list[Surface], info: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    nv = np.array([s.n_vertices for s in surfaces])
    nf = np.array([s.n_faces for s in surfaces])
    meta = [{"name": s.name, "source": s.source, "meta": s.meta} for s in surfaces]
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    np.savez_compressed(
        tmp,
        vertices=np.concatenate([s.vertices for s in surfaces]),
        faces=np.concatenate([s.faces for s in surfaces]),
        n_vertices=nv, n_faces=nf,
        meta=np.array(json.dumps({"surfaces": meta, "info": info}, default=_json_default)),
    )  # fmt: skip
    os.replace(tmp, path)


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _load(path: Path) -> tuple[list[Surface], dict]:
    with np.load(path, allow_pickle=False) as z:
        v, f = z["vertices"], z["faces"]
        nv, nf = z["n_vertices"], z["n_faces"]
        meta = json.loads(str(z["meta"]))
    ov = np.concatenate([[0], np.cumsum(nv)])
    of = np.concatenate([[0], np.cumsum(nf)])
    out = []
    for i, m in enumerate(meta["surfaces"]):
        out.append(Surface(v[ov[i] : ov[i + 1]], f[of[i] : of[i + 1]], m["name"], m["source"],
                           m["meta"]))  # fmt: skip
    return out, meta["info"]


def load_cache_file(path: str | Path) -> tuple[list[Surface], dict]:
    """The surfaces and build record of a data-set cache file (any build, any version)."""
    path = Path(path)
    if not path.is_file():
        raise GrainFileError(f"{path}: no such data-set cache file")
    return _load(path)


def _summary_of(name: str, surfaces: list[Surface], seconds: float) -> dict:
    from .fragments import principal_extents
    from .nonstar import census
    from .star import is_star_shaped

    stars, fracs, aspect = [], [], []
    for s in surfaces:
        st, fr = is_star_shaped(s)
        stars.append(st)
        fracs.append(fr)
        L, _, S = principal_extents(s)
        aspect.append(L / S)
    a = np.array(aspect)
    strict = census(surfaces)
    return {
        "name": name,
        "count": len(surfaces),
        "build_seconds": round(seconds, 2),
        "non_star_fraction": float(1.0 - np.mean(stars)),
        "multi_hit_fraction_median": float(np.median(fracs)),
        "multi_hit_fraction_max": float(np.max(fracs)),
        "strict": {k: v for k, v in strict.items() if k != "multi_hit_fraction"},
        "aspect_ratio_L_over_S": {"min": float(a.min()), "median": float(np.median(a)),
                                  "max": float(a.max())},  # fmt: skip
        "faces_median": int(np.median([s.n_faces for s in surfaces])),
        "star_shaped": [bool(x) for x in stars],
        "multi_hit_fraction": [float(x) for x in fracs],
    }


def load_dataset(name: str, *, rebuild: bool = False, processes: int | None = None,
                 with_info: bool = False, first: int | None = None):
    """The surfaces of data set ``name`` (see :func:`dataset_names`), built once and cached.

    Returns ``list[Surface]`` (metres, outward, ~1500 triangles, ``meta`` with provenance);
    with ``with_info`` also the build record (count, build wall and CPU seconds,
    processes, date; see :func:`dataset_summary` for star fractions and aspect ratios).
    The first call builds
    (about 4 CPU-minutes for lbs82), later calls read the cache.

    ``first=k`` asks for the first k members only: they are sliced from the full cache when
    it exists, else only those k are built (and cached on their own). Every member is built
    from its own seeded job, so the first k equal the full set's first k.
    """
    params = dataset_params(name)  # validates the name
    del params
    if first is not None:
        n_all = len(_jobs(name)[1])
        if first <= 0 or first >= n_all:
            first = None
    if first is not None:
        full = cache_path(name)
        if full.exists() and not rebuild:
            surfaces, info = load_dataset(name, processes=processes, with_info=True)
            return (surfaces[:first], info) if with_info else surfaces[:first]
    path = cache_path(name) if first is None else subset_cache_path(name, first)
    if path.exists() and not rebuild:
        try:
            surfaces, info = _load(path)
        except Exception as exc:  # corrupt cache: rebuild
            import warnings

            warnings.warn(f"{path}: unreadable cache ({exc}); rebuilding", stacklevel=2)
        else:
            return (surfaces, info) if with_info else surfaces
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one builder at a time; the others then read
        if path.exists() and not rebuild:
            surfaces, info = _load(path)
            return (surfaces, info) if with_info else surfaces
        c0 = os.times()
        surfaces, seconds = build_dataset(name, processes, first)
        c1 = os.times()
        # CPU of this process and of its reaped workers: the cost on a shared machine
        cpu = sum(getattr(c1, k) - getattr(c0, k)
                  for k in ("user", "system", "children_user", "children_system"))  # fmt: skip
        info = {"name": name, "count": len(surfaces), "build_seconds": round(seconds, 2),
                "build_cpu_seconds": round(cpu, 1),
                "processes": _default_processes() if processes is None else processes,
                "built": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}  # fmt: skip
        _save(path, surfaces, info)
    return (surfaces, info) if with_info else surfaces


def dataset_summary(name: str) -> dict:
    """Counts, build time, non-star fraction and aspect-ratio spread (builds if needed).

    ``non_star_fraction`` and ``multi_hit_fraction_*`` are the depth-floored test of
    :func:`hpcfdem.shapes.star.is_star_shaped` (4000 rays, folds under 2 % of the radius
    ignored); ``strict`` is the census of :func:`hpcfdem.shapes.nonstar.census` (20000
    rays, every fold counts; ``at_least_1pc`` the members with ≥ 1 % multi-hit rays).
    The star tests and extents are computed from the cached surfaces and kept in a side
    file keyed by the star criterion and the build, so a changed criterion recomputes.
    """
    from .star import MIN_DEPTH

    surfaces, info = load_dataset(name, with_info=True)
    side = cache_path(name).with_suffix(".summary.json")
    key = {"star_min_depth": MIN_DEPTH, "summary": SUMMARY_VERSION,
           "build_seconds": info["build_seconds"]}  # fmt: skip
    if side.exists():
        try:
            cached = json.loads(side.read_text())
            if cached.get("key") == key:
                return cached["summary"]
        except (OSError, ValueError):
            pass
    out = _summary_of(name, surfaces, info["build_seconds"])
    out["build_cpu_seconds"] = info.get("build_cpu_seconds")
    out["processes"] = info.get("processes")
    out["built"] = info.get("built")
    try:
        side.write_text(json.dumps({"key": key, "summary": out}))
    except OSError:
        pass
    return out


def export_dataset(name: str, out_dir: str | Path, fmt: str = "stl",
                   unit: float = 1.0) -> list[Path]:
    """Write every surface of a data set to ``out_dir/<name>.<fmt>`` (coordinates / unit)."""
    from .io import write_surface

    out = Path(out_dir)
    return [write_surface(s, out / f"{s.name}.{fmt.lstrip('.')}", unit=unit)
            for s in load_dataset(name)]  # fmt: skip

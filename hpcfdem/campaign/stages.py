"""The work of one campaign task: the shape stage and the crush stage.

shape stage  (grain surface, variant, nmax, level)
    SH fit (once per grain × variant on a rank: the fit is cached and every further
    level of that grain and variant only re-evaluates it), with a refit at every degree
    n = 1..nmax (the error and the shape indices against nmax, at 1280 triangles) →
    geodesic surface of ``level`` triangles → validation → shape indices (roundness at
    1280 triangles, as the source study) → surface-mesh quality (n_A, n_H PDFs,
    valence) → gmsh tets scaled to a 1 mm equivalent sphere → tet quality; the source
    surface's own indices and mesh quality (the reference of every error) once per grain
crush stage  the FDEM crush of those tets between platens (:mod:`hpcfdem.fdem`)
             → force–displacement series, peak force, stiffness, fragments, energy;
             crushing strength σ = F_peak / d² with d the initial platen gap (the
             grain's height along the loading axis; McDowell & Amon 2000)

The ``synthetic`` stage replaces both by closed forms on tri-axial ellipsoids (exact
geodesic ellipsoid surfaces, exact triangulation indices, a Hertz load curve
F = (√2/3)·E*·R^½·D^{3/2}): it exercises the driver and the store on any machine, in
milliseconds, with known answers. ``cfg.synthetic.delay_s`` stretches each task (for
the kill-and-resume test), ``cfg.synthetic.broken`` corrupts named grains so that
their tasks fail validation, ``cfg.synthetic.crash`` makes their tasks kill their own
process (the crash-isolation test) and ``cfg.synthetic.abort`` stops their crush
halfway with an error (a failed task keeps its partial curve).

Every task stores the same rows whichever rank runs it, and whether or not its SH fit
was already in that rank's cache: the fit cache holds the fit's statistics and its
refits against nmax with the model, so a task that reuses a fit stores them too.

Public
------
StageContext(cfg, comm)            grains of the campaign (loaded on rank 0 first), fit cache
grain_list(cfg, comm)              [(dataset, name)] of the campaign, same on every rank
run_task(task, ctx, comm)          one task → TaskResult (raises on failure)
synthetic_ellipsoid(i, seed)       the i-th synthetic grain (semi-axes [m], Surface)
surface_quality(v, f)              n_A, n_H PDFs and valence histogram of a triangulation
tet_quality(points, tets)          dihedral-angle and radius-ratio statistics of a tet mesh
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ConfigError, GrainFileError, MeshError, SimulationError
from ..fdem.results import CAMPAIGN_FIELDS
from ..shapes.surface import Surface, enclosed_volume, equivalent_diameter, surface_area
from .store import AREA_BINS, HEIGHT_BINS, VALENCE_MAX, TaskResult
from .tasks import REFERENCE_SIZE_M, CampaignConfig, Task, level_k

SYNTHETIC = "ellipsoids"
# the version of what the fit cache holds: bump it when the SH fit, the refits against
# nmax or the indices they carry change, so that no cached entry of the old code is used
FIT_CACHE_VERSION = 1
E_QUARTZ, NU_QUARTZ = 94.4e9, 0.118          # the study's quartz (FDEM-core defaults)


def synthetic_ellipsoid(i: int, seed: int = 0) -> tuple[np.ndarray, Surface]:
    """The ``i``-th synthetic grain: a tri-axial ellipsoid of about 1 mm.

    Semi-axes a ≥ b ≥ c [m] drawn from a seeded generator (deterministic in i and seed);
    the surface is the level-3 geodesic sphere mapped onto the ellipsoid (1280 faces).
    """
    from ..shapes.geodesic import icosphere

    rng = np.random.default_rng([seed, i])
    axes = np.sort(0.5e-3 * rng.uniform(0.6, 1.4, size=3))[::-1]
    u, f = icosphere(3)
    return axes, Surface(u * axes, f, name=f"ell-{i:03d}", source=f"synthetic ellipsoid {i}",
                         meta={"semi_axes_m": axes.tolist()})


def _dataset_names(dataset: str, count: int, start: int) -> list[str]:
    if dataset == SYNTHETIC:
        if count <= 0:
            raise ConfigError(f"grains dataset {SYNTHETIC!r} needs count > 0")
        return [f"ell-{i:03d}" for i in range(start, start + count)]
    surfaces = _load_dataset(dataset, None if count == 0 else start + count)
    stop = len(surfaces) if count == 0 else start + count
    if stop > len(surfaces):
        raise ConfigError(f"grains: {dataset} has {len(surfaces)} grains, asked for "
                          f"{start}..{stop - 1}")
    return [s.name for s in surfaces[start:stop]]


def _load_dataset(dataset: str, first: int | None = None) -> list[Surface]:
    """The data set's surfaces; ``first=k`` builds (or slices) only its first k members."""
    from ..shapes.datasets import load_dataset

    return load_dataset(dataset, first=first)


def grain_list(cfg: CampaignConfig, comm) -> list[tuple[str, str]]:
    """Every grain of the campaign as (dataset, name), identical on all ranks.

    Rank 0 loads (and so builds and caches) the data sets first; the list is broadcast.
    """
    out, err = None, None
    if comm.Get_rank() == 0:
        try:
            out = []
            for gs in cfg.grains:
                out += [(gs.dataset, n) for n in _dataset_names(gs.dataset, gs.count, gs.start)]
            if len(set(out)) != len(out):
                raise ConfigError("grains: the same grain is listed twice")
        except Exception as exc:  # every rank raises the same error, nobody hangs
            err = exc
    out, err = comm.bcast((out, err), root=0)
    if err is not None:
        raise err
    return out


class StageContext:
    """What the tasks of one rank share: the grain surfaces and the SH fit cache.

    ``fits[(grain_index, variant)]`` holds (SH model, fit statistics, refits against
    nmax) once fitted on this rank (or in its task process); the driver's scheduler
    hands tasks of the same key to the same rank. With ``campaign_file`` given, fits are
    also kept on disk in ``<stem>_fits/`` beside it (:meth:`load_fit`, :meth:`save_fit`),
    so that a resumed campaign, another rank or a restarted task process reuses them,
    and the crush outputs of ``store.fields_grains`` go to ``<stem>_fields/``.
    ``checkpoint(res, stage)`` is called with a task's rows so far before its mesh and
    its crush stage: a no-op in the rank,
    a message to the rank in a task process (:mod:`hpcfdem.campaign.worker`), so that a
    task whose process dies there keeps what it had computed.
    """

    def __init__(self, cfg: CampaignConfig, grains: list[tuple[str, str]],
                 campaign_file=None):
        from pathlib import Path

        self.cfg = cfg
        self.grains = grains
        out = None if campaign_file is None else Path(campaign_file).resolve()
        # beside the campaign file: the crush outputs of store.fields_grains, the fit cache
        self.fields_root = None if out is None else out.parent / f"{out.stem}_fields"
        self.fits_root = None if out is None else out.parent / f"{out.stem}_fits"
        self.fits: dict = {}
        self._references: dict[int, dict] = {}
        self.n_fits = 0
        self._surfaces: dict[str, list[Surface]] = {}
        self._stars: dict[int, tuple[int, float]] = {}
        self._scenes: dict = {}
        self.checkpoint = _no_checkpoint

    def star(self, gi: int, test) -> tuple[int, float]:
        """(1/0 star-shaped about the centroid, multi-hit ray fraction) of grain ``gi``."""
        if gi not in self._stars:
            ok, frac = test(self.surface(gi))
            self._stars[gi] = (int(bool(ok)), float(frac))
        return self._stars[gi]

    def reference(self, gi: int) -> dict:
        """The source surface's rows of /grains (indices, n_A/n_H PDFs, valence), cached.

        Indices by :func:`hpcfdem.report.shapes.original_indices` (roundness on the
        source resampled at 1280 triangles through its sphere map, as every
        reconstruction's).
        """
        if gi not in self._references:
            from ..report.shapes import original_indices

            s = self.surface(gi)
            pa, ph, hist = surface_quality(s.vertices, s.faces)
            ref = {"area_pdf": pa, "height_pdf": ph, "valence_hist": hist}
            try:
                ref["indices"] = original_indices(s)
            except Exception as exc:  # the grain's own tasks go on; its errors stay NaN
                ref["error"] = f"{type(exc).__name__}: {exc}"
            self._references[gi] = ref
        return self._references[gi]

    def fields_dir(self, task: Task):
        """(absolute, relative to the campaign file's folder) output directory of a task
        whose grain is in ``store.fields_grains``, else (None, '')."""
        if self.fields_root is None or task.grain not in self.cfg.store.fields_grains:
            return None, ""
        from pathlib import Path

        root = Path(self.fields_root)
        rel = f"{root.name}/{task.grain}_{task.variant}_{task.level}"
        if len(self.cfg.crush.sizes_m) > 1:
            rel += f"_{task.size_m * 1e3:g}mm"
        return root.parent / rel, rel

    def _fit_file(self, task: Task):
        """The fit cache file of (grain, variant): its name hashes everything the fit and
        its refits depend on (data set build, grain, variant, nmax, refit degrees and
        :data:`FIT_CACHE_VERSION`), so a changed input is never served from the cache."""
        import hashlib
        import json

        from .store import dataset_builds

        if self.fits_root is None:
            return None
        key = json.dumps({"build": dataset_builds({task.dataset}), "dataset": task.dataset,
                          "grain": task.grain, "variant": task.variant, "nmax": task.nmax,
                          "refits": list(self.cfg.shape.refit_degrees),
                          "version": FIT_CACHE_VERSION}, sort_keys=True)
        digest = hashlib.sha256(key.encode()).hexdigest()[:16]
        return self.fits_root / f"{task.grain_index:04d}_{task.variant}_{digest}.pkl"

    def load_fit(self, task: Task):
        """(model, stats, refits) of the task's grain and variant from the fit cache, or
        None (no cache, not cached yet, or unreadable: then it is fitted again)."""
        import pickle

        path = self._fit_file(task)
        if path is None or not path.is_file():
            return None
        try:
            with path.open("rb") as fh:
                return pickle.load(fh)
        except Exception:  # a damaged cache file costs a refit, never a task
            return None

    def save_fit(self, task: Task, entry) -> None:
        """Write (model, stats, refits) to the fit cache: a temporary file renamed into
        place, so a killed process never leaves a partial entry."""
        import os
        import pickle

        path = self._fit_file(task)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        with tmp.open("wb") as fh:
            pickle.dump(entry, fh)
        os.replace(tmp, path)

    def surface(self, gi: int) -> Surface:
        """The original surface of grain ``gi`` (validated by its data set)."""
        dataset, name = self.grains[gi]
        if dataset == SYNTHETIC:
            i = int(name.split("-")[1])
            _, s = synthetic_ellipsoid(i)
            if name in self.cfg.synthetic.broken:
                v = s.vertices.copy()
                v[0] = np.nan
                s = Surface(v, s.faces, s.name, s.source + " (corrupted on purpose)")
            return s
        if dataset not in self._surfaces:
            self._surfaces[dataset] = _load_dataset(dataset, self._first_needed(dataset))
        for s in self._surfaces[dataset]:
            if s.name == name:
                return s
        raise GrainFileError(f"{dataset}: grain {name!r} not found")

    def _first_needed(self, dataset: str) -> int | None:
        """How many leading members of ``dataset`` the campaign uses (None: all)."""
        ends = [None if gs.count == 0 else gs.start + gs.count
                for gs in self.cfg.grains if gs.dataset == dataset]
        return None if not ends or None in ends else max(ends)

    def scene(self, size_m: float = REFERENCE_SIZE_M):
        """The FDEM scene of the campaign for a grain of ``size_m`` (read once per size)."""
        if size_m not in self._scenes:
            self._scenes[size_m] = _load_scene(self.cfg, size_m)
        return self._scenes[size_m]


def _no_checkpoint(res: TaskResult, stage: str) -> None:
    """The checkpoint of a task run in its rank: nothing to send."""


def surface_quality(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface-mesh quality of a triangulation (the shape-index issue's definitions).

    n_A = A_i / mean(A) (normalised element area) and n_H = √3·e_min² / (4·A_i), the
    shortest edge over the height on it scaled so that an equilateral triangle gives 1
    (as :func:`hpcfdem.shapes.quality.length_ratios`), as PDFs on :data:`AREA_BINS` and
    :data:`HEIGHT_BINS` (values beyond the last bin are counted in it); vertex valence
    counts 0..15 (16 and more counted as 15). Shapes: v (n, 3), f (m, 3).
    """
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    edges = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                      np.linalg.norm(a - c, axis=1)], axis=1)
    emin = edges.min(axis=1)
    n_a = area / area.mean()
    n_h = np.where(area > 0, np.sqrt(3.0) * emin**2 / (4.0 * np.where(area > 0, area, 1.0)),
                   HEIGHT_BINS[-1])
    pa, _ = np.histogram(np.clip(n_a, 0, AREA_BINS[-1]), AREA_BINS, density=True)
    ph, _ = np.histogram(np.clip(n_h, 0, HEIGHT_BINS[-1]), HEIGHT_BINS, density=True)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    valence = np.bincount(e.ravel(), minlength=len(v))
    hist = np.bincount(np.minimum(valence, VALENCE_MAX - 1), minlength=VALENCE_MAX)
    return pa, ph, hist.astype(np.int64)


def tet_quality(points: np.ndarray, tets: np.ndarray) -> dict:
    """Dihedral angles [deg] and radius ratio 3·r_in/r_circ (1 for a regular tet).

    points (n, 3) [m], tets (t, 4) positively oriented. Returns the minimum and maximum
    dihedral angle, the minimum and mean radius ratio and the minimum tet volume [m³].
    """
    x = points[tets]
    pairs = ((0, 1, 2, 3), (0, 2, 1, 3), (0, 3, 1, 2), (1, 2, 0, 3), (1, 3, 0, 2), (2, 3, 0, 1))
    angles = []
    for i, j, k, m in pairs:                  # dihedral along edge (i, j)
        e = x[:, j] - x[:, i]
        n1 = np.cross(e, x[:, k] - x[:, i])
        n2 = np.cross(e, x[:, m] - x[:, i])
        cosang = np.einsum("ij,ij->i", n1, n2) / (
            np.linalg.norm(n1, axis=1) * np.linalg.norm(n2, axis=1))
        angles.append(np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))))
    ang = np.stack(angles, axis=1)
    vol = np.einsum("ij,ij->i", x[:, 1] - x[:, 0], np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]))
    vol = vol / 6.0
    faces = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    area = sum(0.5 * np.linalg.norm(np.cross(x[:, b] - x[:, a], x[:, c] - x[:, a]), axis=1)
               for a, b, c in faces)
    r_in = 3.0 * np.abs(vol) / area
    # circumradius: |a|²(b×c)+|b|²(c×a)+|c|²(a×b) / (12 V) with a, b, c edges from vertex 0
    a, b, c = (x[:, k] - x[:, 0] for k in (1, 2, 3))
    num = (np.sum(a * a, 1)[:, None] * np.cross(b, c) + np.sum(b * b, 1)[:, None] * np.cross(c, a)
           + np.sum(c * c, 1)[:, None] * np.cross(a, b))
    r_circ = np.linalg.norm(num, axis=1) / (12.0 * np.abs(vol))
    rr = 3.0 * r_in / r_circ
    return {"min_dihedral_deg": float(ang.min()), "max_dihedral_deg": float(ang.max()),
            "min_radius_ratio": float(rr.min()), "mean_radius_ratio": float(rr.mean()),
            "min_volume_m3": float(vol.min())}


def _check_surface(s: Surface) -> None:
    if not np.all(np.isfinite(s.vertices)):
        raise MeshError(f"{s.name}: non-finite vertex coordinates ({s.source})")
    if not s.volume > 0:
        raise MeshError(f"{s.name}: enclosed volume is not positive ({s.source})")


def _basic_indices(s: Surface) -> dict:
    vol = enclosed_volume(s.vertices, s.faces)
    area = surface_area(s.vertices, s.faces)
    return {"volume_m3": vol, "area_m2": area, "d_eq_m": equivalent_diameter(vol),
            "sphericity": float(np.pi ** (1 / 3) * (6 * vol) ** (2 / 3) / area)}


def hertz_force(d_total: np.ndarray, radius: float, E: float = E_QUARTZ,
                nu: float = NU_QUARTZ) -> np.ndarray:
    """Hertz force [N] of a sphere of ``radius`` [m] between two rigid platens.

    F = (√2/3)·E*·R^½·D^{3/2}, E* = E/(1−ν²), D the total platen travel [m].
    """
    estar = E / (1.0 - nu * nu)
    return np.sqrt(2.0) / 3.0 * estar * np.sqrt(radius) * np.clip(d_total, 0, None) ** 1.5


def _synthetic_task(task: Task, ctx: StageContext, res: TaskResult) -> TaskResult:
    from ..shapes.geodesic import icosphere

    t0 = time.perf_counter()
    res.stats["stage"] = "synthetic"
    orig = ctx.surface(task.grain_index)
    _check_surface(orig)
    # the ellipsoids are about 1 mm: a size axis scales them by size / 1 mm
    axes = np.asarray(orig.meta["semi_axes_m"]) * (task.size_m / REFERENCE_SIZE_M)
    u, f = icosphere(level_k(task.level))
    s = Surface(u * axes, f, name=orig.name)
    res.vertices, res.faces = s.vertices, s.faces
    res.indices = _basic_indices(s)
    res.indices.update(L=2 * axes[0], I=2 * axes[1], S=2 * axes[2],
                       elongation=axes[1] / axes[0], flatness=axes[2] / axes[1])
    res.area_pdf, res.height_pdf, res.valence_hist = surface_quality(s.vertices, s.faces)
    res.star_shaped = 1
    res.fit = {"volume_error": float(res.indices["volume_m3"] / orig.volume
                                     / (task.size_m / REFERENCE_SIZE_M) ** 3 - 1.0)}
    res.timings["shape_s"] = time.perf_counter() - t0
    ctx.checkpoint(res, "crush")
    if orig.name in ctx.cfg.synthetic.crash:
        _crash(ctx.cfg.synthetic.crash_signal)
    t1 = time.perf_counter()
    # Hertz curve of the equivalent sphere, computed in chunks with the configured delay
    n = 2000
    disp = np.linspace(0.0, ctx.cfg.crush.travel_m(task.size_m), n)
    force = np.empty(n)
    chunks = 20
    for c in range(chunks):
        sl = slice(c * n // chunks, (c + 1) * n // chunks)
        force[sl] = hertz_force(disp[sl], 0.5 * res.indices["d_eq_m"])
        if ctx.cfg.synthetic.delay_s > 0:
            time.sleep(ctx.cfg.synthetic.delay_s / chunks)
    aborted = orig.name in ctx.cfg.synthetic.abort
    if aborted:                                  # the alarm stops it halfway
        disp, force = disp[: n // 2], force[: n // 2]
    res.disp, res.force = disp, force
    k = int(np.argmax(force))
    size = 2 * axes[2]
    res.crush = {"peak_force_N": force[k], "disp_at_peak_m": disp[k], "steps": len(disp),
                 "n_fragments": 1, "size_m": size, "strength_Pa": force[k] / size**2}
    res.timings["crush_s"] = time.perf_counter() - t1
    if aborted:
        reason = f"synthetic alarm at {disp[-1]:.3e} m (synthetic.abort)"
        res.stats["crush"] = {"status": "aborted", "reason": reason}
        raise SimulationError(f"crush aborted: {reason}")
    return res


def _crash(name: str) -> None:
    """End this process with signal ``name``; SIGSEGV by a real null-pointer read."""
    import os
    import signal

    if name == "SIGSEGV":
        import ctypes

        ctypes.string_at(0)                      # reads address 0: the kernel's SIGSEGV
    os.kill(os.getpid(), signal.Signals[name])


def _fit_or_reuse(task: Task, ctx: StageContext, surface: Surface):
    """The SH model of (grain, variant): fitted once per rank, then reused.

    Spherical: :func:`hpcfdem.shapes.sh_fit.fit_spherical` (centre = mean of the
    vertices; a non-star grain is fitted anyway and flagged). Cartesian: the bijective
    parameterisation :func:`hpcfdem.shapes.reconstruct.sphere_map`, then
    :func:`hpcfdem.shapes.sh_fit.fit_cartesian`. Returns (model, fit stats, refits,
    reused), refits = :func:`_refits_vs_nmax`; they are cached with the model, so every
    task of the key stores them, fitted here or reused.
    """
    key = (task.grain_index, task.variant)
    if key not in ctx.fits:
        cached = ctx.load_fit(task)
        if cached is not None:
            ctx.fits[key] = cached
    if key in ctx.fits:
        model, stats, refits = ctx.fits[key]
        return model, stats, refits, True
    from ..shapes.sh_fit import fit_cartesian, fit_spherical

    stats: dict = {}
    if task.variant == "spherical":
        def fit(n):  # a non-star grain is fitted anyway: its flag is in the task's rows
            return fit_spherical(surface, n, warn=False)

        stats["param_time_s"] = 0.0
    else:
        from ..shapes.reconstruct import sphere_map

        t0 = time.perf_counter()
        pmap, _ = sphere_map(surface)        # memoised: the source's roundness reuses it
        stats["param_time_s"] = time.perf_counter() - t0
        stats["flipped_faces"] = pmap.stats.get("flipped_faces", np.nan)
        stats["log_area_ratio_std"] = pmap.stats.get("log_area_ratio_std", np.nan)

        def fit(n):
            return fit_cartesian(surface, n, pmap.points)
    model = fit(task.nmax)
    for k in ("fit_time_s", "condition_number", "residual_rms_m", "residual_max_m"):
        stats[k] = float(model.stats.get(k, np.nan))
    refits = _refits_vs_nmax(surface, model, fit, ctx.cfg.shape.refit_degrees)
    ctx.fits[key] = (model, stats, refits)
    ctx.save_fit(task, ctx.fits[key])
    ctx.n_fits += 1
    return model, stats, refits, False


def _errors(orig: Surface, surf: Surface) -> dict:
    """Original vertices to reconstruction: rms/max distance over d_eq, volume error."""
    from ..shapes.convergence import reconstruction_errors

    return reconstruction_errors(orig, surf)


def _refits_vs_nmax(orig: Surface, model, fit, degrees=(), level: int = 3):
    """The refit of every degree n of ``degrees`` (() = 1..nmax) and nmax, evaluated at
    20·4^level faces.

    ``fit(n)`` fits degree n from the same samples as ``model`` (the degree-nmax fit,
    reused for n = nmax), as the source study's reconstructions at each nmax. Returns
    (rms distance / d_eq (nmax+1,), shape indices (nmax+1, K) by
    :data:`hpcfdem.campaign.store.INDEX_COLUMNS`); row 0, degrees not refitted and the
    rows of a degenerate refit (e.g. inside-out, no distance or indices) NaN.
    """
    from ..report.shapes import reconstruction_indices
    from ..shapes.geodesic import evaluate_on_geodesic
    from .store import INDEX_COLUMNS

    rms = np.full(model.nmax + 1, np.nan)
    idx = np.full((model.nmax + 1, len(INDEX_COLUMNS)), np.nan)
    for n in sorted(set(degrees or range(1, model.nmax)) | {model.nmax}):
        try:
            m = model if n == model.nmax else fit(n)
            surf = evaluate_on_geodesic(m, level, name=orig.name)
            rms[n] = _errors(orig, surf)["rms_dist"]
            ix = reconstruction_indices(m, surf)
            idx[n] = [ix.get(c, np.nan) for c in INDEX_COLUMNS]
        except Exception:  # a degenerate refit (e.g. inside-out) has no distance/indices
            continue
    return rms, idx


def _shape_stage(task: Task, ctx: StageContext, res: TaskResult) -> Surface:
    from ..shapes.geodesic import evaluate_on_geodesic, icosphere
    from ..shapes.repair import repair_output
    from ..shapes.star import is_star_shaped

    t0 = time.perf_counter()
    orig = ctx.surface(task.grain_index)
    _check_surface(orig)
    star, frac = ctx.star(task.grain_index, is_star_shaped)
    res.star_shaped = star
    res.stats["multi_hit_fraction"] = frac
    res.stats["nonstar_spherical"] = bool(star == 0 and task.variant == "spherical")
    model, fstats, (curve, nmax_idx), reused = _fit_or_reuse(task, ctx, orig)
    res.grain = ctx.reference(task.grain_index)
    if "error" in res.grain:
        res.stats["reference_error"] = res.grain["error"]
    res.fit_reused = reused
    res.nmax_rms_dist = curve.copy()
    res.nmax_indices = nmax_idx.copy()
    t1 = time.perf_counter()
    surf = evaluate_on_geodesic(model, level_k(task.level), name=orig.name)
    res.fit = dict(fstats, eval_time_s=time.perf_counter() - t1)
    # a folded output is untangled locally when every index stays within 1 %; the
    # verdict below is on the surface that is meshed
    radii = (model.radius_at(icosphere(level_k(task.level))[0])
             if task.variant == "spherical" else None)
    x, verdict, rep = repair_output(surf.vertices, surf.faces, radii)
    if rep["attempted"]:
        res.stats["repair"] = rep
    if rep["repaired"]:
        surf = Surface(x, surf.faces, surf.name, surf.source, surf.meta)
    res.vertices, res.faces = surf.vertices, surf.faces
    res.fit.update({k: v for k, v in _errors(orig, surf).items() if k != "d_eq_m"})
    res.area_pdf, res.height_pdf, res.valence_hist = surface_quality(surf.vertices, surf.faces)
    # an invalid surface (self-intersecting, inverted, r <= 0, ...) gets no indices, mesh
    # or crush: the task fails with the defects, its rows so far are kept
    res.stats["valid"] = verdict["valid"]
    res.stats["defects"] = verdict["defects"]
    if not verdict["valid"]:
        res.timings["shape_s"] = time.perf_counter() - t0
        raise MeshError(f"{orig.name}: {task.variant} SH at level {task.level} is not a valid "
                        f"surface, not meshed: {'; '.join(verdict['defects'])}")
    res.indices = _task_indices(model, surf, nmax_idx)
    res.timings["shape_s"] = time.perf_counter() - t0
    return surf


def _task_indices(model, surf: Surface, refits: np.ndarray) -> dict:
    """Shape indices of a task's surface, roundness on 1280 triangles
    (:func:`hpcfdem.report.shapes.reconstruction_indices`).

    Off that level, roundness and the inscribed radius are those of the model evaluated
    at 1280 triangles, which the degree-nmax row of ``refits`` (nmax+1, K) already holds
    (the same surface, the same computation): they are taken from there, not searched
    again. At 1280 triangles (the surface itself, repaired or not) they are computed.
    """
    from ..report.shapes import reconstruction_indices
    from ..shapes.indices import ROUNDNESS_FACES, shape_indices
    from .store import INDEX_COLUMNS

    row = dict(zip(INDEX_COLUMNS, refits[model.nmax], strict=True))
    keys = ("roundness", "inscribed_radius_m")
    if surf.n_faces == ROUNDNESS_FACES or not all(np.isfinite(row[k]) for k in keys):
        return reconstruction_indices(model, surf)
    out = shape_indices(surf, with_roundness=False)
    out.update({k: row[k] for k in keys})
    return out


def _mesh_stage(surf: Surface, res: TaskResult, size_m: float = REFERENCE_SIZE_M):
    from ..meshing.tets import mesh_surface, normalise_grain

    t0 = time.perf_counter()
    mesh = normalise_grain(mesh_surface(surf), equivalent_diameter=size_m, orient=True)
    res.mesh = {"n_tets": len(mesh.tets), "n_nodes": len(mesh.points)}
    res.tet_quality = tet_quality(mesh.points, mesh.tets)
    res.timings["mesh_s"] = time.perf_counter() - t0
    return mesh


def _load_scene(cfg: CampaignConfig, size_m: float = REFERENCE_SIZE_M):
    """The FDEM scene: cfg.crush.scene (or the defaults) + overrides + the travel of a
    grain of ``size_m``."""
    from ..fdem.scene import load_scene

    over = [*cfg.crush.overrides, f"platens.max_displacement={cfg.crush.travel_m(size_m)!r}"]
    return load_scene(cfg.crush.scene or None, over)


def _crush_stage(task: Task, ctx: StageContext, mesh, res: TaskResult, comm) -> None:
    t0 = time.perf_counter()
    from ..fdem.solver import crush

    out_dir, rel = ctx.fields_dir(task)
    if comm.Get_size() > 1:
        out = crush(ctx.scene(task.size_m), mesh, comm=comm, out_dir=out_dir)
        if out is None:                       # not the group's first rank
            return
        res.stats["crush_ranks"] = comm.Get_size()
    else:
        out = crush(ctx.scene(task.size_m), mesh, out_dir=out_dir)
    res.fields_dir = rel
    res.disp = np.asarray(out.curve["disp_m"], float)
    # the mean of both platens: the top platen alone also carries the grain's inertia
    res.force = 0.5 * (np.asarray(out.curve["force_top_N"], float)
                       + np.asarray(out.curve["force_bot_N"], float))
    summ = out.summary
    z = mesh.points[:, 2]                 # the normalised grain, smallest dimension along z
    size = float(z.max() - z.min())       # initial platen gap: height along the load axis
    res.crush = {k: float(summ[k]) for k in CAMPAIGN_FIELDS}
    res.crush["size_m"] = size
    res.crush["strength_Pa"] = res.crush["peak_force_N"] / size**2
    res.mesh["n_interfaces"] = int(summ.get("interfaces", 0))
    res.stats["crush"] = {k: summ[k] for k in ("dt_constraint", "failed_interfaces",
                                                "contact_on_step", "s_per_step", "status",
                                                "reason", "max_platen_penetration_m")
                          if k in summ}
    res.timings["crush_s"] = time.perf_counter() - t0
    if summ["status"] != "ok":  # the task fails with the reason, keeping its partial curve
        raise SimulationError(f"crush {summ['status']}: {summ['reason']}")


def run_task(task: Task, ctx: StageContext, comm, res: TaskResult) -> TaskResult:
    """Run one task, filling ``res`` as it goes; raises on failure.

    The driver records a failure with whatever ``res`` holds by then (e.g. the shape
    rows of a task whose crush failed). ``comm`` is the task's communicator: one rank,
    or a group for the largest tasks, whose ranks all call this. On a group the first
    rank does the shape and mesh stages and broadcasts the tet mesh; the crush then
    runs domain-decomposed over the group
    (:func:`hpcfdem.fdem.solver.crush` with ``comm``) and the first rank keeps
    the result.
    """
    group = comm.Get_size() > 1
    leader = comm.Get_rank() == 0
    if ctx.cfg.stage == "synthetic":
        return _synthetic_task(task, ctx, res) if leader else res
    res.stats["stage"] = ctx.cfg.stage
    mesh, error = None, None
    if leader:
        try:
            surf = _shape_stage(task, ctx, res)
            ctx.checkpoint(res, "mesh")
            mesh = _mesh_stage(surf, res, task.size_m)
        except Exception as exc:
            if not group:
                raise
            error = exc
    if group:
        mesh, failed = comm.bcast((mesh, error is not None), root=0)
        if error is not None:
            raise error
        if failed:
            return res
    if ctx.cfg.stage == "full" and ctx.cfg.crush.enabled:
        if leader:
            ctx.checkpoint(res, "crush")
        _crush_stage(task, ctx, mesh, res, comm)
    return res

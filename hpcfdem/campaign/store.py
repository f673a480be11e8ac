"""The campaign file: ONE parallel HDF5 file (h5py ``mpio``), rows per task.

Layout (T tasks in this file, G grains, P curve points, R raw points, V variants,
L levels, K shape indices; every per-task dataset has the task row first)::

    /            attrs: layout, name, config_json, task_digest, dataset_builds (JSON: data
                        set → build key of its grain cache), n_tasks_total, shard,
                        hpcfdem_version, git_hash, python, host, machine, created_utc
    /meta        task_index (T,) i8    global task index (= row unless a shard file)
                 dataset, grain, variant (T,) S   grain_index, level, nmax (T,) i4
                 predicted_cost_s (T,) f8   size_m (T,) f8 [m], only with a size axis
                 (crush.sizes_m; read_campaign gives 1 mm for every row otherwise)
                 done (T,) u1          1 only after every row of the task is on disk
                 status (T,) i1        0 pending, 1 ok, 2 failed
                 error (T,) S512       the failure (type: message), '' if ok
                 rank (T,) i4, attempt (T,) i4 (tries that reached the file, killed ones too)
                 t_start_unix, wall_s, shape_s, mesh_s, crush_s (T,) f8 [s]
                 fit_reused (T,) u1    the SH fit came from a previous level of that rank
                 fields_dir (T,) S256  the task's crush output directory (fields.vtu,
                                       fields.h5, summary.json, curve.h5) relative to the
                                       file's folder, for the grains of
                                       store.fields_grains ('' for the others)
                 runs (64,) S16384     one JSON record per run (ranks, policy, wall,
                                       busy per rank, imbalance, efficiency, ...)
    /grains      name, dataset (G,) S   source (G,) S256   volume_m3, d_eq_m (G,) f8
                 star_shaped (G,) i1 (-1 unknown)   multi_hit_fraction (G,) f8
                 indices (G, K) f8, attr columns: the source surface's shape indices
                               (roundness at 1280 triangles), the reference of every error
                 area_pdf, height_pdf (G, B) f8, valence_hist (G, 16) i8: the source
                               (marching-cubes) surface's mesh quality
    /shapes      indices (T, K) f8, attr columns   fit (T, F) f8, attr columns
                 star_shaped (T,) i1   stats_json (T,) S4096 (JSON: valid and defects
                               of the SH surface, multi-hit fraction, crush status and
                               reason, crash {signal, exit_code, stage} of a task whose
                               process died, traceback, ...; always valid JSON: the
                               traceback, then long texts, are cut to fit)
                 valid (T,) i1  1 the SH surface passed validation, 0 it did not, -1 not
                               checked (the defects are in stats_json)
                 nmax_rms_dist (T, nmax+1) f8  rms distance / d_eq of the refit of degree
                               n (row n, row 0 NaN), attr method = 'refit'
                 nmax_indices (T, nmax+1, K) f8  the shape indices of that refit, attr
                               columns; both evaluated at 1280 triangles, for every task
                               with a fit, whether its rank fitted or reused it
    /meshes      n_vertices, n_faces (T,) i4   vertices (T, Vmax, 3) f8  faces (T, Fmax, 3) i4
                 n_tets, n_nodes, n_interfaces (T,) i8   tet_quality (T, Q) f8, attr columns
                 area_pdf, height_pdf (T, B) f8 (attrs bins), valence_hist (T, 16) i8
    /crush       disp_grid (P,) f8 [m]; force (T, P) f8 [N] on that grid (NaN past the end)
                 raw_disp, raw_force (T, R) f8, raw_len, raw_stride (T,) i8
                 summary (T, C) f8, attr columns (peak_force_N, ..., strength_Pa)
    /weibull     done (1,) u1; strength_{modulus,scale_Pa,r2,n} (V, L) f8
                 index_{modulus,scale,r2} (V, L, K) f8; attrs variants, levels, columns

Every dataset is created collectively, contiguous, allocated early, by
:func:`create_store`, and all attributes are written then; afterwards tasks, the run
records and the Weibull tables only write raw rows (independent MPI-IO), so the HDF5
metadata never changes after creation and a SIGKILL at any later moment cannot
corrupt it.
:meth:`CampaignStore.write_task` writes the rows, ``fsync``\\s the file, then sets
``done`` (and syncs again): a task counts as finished only after its rows are on disk.

Public
------
TaskResult                         what a stage returns (rows of one task)
INDEX_COLUMNS, FIT_COLUMNS, TET_QUALITY_COLUMNS, CRUSH_COLUMNS   column names
create_store(path, cfg, tasks, grains, comm, shard)   new file, collective
open_store(path, cfg, tasks, comm, shard)             existing file for --resume
CampaignStore                      write_task, write_grain, done_mask, close, ...
read_campaign(path)                a serial reader: dict of numpy arrays (reports, tests)
write_xdmf(h5path, xdmf_path)      ParaView view of the stored surfaces
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from ..errors import StoreError
from ..fdem.results import CAMPAIGN_FIELDS
from .tasks import REFERENCE_SIZE_M, CampaignConfig, Task, task_list_digest

LAYOUT = "hpcfdem-campaign/3"
INDEX_COLUMNS = (
    "volume_m3", "area_m2", "d_eq_m", "L", "I", "S", "elongation", "flatness",
    "aspect_ratio", "sphericity", "convexity", "roundness", "inscribed_radius_m",
)
FIT_COLUMNS = (
    "fit_time_s", "param_time_s", "eval_time_s", "condition_number", "residual_rms_m",
    "residual_max_m", "flipped_faces", "log_area_ratio_std", "rms_dist", "max_dist",
    "volume_error", "rms_dist_out_in", "max_dist_out_in", "mean_dist_sym", "hausdorff_dist",
)
TET_QUALITY_COLUMNS = ("min_dihedral_deg", "max_dihedral_deg", "min_radius_ratio",
                       "mean_radius_ratio", "min_volume_m3")
# the run's figures (one list: CrushSummary's), then the grain's size and strength F/d²
CRUSH_COLUMNS = (*CAMPAIGN_FIELDS, "size_m", "strength_Pa")
AREA_BINS = np.linspace(0.0, 4.0, 41)      # n_A = A_i / mean(A)
HEIGHT_BINS = np.linspace(0.0, 4.0, 41)    # n_H = sqrt(3) e_min^2 / (4 A), 1 if equilateral
VALENCE_MAX = 16
STATUS_PENDING, STATUS_OK, STATUS_FAILED = 0, 1, 2
MAX_RUNS = 64


@dataclass
class TaskResult:
    """Everything one task writes; missing parts stay NaN / zero in the file.

    indices : shape indices by :data:`INDEX_COLUMNS` name
    fit     : SH fit statistics by :data:`FIT_COLUMNS` name
    stats   : anything else (stored as JSON text per task)
    vertices, faces : the discretised surface, (n, 3) m and (m, 3)
    mesh    : n_tets, n_nodes, n_interfaces
    tet_quality : by :data:`TET_QUALITY_COLUMNS` name
    area_pdf, height_pdf : PDFs of n_A and n_H on AREA_BINS / HEIGHT_BINS
    valence_hist : counts of vertex valence 0..15
    disp, force : raw platen displacement [m] and force [N] series
    crush   : summary by :data:`CRUSH_COLUMNS` name
    timings : shape_s, mesh_s, crush_s [s]
    star_shaped : 1/0, or -1 when not known
    fit_reused : the SH fit was reused from an earlier level
    nmax_rms_dist : (nmax+1,) rms distance / d_eq of the refit of each degree n
    nmax_indices : (nmax+1, K) the shape indices of those refits (:data:`INDEX_COLUMNS`)
    grain   : the source surface's rows of /grains: ``indices`` (dict by
              :data:`INDEX_COLUMNS` name), ``area_pdf``, ``height_pdf``, ``valence_hist``
              (the same from every task of the grain)
    fields_dir : the crush output directory relative to the campaign file's folder
    """

    indices: dict = field(default_factory=dict)
    fit: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    mesh: dict = field(default_factory=dict)
    tet_quality: dict = field(default_factory=dict)
    area_pdf: np.ndarray | None = None
    height_pdf: np.ndarray | None = None
    valence_hist: np.ndarray | None = None
    disp: np.ndarray | None = None
    force: np.ndarray | None = None
    crush: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    star_shaped: int = -1
    fit_reused: bool = False
    nmax_rms_dist: np.ndarray | None = None
    nmax_indices: np.ndarray | None = None
    grain: dict = field(default_factory=dict)
    fields_dir: str = ""


def _s(n: int) -> str:
    return f"S{n}"


def _enc(text: str, n: int) -> bytes:
    """UTF-8 bytes cut to ``n`` bytes (fixed-length string datasets)."""
    return str(text).encode("utf-8", "replace")[:n]


def _schema(cfg: CampaignConfig, n_tasks: int, n_grains: int) -> dict[str, tuple]:
    """Dataset path → (shape, dtype, fill) for a file of ``n_tasks`` rows."""
    T, G = n_tasks, n_grains
    P, R = cfg.store.curve_points, cfg.store.raw_points
    vmax = max(cfg.shape.levels) // 2 + 2      # closed genus-0 triangulation: V = F/2 + 2
    fmax = max(cfg.shape.levels)
    V, L, K = len(cfg.shape.variants), len(cfg.shape.levels), len(INDEX_COLUMNS)
    nan, f8, i4, i8 = np.nan, "f8", "i4", "i8"
    sch = {
        "meta/task_index": ((T,), i8, 0), "meta/dataset": ((T,), _s(16), b""),
        "meta/grain": ((T,), _s(64), b""), "meta/variant": ((T,), _s(16), b""),
        "meta/grain_index": ((T,), i4, 0), "meta/level": ((T,), i4, 0),
        "meta/nmax": ((T,), i4, 0), "meta/predicted_cost_s": ((T,), f8, nan),
        "meta/done": ((T,), "u1", 0), "meta/status": ((T,), "i1", 0),
        "meta/error": ((T,), _s(512), b""), "meta/rank": ((T,), i4, -1),
        "meta/attempt": ((T,), i4, 0), "meta/fit_reused": ((T,), "u1", 0),
        "meta/runs": ((MAX_RUNS,), _s(16384), b""), "weibull/done": ((1,), "u1", 0),
        "grains/name": ((G,), _s(64), b""), "grains/dataset": ((G,), _s(16), b""),
        "grains/source": ((G,), _s(256), b""), "grains/volume_m3": ((G,), f8, nan),
        "grains/d_eq_m": ((G,), f8, nan), "grains/star_shaped": ((G,), "i1", -1),
        "grains/multi_hit_fraction": ((G,), f8, nan),
        "grains/indices": ((G, K), f8, nan),
        "grains/area_pdf": ((G, len(AREA_BINS) - 1), f8, nan),
        "grains/height_pdf": ((G, len(HEIGHT_BINS) - 1), f8, nan),
        "grains/valence_hist": ((G, VALENCE_MAX), i8, 0),
        "meta/fields_dir": ((T,), _s(256), b""), "shapes/valid": ((T,), "i1", -1),
        "shapes/nmax_indices": ((T, cfg.shape.nmax + 1, K), f8, nan),
        "shapes/indices": ((T, K), f8, nan), "shapes/fit": ((T, len(FIT_COLUMNS)), f8, nan),
        "shapes/star_shaped": ((T,), "i1", -1), "shapes/stats_json": ((T,), _s(4096), b""),
        "shapes/nmax_rms_dist": ((T, cfg.shape.nmax + 1), f8, nan),
        "meshes/n_vertices": ((T,), i4, 0), "meshes/n_faces": ((T,), i4, 0),
        "meshes/vertices": ((T, vmax, 3), f8, nan), "meshes/faces": ((T, fmax, 3), i4, -1),
        "meshes/n_tets": ((T,), i8, 0), "meshes/n_nodes": ((T,), i8, 0),
        "meshes/n_interfaces": ((T,), i8, 0),
        "meshes/tet_quality": ((T, len(TET_QUALITY_COLUMNS)), f8, nan),
        "meshes/area_pdf": ((T, len(AREA_BINS) - 1), f8, nan),
        "meshes/height_pdf": ((T, len(HEIGHT_BINS) - 1), f8, nan),
        "meshes/valence_hist": ((T, VALENCE_MAX), i8, 0),
        "crush/disp_grid": ((P,), f8, nan), "crush/force": ((T, P), f8, nan),
        "crush/raw_disp": ((T, R), f8, nan), "crush/raw_force": ((T, R), f8, nan),
        "crush/raw_len": ((T,), i8, 0), "crush/raw_stride": ((T,), i8, 0),
        "crush/summary": ((T, len(CRUSH_COLUMNS)), f8, nan),
        "weibull/strength_modulus": ((V, L), f8, nan),
        "weibull/strength_scale_Pa": ((V, L), f8, nan),
        "weibull/strength_r2": ((V, L), f8, nan), "weibull/strength_n": ((V, L), f8, 0.0),
        "weibull/index_modulus": ((V, L, K), f8, nan),
        "weibull/index_scale": ((V, L, K), f8, nan), "weibull/index_r2": ((V, L, K), f8, nan),
    }
    for name in ("t_start_unix", "wall_s", "shape_s", "mesh_s", "crush_s"):
        sch[f"meta/{name}"] = ((T,), f8, nan)
    if tuple(cfg.crush.sizes_m) != (REFERENCE_SIZE_M,):   # the size axis, when there is one
        sch["meta/size_m"] = ((T,), f8, nan)
    return sch


def _column_attrs(f, cfg: CampaignConfig) -> None:
    f["shapes/indices"].attrs["columns"] = json.dumps(INDEX_COLUMNS)
    f["shapes/fit"].attrs["columns"] = json.dumps(FIT_COLUMNS)
    f["shapes/nmax_indices"].attrs["columns"] = json.dumps(INDEX_COLUMNS)
    f["shapes/nmax_rms_dist"].attrs["method"] = "refit"
    f["grains/indices"].attrs["columns"] = json.dumps(INDEX_COLUMNS)
    f["grains/area_pdf"].attrs["bins"] = AREA_BINS
    f["grains/height_pdf"].attrs["bins"] = HEIGHT_BINS
    f["meshes/tet_quality"].attrs["columns"] = json.dumps(TET_QUALITY_COLUMNS)
    f["meshes/area_pdf"].attrs["bins"] = AREA_BINS
    f["meshes/height_pdf"].attrs["bins"] = HEIGHT_BINS
    f["crush/summary"].attrs["columns"] = json.dumps(CRUSH_COLUMNS)
    w = f["weibull"]
    w.attrs["variants"] = json.dumps(list(cfg.shape.variants))
    w.attrs["levels"] = json.dumps(list(cfg.shape.levels))
    w.attrs["columns"] = json.dumps(INDEX_COLUMNS)


def _config_json(cfg: CampaignConfig) -> str:
    from ..config import to_dict

    return json.dumps(to_dict(cfg), sort_keys=True)


def dataset_builds(datasets) -> str:
    """JSON {data set: build key} of the bundled data sets among ``datasets``: the key of
    their grain cache (:func:`hpcfdem.shapes.datasets.cache_key`, over the procedure, its
    code version and the input files), so a file is never resumed on other grains of
    the same names. Synthetic sets have no build."""
    from ..shapes.datasets import dataset_names

    known = set(dataset_names())
    return json.dumps({d: _build_key(d) for d in sorted(datasets) if d in known})


@cache
def _build_key(dataset: str) -> str:
    """The data set's build key, hashed once per process (it reads every input file; the
    fit cache asks for it at every task)."""
    from ..shapes.datasets import cache_key

    return cache_key(dataset)[:16]


def create_store(path, cfg: CampaignConfig, tasks: list[Task], grains: list[tuple[str, str]],
                 comm, shard: tuple[int, int] = (0, 1), n_tasks_total: int | None = None):
    """Create the campaign file collectively on every rank of ``comm``.

    Parameters
    ----------
    path : output file (overwritten)
    tasks : the tasks of this file (all, or one shard's), row r holds ``tasks[r]``
    grains : every grain of the campaign as (dataset, name), row = grain_index
    shard : (i, n) written as the ``shard`` attribute
    n_tasks_total : tasks of the whole campaign (defaults to len(tasks))

    Returns an open :class:`CampaignStore`.
    """
    from ..parallel.h5 import open_parallel
    from ..provenance import provenance

    path = Path(path)
    if comm.Get_rank() == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    prov = comm.bcast(provenance() if comm.Get_rank() == 0 else None, root=0)
    f = open_parallel(str(path), "w", comm)
    try:
        for name, (shape, dtype, fill) in _schema(cfg, len(tasks), len(grains)).items():
            f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=fill)
        _column_attrs(f, cfg)
        f.attrs["layout"] = LAYOUT
        f.attrs["name"] = cfg.name
        f.attrs["config_json"] = _config_json(cfg)
        f.attrs["task_digest"] = task_list_digest(tasks)
        f.attrs["dataset_builds"] = dataset_builds({t.dataset for t in tasks})
        f.attrs["n_tasks_total"] = int(n_tasks_total if n_tasks_total is not None else len(tasks))
        f.attrs["shard"] = f"{shard[0]}/{shard[1]}"
        for k, v in prov.items():
            f.attrs[k] = v
        grid = np.linspace(0.0, max(cfg.crush.travel_m(d) for d in cfg.crush.sizes_m),
                           cfg.store.curve_points)
        if comm.Get_rank() == 0:
            _write_task_table(f, tasks)
            f["crush/disp_grid"][:] = grid
            for gi, (dataset, name) in enumerate(grains):
                f["grains/name"][gi] = _enc(name, 64)
                f["grains/dataset"][gi] = _enc(dataset, 16)
        f.flush()
    except Exception:
        f.close()
        raise
    store = CampaignStore(f, path, comm)
    store.sync()
    comm.Barrier()
    return store


def _write_task_table(f, tasks: list[Task]) -> None:
    T = len(tasks)
    if T == 0:
        return
    f["meta/task_index"][:] = np.array([t.index for t in tasks], np.int64)
    f["meta/dataset"][:] = np.array([_enc(t.dataset, 16) for t in tasks], "S16")
    f["meta/grain"][:] = np.array([_enc(t.grain, 64) for t in tasks], "S64")
    f["meta/variant"][:] = np.array([_enc(t.variant, 16) for t in tasks], "S16")
    f["meta/grain_index"][:] = np.array([t.grain_index for t in tasks], np.int32)
    f["meta/level"][:] = np.array([t.level for t in tasks], np.int32)
    f["meta/nmax"][:] = np.array([t.nmax for t in tasks], np.int32)
    f["meta/predicted_cost_s"][:] = np.array([t.cost for t in tasks])
    if "meta/size_m" in f:
        f["meta/size_m"][:] = np.array([t.size_m for t in tasks])


def open_store(path, cfg: CampaignConfig, tasks: list[Task], comm,
               shard: tuple[int, int] = (0, 1)):
    """Re-open an existing campaign file for ``--resume`` (collective).

    Raises :class:`StoreError` when the file is not a campaign file or was made for a
    different task list, shard or dataset shape (the message names the file).
    """
    from ..parallel.h5 import open_parallel

    path = Path(path)
    try:
        f = open_parallel(str(path), "r+", comm)
    except OSError as exc:
        raise StoreError(f"{path}: cannot open for resume ({exc}); start without --resume "
                         "or remove the file") from None
    problem = ""
    if f.attrs.get("layout") != LAYOUT:
        problem = f"layout {f.attrs.get('layout')!r}, expected {LAYOUT!r}"
    elif f.attrs.get("task_digest") != task_list_digest(tasks):
        problem = "it was made for a different task list (grains, variants, levels or nmax)"
    elif ("dataset_builds" in f.attrs      # (files of the first layout-3 runs lack it)
          and f.attrs["dataset_builds"] != dataset_builds({t.dataset for t in tasks})):
        problem = (f"its grains were built by another version of the data sets (builds "
                   f"{f.attrs.get('dataset_builds')}, now "
                   f"{dataset_builds({t.dataset for t in tasks})}); its results would "
                   "mix two grain sets: write a new file")
    elif f.attrs.get("shard") != f"{shard[0]}/{shard[1]}":
        problem = f"it is shard {f.attrs.get('shard')}, not {shard[0]}/{shard[1]}"
    else:
        want = _schema(cfg, len(tasks), int(f["grains/name"].shape[0]))
        for name, (shape, _dtype, _fill) in want.items():
            if name not in f or f[name].shape != shape:
                problem = f"dataset /{name} missing or of another shape (store settings changed)"
                break
    if problem:
        f.close()
        raise StoreError(f"{path}: cannot resume: {problem}")
    return CampaignStore(f, path, comm)


class CampaignStore:
    """An open campaign file; row writes are independent, open/close are collective."""

    def __init__(self, f, path: Path, comm):
        self.f = f
        self.path = Path(path)
        self.comm = comm
        self._fd = os.open(str(self.path), os.O_RDONLY)
        self.grid = f["crush/disp_grid"][...]
        self.raw_points = int(f["crush/raw_disp"].shape[1])
        self.vmax = int(f["meshes/vertices"].shape[1])
        self.fmax = int(f["meshes/faces"].shape[1])

    @property
    def n_rows(self) -> int:
        return int(self.f["meta/done"].shape[0])

    def sync(self) -> None:
        """Push this rank's written rows to the disk (``fsync`` of the file)."""
        os.fsync(self._fd)

    def done_mask(self) -> np.ndarray:
        """(T,) bool: the task's rows are complete (status ok or failed)."""
        return self.f["meta/done"][...].astype(bool)

    def status(self) -> np.ndarray:
        """(T,) int8 status codes (0 pending, 1 ok, 2 failed)."""
        return self.f["meta/status"][...]

    def write_grain(self, gi: int, source: str, volume: float, d_eq: float,
                    star: int = -1, multi_hit: float = np.nan) -> None:
        """Write row ``gi`` of /grains (independent)."""
        g = self.f["grains"]
        g["source"][gi] = _enc(source, 256)
        g["volume_m3"][gi] = volume
        g["d_eq_m"][gi] = d_eq
        g["star_shaped"][gi] = star
        g["multi_hit_fraction"][gi] = multi_hit

    def write_task(self, row: int, res: TaskResult | None, *, rank: int, attempt: int,
                   t_start: float, wall: float, error: str = "") -> None:
        """Write every row of one task, sync, then mark it done (independent I/O).

        ``res`` may be partial (a failed task keeps what it got before the error).
        """
        f = self.f
        res = res or TaskResult()
        if res.indices:
            f["shapes/indices"][row] = [res.indices.get(c, np.nan) for c in INDEX_COLUMNS]
        if res.fit:
            f["shapes/fit"][row] = [res.fit.get(c, np.nan) for c in FIT_COLUMNS]
        f["shapes/star_shaped"][row] = int(res.star_shaped)
        if res.nmax_rms_dist is not None:
            f["shapes/nmax_rms_dist"][row] = res.nmax_rms_dist
        if res.nmax_indices is not None:
            f["shapes/nmax_indices"][row] = res.nmax_indices
        if "valid" in res.stats:
            f["shapes/valid"][row] = int(bool(res.stats["valid"]))
        if res.grain:
            self._write_grain_reference(row, res.grain)
        f["shapes/stats_json"][row] = stats_text(res.stats, 4096)
        if res.vertices is not None and res.faces is not None:
            nv, nf = len(res.vertices), len(res.faces)
            if nv > self.vmax or nf > self.fmax:
                raise StoreError(f"{self.path}: surface of {nv} vertices / {nf} faces exceeds "
                                 f"the row capacity {self.vmax}/{self.fmax}")
            v = np.full((self.vmax, 3), np.nan)
            v[:nv] = res.vertices
            fc = np.full((self.fmax, 3), -1, np.int32)
            fc[:nf] = res.faces
            m = f["meshes"]
            m["vertices"][row] = v
            m["faces"][row] = fc
            m["n_vertices"][row] = nv
            m["n_faces"][row] = nf
        for k in ("n_tets", "n_nodes", "n_interfaces"):
            if k in res.mesh:
                f[f"meshes/{k}"][row] = int(res.mesh[k])
        if res.tet_quality:
            f["meshes/tet_quality"][row] = [res.tet_quality.get(c, np.nan)
                                            for c in TET_QUALITY_COLUMNS]
        if res.area_pdf is not None:
            f["meshes/area_pdf"][row] = res.area_pdf
        if res.height_pdf is not None:
            f["meshes/height_pdf"][row] = res.height_pdf
        if res.valence_hist is not None:
            f["meshes/valence_hist"][row] = res.valence_hist
        if res.disp is not None and res.force is not None and len(res.disp):
            self._write_curve(row, np.asarray(res.disp, float), np.asarray(res.force, float))
        if res.crush:
            f["crush/summary"][row] = [float(res.crush.get(c, np.nan)) for c in CRUSH_COLUMNS]
        meta = f["meta"]
        for k in ("shape_s", "mesh_s", "crush_s"):
            meta[k][row] = float(res.timings.get(k, np.nan))
        meta["fit_reused"][row] = int(bool(res.fit_reused))
        meta["fields_dir"][row] = _enc(res.fields_dir, 256)
        meta["rank"][row] = rank
        meta["attempt"][row] = attempt
        meta["t_start_unix"][row] = t_start
        meta["wall_s"][row] = wall
        meta["error"][row] = _enc(error, 512)
        meta["status"][row] = STATUS_FAILED if error else STATUS_OK
        self.sync()                       # every row above is on disk ...
        meta["done"][row] = 1             # ... before the task counts as finished
        self.sync()

    def _write_grain_reference(self, row: int, ref: dict) -> None:
        """The /grains rows of task ``row``'s grain: its source surface's indices and mesh
        quality (identical from every task of that grain, so rewriting is harmless)."""
        gi = int(self.f["meta/grain_index"][row])
        g = self.f["grains"]
        if "indices" in ref:
            g["indices"][gi] = [ref["indices"].get(c, np.nan) for c in INDEX_COLUMNS]
        for k in ("area_pdf", "height_pdf", "valence_hist"):
            if ref.get(k) is not None:
                g[k][gi] = ref[k]

    def _write_curve(self, row: int, disp: np.ndarray, force: np.ndarray) -> None:
        n = len(disp)
        stride = max(1, -(-n // self.raw_points))
        d, fo = disp[::stride], force[::stride]
        rd = np.full(self.raw_points, np.nan)
        rf = np.full(self.raw_points, np.nan)
        rd[: len(d)] = d
        rf[: len(fo)] = fo
        c = self.f["crush"]
        c["raw_disp"][row] = rd
        c["raw_force"][row] = rf
        c["raw_len"][row] = n
        c["raw_stride"][row] = stride
        c["force"][row] = resample_curve(disp, force, self.grid)

    def write_weibull(self, tables: dict[str, np.ndarray]) -> None:
        """Rank-local write of the /weibull tables (name → array of the dataset shape)."""
        for name, arr in tables.items():
            self.f[f"weibull/{name}"][...] = arr

    def runs(self) -> list[dict]:
        """The run records stored so far."""
        return [json.loads(r) for r in self.f["meta/runs"][...] if r]

    def append_run(self, run: dict, slot: int | None = None) -> int:
        """Store one run record in row ``slot`` of /meta/runs, or the first free row
        (rank-local write); returns the row."""
        rows = self.f["meta/runs"][...]
        if slot is None:
            free = np.flatnonzero(rows == b"")
            if free.size == 0:
                raise StoreError(f"{self.path}: /meta/runs is full ({len(rows)} runs)")
            slot = int(free[0])
        text = json.dumps(run).encode()
        if len(text) > 16384:
            run = {k: v for k, v in run.items() if k != "busy_s"}
            text = json.dumps(run).encode()[:16384]
        self.f["meta/runs"][slot] = text
        self.f["weibull/done"][0] = 1 if run.get("weibull") else 0
        self.sync()
        return slot

    def close(self) -> None:
        """Close collectively."""
        try:
            os.close(self._fd)
        finally:
            self.f.close()


def resample_curve(disp: np.ndarray, force: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Force [N] at the grid displacements by linear interpolation; NaN outside the series.

    ``disp`` must be non-decreasing (platen travel). Grid points beyond the ends of the
    series by less than 1e-6 of the grid span (round-off of the accumulated platen
    travel) take the end values.
    """
    out = np.full(grid.shape, np.nan)
    if len(disp) == 0:
        return out
    tol = 1e-6 * float(grid[-1] - grid[0]) if len(grid) > 1 else 0.0
    inside = (grid >= disp[0] - tol) & (grid <= disp[-1] + tol)
    out[inside] = np.interp(grid[inside], disp, force)
    return out


def weibull_tables(f) -> dict[str, np.ndarray]:
    """The /weibull tables from the finished rows of an open campaign file ``f``.

    Per variant and level, over the grains whose task finished ok: the crushing
    strength σ = F_peak/d² (``crush/summary`` strength_Pa) and every shape index, each
    fitted with :func:`hpcfdem.campaign.weibull.weibull_fit` (least squares on the
    Weibull plot, median ranks). Cells with fewer than 3 positive values stay NaN.
    """
    from .weibull import weibull_fit

    variants = json.loads(f["weibull"].attrs["variants"])
    levels = json.loads(f["weibull"].attrs["levels"])
    ok = (f["meta/done"][...] == 1) & (f["meta/status"][...] == STATUS_OK)
    var = np.char.decode(f["meta/variant"][...])
    lev = f["meta/level"][...]
    strength = f["crush/summary"][:, CRUSH_COLUMNS.index("strength_Pa")]
    idx = f["shapes/indices"][...]
    V, L, K = len(variants), len(levels), len(INDEX_COLUMNS)
    out = {k: np.full((V, L), np.nan) for k in ("strength_modulus", "strength_scale_Pa",
                                                "strength_r2")}
    out["strength_n"] = np.zeros((V, L))
    for k in ("index_modulus", "index_scale", "index_r2"):
        out[k] = np.full((V, L, K), np.nan)

    def fit(x):
        x = x[np.isfinite(x) & (x > 0)]
        if x.size < 3 or np.ptp(x) == 0:
            return None
        return weibull_fit(x)

    for i, v in enumerate(variants):
        for j, lv in enumerate(levels):
            sel = ok & (var == v) & (lev == lv)
            w = fit(strength[sel])
            out["strength_n"][i, j] = int(np.sum(np.isfinite(strength[sel])))
            if w is not None:
                out["strength_modulus"][i, j] = w.modulus
                out["strength_scale_Pa"][i, j] = w.scale
                out["strength_r2"][i, j] = w.r2
            for k in range(K):
                w = fit(idx[sel, k])
                if w is not None:
                    out["index_modulus"][i, j, k] = w.modulus
                    out["index_scale"][i, j, k] = w.scale
                    out["index_r2"][i, j, k] = w.r2
    return out


def stats_text(stats: dict, limit: int) -> bytes:
    """``stats`` as JSON of at most ``limit`` UTF-8 bytes that still parses.

    A row holds ``limit`` bytes; cutting the text itself would leave JSON no reader can
    parse (and so lose the whole row's statistics). The traceback is shortened first,
    then every long text value, keeping their ends (where a traceback or reason says
    most), then the longest entries are dropped and named in ``"cut"``.
    """
    text = json.dumps(stats, default=_json_default).encode()
    if len(text) <= limit:
        return text
    st = json.loads(text)
    for keep in (600, 200):
        if isinstance(st.get("traceback"), str):
            st["traceback"] = st["traceback"][-keep:]
        for k, v in st.items():
            if isinstance(v, str) and len(v) > keep:
                st[k] = "…" + v[-keep:]
        text = json.dumps(st).encode()
        if len(text) <= limit:
            return text
    cut = []
    while len(text) > limit and st:
        k = max(st, key=lambda key: len(json.dumps(st[key])))
        st.pop(k)
        cut.append(k)
        text = json.dumps({**st, "cut": cut}).encode()
    return text[:limit]


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def read_campaign(path) -> dict:
    """Read a campaign file serially into a dict of numpy arrays and decoded attributes.

    Keys are dataset paths (``meta/done``, ``crush/force``, ...) and ``attrs`` (the root
    attributes, JSON fields decoded: ``config``, ``runs``). Raises StoreError when the
    file is missing or not a campaign file.
    """
    import h5py

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise StoreError(f"{path}: not readable as HDF5 ({exc})") from None
    with f:
        if f.attrs.get("layout") != LAYOUT:
            raise StoreError(f"{path}: not an hpcfdem campaign file (layout "
                             f"{f.attrs.get('layout')!r})")
        out: dict = {}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[...]

        f.visititems(visit)
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        attrs["config"] = json.loads(attrs["config_json"])
        attrs["runs"] = [json.loads(r) for r in f["meta/runs"][...] if r]
        out["attrs"] = attrs
        for name in ("shapes/indices", "shapes/fit", "meshes/tet_quality", "crush/summary",
                     "shapes/nmax_indices", "grains/indices"):
            out[f"{name}@columns"] = tuple(json.loads(f[name].attrs["columns"]))
        out["shapes/nmax_rms_dist@method"] = str(f["shapes/nmax_rms_dist"].attrs["method"])
        out["weibull@variants"] = tuple(json.loads(f["weibull"].attrs["variants"]))
        out["weibull@levels"] = tuple(json.loads(f["weibull"].attrs["levels"]))
    out.setdefault("meta/size_m", np.full(out["meta/done"].shape[0], REFERENCE_SIZE_M))
    for k, v in list(out.items()):
        if isinstance(v, np.ndarray) and v.dtype.kind == "S":
            out[k] = np.char.decode(v, "utf-8", "replace")
    return out


def column(data: dict, table: str, name: str) -> np.ndarray:
    """One named column of a 2-D table read by :func:`read_campaign` (e.g. crush/summary)."""
    cols = data[f"{table}@columns"]
    return data[table][:, cols.index(name)]


def write_xdmf(h5path, xdmf_path=None) -> Path:
    """Write an XDMF file next to ``h5path`` showing every finished task's surface.

    One uniform grid per task, named ``t<row>_<grain>_<variant>_<level>``: topology
    from /meshes/faces and geometry from /meshes/vertices through hyperslabs of the
    padded rows, so ParaView reads the surfaces straight from the campaign file.
    """
    import h5py

    h5path = Path(h5path)
    xdmf_path = Path(xdmf_path) if xdmf_path else h5path.with_suffix(".xdmf")
    with h5py.File(h5path, "r") as f:
        done = f["meta/done"][...].astype(bool)
        nv, nf = f["meshes/n_vertices"][...], f["meshes/n_faces"][...]
        grains = np.char.decode(f["meta/grain"][...])
        variants = np.char.decode(f["meta/variant"][...])
        levels = f["meta/level"][...]
        T, vmax, _ = f["meshes/vertices"].shape
        fmax = f["meshes/faces"].shape[1]
    from ..xdmf import data_item, grid, hyperslab, write

    name = h5path.name
    faces = data_item((T, fmax, 3), "Int", 4, f"{name}:/meshes/faces")
    verts = data_item((T, vmax, 3), "Float", 8, f"{name}:/meshes/vertices")
    grids = [grid(f"t{r:04d}_{grains[r]}_{variants[r]}_{levels[r]}", "Triangle", nf[r],
                  hyperslab((r, 0, 0), (1, nf[r], 3), faces),
                  hyperslab((r, 0, 0), (1, nv[r], 3), verts))
             for r in np.flatnonzero(done & (nf > 0))]
    return write(xdmf_path, grids, collection="campaign")

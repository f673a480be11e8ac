"""Campaign configuration and the task list: grains × SH variants × mesh levels.

A campaign TOML (``jobs/demo.toml``, ``jobs/paper.toml``) is read into the frozen
dataclass :class:`CampaignConfig` through :func:`hpcfdem.config.from_dict` (unknown keys
are errors). The task list is the cartesian product

    task index = ((grain · n_variants) + variant) · n_levels + level

(levels of ``shape.subset_levels`` only for a seeded subset of the grains) in that
fixed order, so the same configuration always gives the same row of every task
in the campaign file (resume and shard merge rely on it).

Each task carries a *predicted cost* in seconds from :class:`CostModel`:

    cost = shape_s[variant] + crush_s
    crush_s = s_per_element_step · (1 + interfaces_per_tet) · tets · steps
    tets    = tets_per_tri15 · n_tri^1.5

(the bundled 1 mm spheres have 629 tets at 320 triangles and 42 377 at 5120, i.e. the
volume mesh grows as n_tri^1.5 with ≈ 0.11 tets per triangle^1.5; the explicit step
count is the platen travel over the displacement per step, independent of the mesh).
The defaults follow the FDEM-core target (≤ 5 ms per step on 42 k tets + 82 k
interfaces, i.e. 4e-8 s per element-step); ``hpcfdem bench campaign`` measures the real
per-task costs and projects from those.

The shape fit (SH coefficients of one grain and variant) is shared by all levels of
that grain and variant: :func:`shape_key` names it, and the driver sends tasks with the
same key to the rank that already holds the fit.

Public
------
GrainSet, ShapeConfig, CrushConfig, StoreConfig, CostModel, ScheduleConfig,
SyntheticConfig, CampaignConfig          the configuration (frozen dataclasses)
Task                                     one grain × variant × level
load_campaign(path, overrides)           TOML file → CampaignConfig
campaign_from_dict(data, source)         dict → CampaignConfig (validated)
level_k(n_tri)                           geodesic subdivision count k for 20·4^k triangles
predicted_cost(cfg, variant, level)      predicted seconds of one task
build_tasks(cfg, grains)                 the task list for (dataset, name) grain pairs
subset_grains(cfg, grains)               the grains that run the subset levels
shape_key(task)                          the (grain_index, variant) key of a shared fit
task_list_digest(tasks)                  a short hash of the task list (resume checks)
shard_tasks(tasks, i, n)                 the tasks of shard i of n (balanced by cost)
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ..config import apply_overrides, from_dict, load_toml
from ..errors import ConfigError

VARIANTS = ("spherical", "cartesian")
LEVELS = (80, 320, 1280, 5120)
REFERENCE_SIZE_M = 1.0e-3     # the study's grains: scaled to a 1 mm equivalent sphere


@dataclass(frozen=True)
class GrainSet:
    """Grains taken from one named data set.

    dataset : ``lbs82``, ``frag46`` (the grain-source issue's data sets) or ``ellipsoids``
              (synthetic tri-axial ellipsoids built by :mod:`hpcfdem.campaign.stages`)
    count   : how many grains to take (0 = all of the data set)
    start   : index of the first grain taken (sorted order of the data set)
    """

    dataset: str = "lbs82"
    count: int = 0
    start: int = 0

    def __post_init__(self):
        if self.count < 0 or self.start < 0:
            raise ValueError(f"grain set {self.dataset}: count and start must be >= 0")


@dataclass(frozen=True)
class ShapeConfig:
    """SH reconstruction of every grain: variants, truncation degree and mesh levels.

    levels are triangle counts of the geodesic discretisation, 20·4^k for k = 1..4.
    refit_degrees : the degrees n < nmax refitted for the error and the indices against
                    nmax (() = every n = 1..nmax-1; the degree-nmax fit is always there)
    subset_levels : levels run for a subset of the grains only (e.g. the costly 5120):
                    ``subset_per_dataset`` grains of each data set, drawn without
                    replacement by ``numpy.random.default_rng(subset_seed)`` from the data
                    set's grains of the campaign in their order (:func:`subset_grains`)
    """

    nmax: int = 15
    variants: tuple[str, ...] = VARIANTS
    levels: tuple[int, ...] = LEVELS
    refit_degrees: tuple[int, ...] = ()
    subset_levels: tuple[int, ...] = ()
    subset_per_dataset: int = 8
    subset_seed: int = 0

    def __post_init__(self):
        bad = [v for v in self.variants if v not in VARIANTS]
        if bad or not self.variants:
            raise ValueError(f"shape.variants {list(self.variants)}: allowed {list(VARIANTS)}")
        for lev in self.levels:
            level_k(lev)
        if not self.levels:
            raise ValueError("shape.levels is empty")
        if len(set(self.levels)) != len(self.levels) or len(set(self.variants)) != len(
            self.variants
        ):
            raise ValueError("shape.levels and shape.variants must not repeat")
        if not 1 <= self.nmax <= 40:
            raise ValueError(f"shape.nmax = {self.nmax}: expected 1..40")
        if any(not 1 <= n <= self.nmax for n in self.refit_degrees):
            raise ValueError(f"shape.refit_degrees {list(self.refit_degrees)}: expected "
                             f"degrees 1..nmax = {self.nmax}")
        if not set(self.subset_levels) <= set(self.levels):
            raise ValueError(f"shape.subset_levels {list(self.subset_levels)} must be among "
                             f"shape.levels {list(self.levels)}")
        if self.subset_per_dataset < 1:
            raise ValueError("shape.subset_per_dataset must be >= 1")


@dataclass(frozen=True)
class CrushConfig:
    """The FDEM crush of every task.

    enabled     : false runs the shape stage only
    scene       : scene TOML giving material and loading ('' = the FDEM defaults)
    overrides   : ``key=value`` overrides of scene keys (as ``hpcfdem crush --set``)
    max_displacement_m : platen travel at which the crush of a grain of the reference
                  size (1 mm) stops [m] (0.06 mm in the study)
    sizes_m     : equivalent diameters the grains are scaled to [m] (the size axis:
                  every grain × variant × level is crushed at each size); a grain of
                  size d travels max_displacement_m · d / 1 mm, the same nominal strain
    """

    enabled: bool = True
    scene: str = ""
    overrides: tuple[str, ...] = ()
    max_displacement_m: float = 6.0e-5
    sizes_m: tuple[float, ...] = (REFERENCE_SIZE_M,)

    def __post_init__(self):
        if not self.max_displacement_m > 0:
            raise ValueError("crush.max_displacement_m must be > 0")
        if not self.sizes_m or any(not d > 0 for d in self.sizes_m) or len(
                set(self.sizes_m)) != len(self.sizes_m):
            raise ValueError(f"crush.sizes_m {list(self.sizes_m)}: expected distinct sizes "
                             "> 0 [m]")

    def travel_m(self, size_m: float) -> float:
        """Platen travel [m] of a grain of equivalent diameter ``size_m`` [m]."""
        return self.max_displacement_m * (size_m / REFERENCE_SIZE_M)


@dataclass(frozen=True)
class StoreConfig:
    """Fixed dataset shapes of the campaign file.

    curve_points : samples of the common displacement grid 0..max_displacement_m
    raw_points   : capacity of the padded raw series (longer series are thinned by an
                   integer stride, which is stored)
    fields_grains: grain names whose crushes also write their whole output (fields.vtu
                   and fields.h5 with von Mises at the peak, damage and fragments,
                   summary.json, curve.h5) into ``<file stem>_fields/<grain>_<variant>_
                   <level>/`` beside the campaign file, named in ``meta/fields_dir``: the
                   fracture patterns of the report
    """

    curve_points: int = 256
    raw_points: int = 4096
    fields_grains: tuple[str, ...] = ()

    def __post_init__(self):
        if self.curve_points < 2 or self.raw_points < 2:
            raise ValueError("store.curve_points and store.raw_points must be >= 2")


@dataclass(frozen=True)
class CostModel:
    """Predicted seconds per task (see the module docstring for the formula)."""

    shape_spherical_s: float = 0.5
    shape_cartesian_s: float = 2.0
    mesh_s_per_tet: float = 2.0e-5
    tets_per_tri15: float = 0.11
    interfaces_per_tet: float = 1.94
    s_per_element_step: float = 4.0e-8
    displacement_per_step_m: float = 2.0e-9


@dataclass(frozen=True)
class ScheduleConfig:
    """How tasks are spread over the ranks.

    policy          : ``dynamic`` (rank 0 hands out tasks largest-first while also
                      working) or ``static`` (a split by predicted cost, no messages)
    order           : ``largest_first`` (by predicted cost: the best load balance) or
                      ``coarse_first`` (level by level, coarsest first, largest first
                      within a level: a campaign stopped part-way has whole coarse levels)
    group_ranks     : ranks per group for the largest tasks (1 = every task on one rank)
    group_min_level : tasks of at least this many triangles run on a group of
                      ``group_ranks`` ranks (0 = never), crushed domain-decomposed over
                      the group's communicator
    progress_every_s: the least time between two progress lines on rank 0
    threads_per_rank: BLAS and numba threads of each rank (0 = leave as they are); one
                      rank per core wants 1 (a multi-threaded SVD fit on a busy core
                      measured 20-200x slower than single-threaded here)
    isolation       : ``process`` (each rank runs its one-rank tasks in a child process
                      that it restarts after a crash: a segfault or an out-of-memory kill
                      fails that task, not the campaign; :mod:`hpcfdem.campaign.worker`)
                      or ``none`` (in the rank itself: a stage function that cannot be
                      pickled, or a debugger). Group tasks always run in the ranks (their
                      crush communicates over MPI)
    task_timeout_s  : with ``process``, a task still running after this many seconds
                      has its process killed and is recorded as failed (0 = no limit;
                      a native library caught in an endless loop costs one task)
    """

    policy: Literal["dynamic", "static"] = "dynamic"
    order: Literal["largest_first", "coarse_first"] = "largest_first"
    group_ranks: int = 1
    group_min_level: int = 0
    progress_every_s: float = 5.0
    threads_per_rank: int = 1
    isolation: Literal["process", "none"] = "process"
    task_timeout_s: float = 0.0

    def __post_init__(self):
        if self.group_ranks < 1:
            raise ValueError("schedule.group_ranks must be >= 1")
        if self.threads_per_rank < 0:
            raise ValueError("schedule.threads_per_rank must be >= 0")
        if not self.task_timeout_s >= 0:
            raise ValueError("schedule.task_timeout_s must be >= 0 (0: no limit)")


@dataclass(frozen=True)
class SyntheticConfig:
    """The ``synthetic`` stage (tests of the campaign machinery without SH/FDEM).

    delay_s : extra wall time per task [s], spread over the curve computation so that a
              task is killable mid-run in the kill-and-resume test
    broken  : grain names whose surface is corrupted (NaN vertex) so their tasks fail
    crash   : grain names whose tasks end their own process after the shape stage, as a
              native library would: ``crash_signal`` SIGSEGV reads address 0 through
              ctypes (a real segmentation fault), any other signal is sent with os.kill
              (SIGKILL stands for the out-of-memory killer)
    abort   : grain names whose crush stops at half the travel with a SimulationError,
              keeping the curve so far (as an FDEM crush stopped by its energy alarm)
    """

    delay_s: float = 0.0
    broken: tuple[str, ...] = ()
    crash: tuple[str, ...] = ()
    crash_signal: str = "SIGSEGV"
    abort: tuple[str, ...] = ()

    def __post_init__(self):
        import signal

        if self.crash_signal not in signal.Signals.__members__:
            raise ValueError(f"synthetic.crash_signal = {self.crash_signal!r}: expected a "
                             "signal name such as SIGSEGV or SIGKILL")


@dataclass(frozen=True)
class CampaignConfig:
    """A whole campaign: which grains, which stages, how stored and scheduled.

    stage : ``full`` (shape + crush), ``shape`` (shape stage only) or ``synthetic``
            (closed-form stand-in on ellipsoids, for testing the driver and the store)
    """

    name: str = "campaign"
    stage: Literal["full", "shape", "synthetic"] = "full"
    grains: tuple[GrainSet, ...] = (GrainSet("lbs82"), GrainSet("frag46"))
    shape: ShapeConfig = field(default_factory=ShapeConfig)
    crush: CrushConfig = field(default_factory=CrushConfig)
    store: StoreConfig = field(default_factory=StoreConfig)
    cost: CostModel = field(default_factory=CostModel)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)

    def __post_init__(self):
        if not self.grains:
            raise ValueError("grains is empty")


@dataclass(frozen=True)
class Task:
    """One crush: grain × variant × level (× size), with its row ``index`` in the file."""

    index: int
    grain_index: int
    dataset: str
    grain: str
    variant: str
    level: int
    nmax: int
    cost: float
    group: bool = False
    size_m: float = REFERENCE_SIZE_M


def campaign_from_dict(data: dict, source: str = "campaign") -> CampaignConfig:
    """Validate a campaign dict into :class:`CampaignConfig` (raises ConfigError)."""
    return from_dict(CampaignConfig, data, source)


def load_campaign(path: str | Path, overrides: list[str] | None = None) -> CampaignConfig:
    """Read a campaign TOML file, apply ``key=value`` overrides, validate."""
    data = apply_overrides(load_toml(path), overrides)
    return campaign_from_dict(data, str(path))


def level_k(n_tri: int) -> int:
    """Subdivision count k of an icosahedron with ``n_tri`` = 20·4^k triangles."""
    k, n = 0, 20
    while n < n_tri:
        n *= 4
        k += 1
    if n != n_tri or k < 1:
        raise ValueError(f"level {n_tri}: expected 20*4^k triangles (80, 320, 1280, 5120, ...)")
    return k


def predicted_tets(cfg: CampaignConfig, level: int) -> float:
    """Predicted tetrahedra of the volume mesh of a level-``level`` surface."""
    return cfg.cost.tets_per_tri15 * level**1.5


def predicted_cost(cfg: CampaignConfig, variant: str, level: int,
                   size_m: float = REFERENCE_SIZE_M) -> float:
    """Predicted wall seconds of one task on one rank (module docstring formula; the
    steps grow with the travel of a grain of ``size_m``)."""
    c = cfg.cost
    shape = c.shape_spherical_s if variant == "spherical" else c.shape_cartesian_s
    tets = predicted_tets(cfg, level)
    shape += c.mesh_s_per_tet * tets
    if cfg.stage == "shape" or not cfg.crush.enabled:
        return shape
    steps = cfg.crush.travel_m(size_m) / c.displacement_per_step_m
    return shape + c.s_per_element_step * (1.0 + c.interfaces_per_tet) * tets * steps


def subset_grains(cfg: CampaignConfig, grains: list[tuple[str, str]]) -> set[int]:
    """Grain indices that also run the ``shape.subset_levels``.

    Per data set, ``min(subset_per_dataset, n)`` of its n grains (in campaign order),
    drawn without replacement by ``numpy.random.default_rng(subset_seed)``: the same
    configuration and grain list always give the same subset.
    """
    import numpy as np

    by_set: dict[str, list[int]] = {}
    for gi, (dataset, _) in enumerate(grains):
        by_set.setdefault(dataset, []).append(gi)
    rng = np.random.default_rng(cfg.shape.subset_seed)
    out: set[int] = set()
    for dataset in sorted(by_set):
        members = by_set[dataset]
        k = min(cfg.shape.subset_per_dataset, len(members))
        out.update(int(members[i]) for i in rng.choice(len(members), size=k, replace=False))
    return out


def build_tasks(cfg: CampaignConfig, grains: list[tuple[str, str]]) -> list[Task]:
    """The task list for the grains ``[(dataset, name), ...]`` in campaign order.

    Task ``index`` runs grain-major, then variant, then level, then size (module
    docstring); a level of ``shape.subset_levels`` is listed only for the grains of
    :func:`subset_grains`.
    """
    tasks = []
    subset = subset_grains(cfg, grains) if cfg.shape.subset_levels else set()
    for gi, (dataset, name) in enumerate(grains):
        for variant in cfg.shape.variants:
            for level in cfg.shape.levels:
                if level in cfg.shape.subset_levels and gi not in subset:
                    continue
                group = (
                    cfg.schedule.group_ranks > 1
                    and cfg.schedule.group_min_level > 0
                    and level >= cfg.schedule.group_min_level
                )
                for size in cfg.crush.sizes_m:
                    tasks.append(Task(
                        index=len(tasks), grain_index=gi, dataset=dataset, grain=name,
                        variant=variant, level=level, nmax=cfg.shape.nmax,
                        cost=predicted_cost(cfg, variant, level, size), group=group,
                        size_m=float(size),
                    ))
    return tasks


def shape_key(task: Task) -> tuple[int, str]:
    """Key of the SH fit shared by every level of one grain and variant."""
    return (task.grain_index, task.variant)


def task_list_digest(tasks: list[Task]) -> str:
    """16 hex digits identifying the task list (grain, variant, level, nmax, size per
    row; the size only where it is not the reference 1 mm, so that the digests of
    single-size lists are those of the lists before the size axis)."""
    h = hashlib.sha256()
    for t in tasks:
        size = "" if t.size_m == REFERENCE_SIZE_M else f":{t.size_m!r}"
        h.update(f"{t.index}:{t.dataset}:{t.grain}:{t.variant}:{t.level}:{t.nmax}{size};"
                 .encode())
    return h.hexdigest()[:16]


def shard_tasks(tasks: list[Task], shard: int, n_shards: int) -> list[Task]:
    """The tasks of shard ``shard`` (0-based) of ``n_shards``, balanced by predicted cost.

    Whole shape keys (all levels of one grain and variant) go to one shard, so a fit is
    never repeated across shards; keys are dealt largest-first to the least loaded shard
    (longest-processing-time rule). Deterministic.
    """
    if not 0 <= shard < n_shards:
        raise ConfigError(f"shard {shard}/{n_shards}: expected 0 <= i < n")
    groups: dict[tuple[int, str], list[Task]] = {}
    for t in tasks:
        groups.setdefault(shape_key(t), []).append(t)
    order = sorted(groups, key=lambda k: (-sum(t.cost for t in groups[k]), k))
    load = [0.0] * n_shards
    owner: dict[tuple[int, str], int] = {}
    for k in order:
        s = min(range(n_shards), key=lambda i: (load[i], i))
        owner[k] = s
        load[s] += sum(t.cost for t in groups[k])
    return [t for t in tasks if owner[shape_key(t)] == shard]


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` → (i, n) with 0 <= i < n (ConfigError otherwise)."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ConfigError(f"--shard {text!r}: expected i/n, e.g. 0/4") from None
    if not 0 <= i < n:
        raise ConfigError(f"--shard {text!r}: expected 0 <= i < n")
    return i, n

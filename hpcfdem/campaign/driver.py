"""The campaign driver: tasks over MPI ranks, one parallel HDF5 file, resume.

Scheduling
----------
The tasks are dealt by the task farm of :mod:`hpcfdem.parallel.taskfarm`: rank 0 is the
coordinator *and* a worker, a coordinator thread on rank 0 answers the other workers'
requests while rank 0's main thread runs tasks too (MPI_THREAD_MULTIPLE; the thread
never touches HDF5). :class:`Coordinator` is what the farm asks for the next task.

* ``dynamic`` — a worker asking for work gets the largest pending task by predicted
  cost (longest-processing-time first), preferring, among tasks at least half that
  large, one whose SH fit the worker already holds (so a grain × variant is fitted
  once and its other levels reuse it).
* ``static`` — the pending tasks are split up front by predicted cost (whole shape
  keys dealt largest-first to the least-loaded worker); the same request protocol
  then only serves each worker its own list, so progress is still reported.

``schedule.order = "coarse_first"`` hands the tasks out level by level instead (the
coarsest first, largest first within a level), so that a campaign spread over several
sessions has whole coarse levels to report after each of them.

Tasks of at least ``schedule.group_min_level`` triangles run first on groups of
``schedule.group_ranks`` ranks (sub-communicators from
:func:`hpcfdem.parallel.comm.split_groups`): the group's first rank talks to the
coordinator, broadcasts each task to its group, and every group rank calls the stage
with the group communicator; the stage crushes domain-decomposed over it
(:func:`hpcfdem.fdem.solver.crush` with ``comm``). The remaining tasks then run
one per rank.

Every rank writes its own tasks' rows (independent MPI-IO) and marks a task done only
after its rows are synced (:meth:`CampaignStore.write_task`). A task that raises is
recorded with its error (status 2) and the campaign goes on. With
``schedule.isolation = "process"`` (the default) a rank runs its one-rank tasks in a
child process (:class:`hpcfdem.campaign.worker.TaskWorker`): a task that kills that
process (a segmentation fault in gmsh or a numba kernel, the out-of-memory killer) is
recorded as failed with the signal and the stage it died in, keeping the rows it had
sent, and the rank starts a new child for its next task. ``resume`` re-opens the file
and skips every task marked done, failed ones included (``retry_failed`` re-runs them),
so a task that crashes its process is never run again by a plain resume.

Imbalance of a run: busy time per rank b_r (sum of its task wall times),
imbalance = max(b) / mean(b) − 1, efficiency = Σ b / (ranks · wall); both are stored
in the run record (``/meta/runs``) with the scheduling policy and the CPU time of each
rank, its task processes included (cpu_s / busy_s well below 1 means the cores were
shared with other work). The record is written when the run starts (status
``started``, with its code's git hash and host) and completed at its end (status
``finished``): a run killed part-way stays on record, so a campaign spread over
sessions says which code ran when.

Public
------
run_campaign(cfg, out, comm, ...)       run (or resume) a campaign; summary dict on all ranks
Coordinator                             the task-picking state (thread-safe, testable alone)
static_assignment(tasks, n_workers)     the static split by predicted cost
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np

from .tasks import CampaignConfig, Task, build_tasks, shape_key, shard_tasks


def task_order(order: str):
    """Sort key of the pending tasks: ``largest_first`` (predicted cost, descending) or
    ``coarse_first`` (level ascending, then cost descending); the row breaks ties."""
    if order == "coarse_first":
        return lambda t: (t.level, -t.cost, t.index)
    return lambda t: (-t.cost, t.index)


def static_assignment(tasks: list[Task], n_workers: int,
                      order: str = "largest_first") -> list[list[Task]]:
    """Split ``tasks`` over ``n_workers`` by predicted cost (LPT over shape keys).

    All tasks of one shape key go to one worker; keys are dealt largest-first to the
    least-loaded worker; each worker's list is then ordered by :func:`task_order`.
    """
    groups: dict = {}
    for t in tasks:
        groups.setdefault(shape_key(t), []).append(t)
    keys = sorted(groups, key=lambda k: (-sum(t.cost for t in groups[k]), k))
    load = [0.0] * n_workers
    out: list[list[Task]] = [[] for _ in range(n_workers)]
    for k in keys:
        w = min(range(n_workers), key=lambda i: (load[i], i))
        out[w] += groups[k]
        load[w] += sum(t.cost for t in groups[k])
    for lst in out:
        lst.sort(key=task_order(order))
    return out


def _fmt_s(s: float) -> str:
    s = int(max(0, round(s)))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Coordinator:
    """Which task each worker does next, and the progress of the run (thread-safe).

    Parameters
    ----------
    tasks : the pending tasks of this phase (a worker is named by its world rank)
    workers : world ranks that ask for work
    policy : ``dynamic`` or ``static``
    order : ``largest_first`` or ``coarse_first`` (:func:`task_order`)
    total, already : tasks of the whole file and those finished before this run
    stream : where the progress line goes (None: silent)
    """

    def __init__(self, tasks: list[Task], workers: list[int], policy: str,
                 total: int, already: int, stream=None, every_s: float = 5.0,
                 failed_before: int = 0, label: str = "campaign",
                 order: str = "largest_first"):
        self.lock = threading.Lock()
        self.policy = policy
        self.pending = sorted(tasks, key=task_order(order))
        self.coarse_first = order == "coarse_first"
        self.keys: dict[int, set] = {w: set() for w in workers}
        self.queues: dict[int, list[Task]] = {}
        if policy == "static":
            split = static_assignment(tasks, len(workers), order)
            self.queues = {w: split[i] for i, w in enumerate(workers)}
        self.total, self.done, self.failed = total, already, failed_before
        self.run_cost = sum(t.cost for t in tasks)
        self.done_cost = 0.0
        self.running: dict[int, Task] = {}
        self.t0 = time.time()
        self.stream, self.every_s, self.last_print = stream, every_s, 0.0
        self.label = label

    def next_for(self, worker: int) -> Task | None:
        """The task ``worker`` does next, or None when there is none left for it."""
        with self.lock:
            if self.policy == "static":
                q = self.queues.get(worker, [])
                t = q.pop(0) if q else None
            else:
                t = self._pick(worker)
            if t is not None:
                self.running[worker] = t
                self.keys[worker].add(shape_key(t))
            return t

    def _pick(self, worker: int) -> Task | None:
        if not self.pending:
            return None
        best = self.pending[0]
        held = self.keys.get(worker, set())
        choice = best
        if shape_key(best) not in held:
            for t in self.pending:
                if t.cost < 0.5 * best.cost or (self.coarse_first and t.level != best.level):
                    break
                if shape_key(t) in held:
                    choice = t
                    break
        self.pending.remove(choice)
        return choice

    def report(self, worker: int, task_index: int, ok: bool, cost: float) -> None:
        """Record that ``worker`` finished a task (ok or failed); maybe print progress."""
        with self.lock:
            self.running.pop(worker, None)
            self.done += 1
            self.failed += 0 if ok else 1
            self.done_cost += cost
            self._progress(force=self.done == self.total)

    def progress_line(self) -> str:
        """``label: 12/40 done, 1 failed, 2 running, elapsed 0:00:31, ETA 0:01:05``."""
        el = time.time() - self.t0
        eta = "?"
        if self.done_cost > 0:
            eta = _fmt_s(el * (self.run_cost - self.done_cost) / self.done_cost)
        return (f"{self.label}: {self.done}/{self.total} done, {self.failed} failed, "
                f"{len(self.running)} running, elapsed {_fmt_s(el)}, ETA {eta}")

    def _progress(self, force: bool = False) -> None:
        if self.stream is None:
            return
        now = time.time()
        if force or now - self.last_print >= self.every_s:
            self.last_print = now
            print(self.progress_line(), file=self.stream, flush=True)


class _Runner:
    """One rank's side of the run: executes tasks and writes their rows."""

    def __init__(self, cfg, store, ctx, stage_fn, comm, row_of: dict[int, int],
                 attempts: np.ndarray, worker=None):
        self.cfg, self.store, self.ctx, self.stage_fn = cfg, store, ctx, stage_fn
        self.comm, self.row_of, self.attempts = comm, row_of, attempts
        self.worker = worker
        self.busy = 0.0
        self.ran = 0
        self.failed = 0
        self.fits = 0

    def execute(self, task: Task, gcomm, write: bool) -> bool:
        """Run ``task`` on this rank (group ``gcomm``); the group leader writes the rows.

        A one-rank task goes to the rank's task process when there is one; a group task
        runs here (its crush communicates over ``gcomm``).
        """
        from .store import TaskResult

        t_start = time.time()
        t0 = time.perf_counter()
        if self.worker is not None and gcomm.Get_size() == 1:
            res, error, fits = self.worker.run(task)
            self.fits += fits
        else:
            res, error = TaskResult(), ""
            fits0 = self.ctx.n_fits
            try:
                self.stage_fn(task, self.ctx, gcomm, res)
            except Exception as exc:  # recorded, the campaign goes on
                error = f"{type(exc).__name__}: {exc}"
                tb = traceback.format_exc(limit=4)
                res.stats["traceback"] = tb[-1500:]
            self.fits += self.ctx.n_fits - fits0
        if gcomm.Get_size() > 1:              # a group fails together
            errors = gcomm.allgather(error)
            error = next((e for e in errors if e), "")
        wall = time.perf_counter() - t0
        self.busy += wall
        if write:
            row = self.row_of[task.index]
            self.store.write_task(row, res, rank=self.comm.Get_rank(),
                                  attempt=int(self.attempts[row]) + 1,
                                  t_start=t_start, wall=wall, error=error)
            self.ran += 1
            self.failed += bool(error)
        return not error


def _phase(runner: _Runner, tasks: list[Task], comm, group_size: int, policy: str,
           coord_kw: dict) -> None:
    """Run ``tasks`` over groups of ``group_size`` ranks, the coordinator on rank 0.

    The task farm (:func:`hpcfdem.parallel.taskfarm.run_farm`) hands out task numbers
    (``Task.index``, the same list on every rank); a worker group's leader writes the rows,
    and reports whether the task succeeded.
    """
    from ..parallel.taskfarm import run_farm, worker_ranks

    by_index = {t.index: t for t in tasks}
    next_for = report = None
    if comm.Get_rank() == 0:
        coord = Coordinator(tasks, worker_ranks(comm.Get_size(), group_size), policy,
                            **coord_kw)

        def next_for(worker: int) -> int | None:
            t = coord.next_for(worker)
            return None if t is None else t.index

        def report(worker: int, index: int, ok: bool) -> None:
            coord.report(worker, index, ok, by_index[index].cost)

    def execute(index: int, gcomm) -> bool:
        return runner.execute(by_index[index], gcomm, write=gcomm.Get_rank() == 0)

    run_farm(comm, next_for, report, execute, group_size)


def run_campaign(cfg: CampaignConfig, out, comm, *, resume: bool = False,
                 shard: tuple[int, int] = (0, 1), retry_failed: bool = False,
                 stage_fn=None, progress=sys.stderr) -> dict:
    """Run (or resume) the campaign ``cfg`` into the HDF5 file ``out`` on ``comm``.

    Parameters
    ----------
    cfg : the campaign
    out : output file; with ``resume`` an existing file is continued (a missing one is
          created), without it the file is overwritten
    comm : the communicator every rank of the job calls this with
    shard : (i, n) run only shard i of n of the task list (a SLURM array task)
    retry_failed : with resume, run the tasks recorded as failed again
    stage_fn : ``f(task, ctx, comm, result)`` (default :func:`stages.run_task`)
    progress : stream for rank 0's progress line (None: silent)

    Returns
    -------
    dict (identical on every rank): tasks, done, failed, ran_now, wall_s, imbalance,
    efficiency, busy_s per rank, fits computed, task processes that died
    (``task_crashes``) and were started (``task_processes``), out.
    """
    from . import stages
    from .store import STATUS_FAILED, create_store, open_store, weibull_tables

    check_comm(comm)
    cpu0 = _cpu_s()
    if cfg.schedule.threads_per_rank > 0:
        import numpy  # noqa: F401  (load BLAS so that its thread count can be set)

        limit_threads(cfg.schedule.threads_per_rank)
    t_wall = time.perf_counter()
    stage_fn = stage_fn or stages.run_task
    out = Path(out)
    grains = stages.grain_list(cfg, comm)
    all_tasks = build_tasks(cfg, grains)
    tasks = shard_tasks(all_tasks, *shard) if shard[1] > 1 else all_tasks
    worker = None                        # started on a rank's first one-rank task
    if cfg.schedule.isolation == "process":
        from .worker import TaskWorker

        worker = TaskWorker(cfg, grains, stage_fn, out)
    exists = comm.bcast(out.exists() if comm.Get_rank() == 0 else None, root=0)
    resumed = bool(resume and exists)
    if resumed:
        store = open_store(out, cfg, tasks, comm, shard)
    else:
        store = create_store(out, cfg, tasks, grains, comm, shard, len(all_tasks))
    ctx = stages.StageContext(cfg, grains, out)
    slot = None
    record: dict = {}
    try:
        if comm.Get_rank() == 0:
            # a run is on record from its start: one killed before its end stays
            # "started", with the code and the time that ran its tasks
            from ..provenance import provenance

            prov = provenance()
            record = {"status": "started", "started_utc": prov["created_utc"],
                       "git_hash": prov["git_hash"], "hpcfdem_version": prov["hpcfdem_version"],
                       "host": prov["host"], "ranks": comm.Get_size(), "resumed": resumed,
                       "policy": cfg.schedule.policy}
            slot = store.append_run(record)
        if not resumed and comm.Get_rank() == 0:
            _write_grains(store, ctx, tasks)
        comm.Barrier()
        done = store.done_mask()
        status = store.status()
        attempts = store.f["meta/attempt"][...]
        todo = ~done
        if retry_failed:
            todo |= status == STATUS_FAILED
        row_of = {t.index: r for r, t in enumerate(tasks)}
        pending = [t for r, t in enumerate(tasks) if todo[r]]
        already = int(len(tasks) - len(pending))
        failed_before = int(np.sum(done & (status == STATUS_FAILED) & ~todo))
        runner = _Runner(cfg, store, ctx, stage_fn, comm, row_of, attempts, worker)
        coord_kw = dict(total=len(tasks), already=already, failed_before=failed_before,
                        stream=progress if comm.Get_rank() == 0 else None,
                        every_s=cfg.schedule.progress_every_s, label=cfg.name,
                        order=cfg.schedule.order)
        gsize = min(cfg.schedule.group_ranks, comm.Get_size())
        big = [t for t in pending if t.group] if gsize > 1 else []
        small = [t for t in pending if not (t.group and gsize > 1)]
        if big:
            _phase(runner, big, comm, gsize, cfg.schedule.policy, coord_kw)
            coord_kw["already"] += len(big)
        _phase(runner, small, comm, 1, cfg.schedule.policy, coord_kw)
        wall = time.perf_counter() - t_wall
        busy = comm.allgather(runner.busy)
        cpu = comm.allgather(_cpu_s() - cpu0 + (worker.live_cpu_s if worker else 0.0))
        ran = comm.allreduce(runner.ran)
        fits = comm.allreduce(runner.fits)
        crashes = comm.allreduce(worker.crashes if worker else 0)
        started = comm.allreduce(worker.started if worker else 0)
        store.f.flush()                       # collective: every rank's rows visible
        comm.Barrier()
        weibull_ok = False
        if comm.Get_rank() == 0:
            try:
                store.write_weibull(weibull_tables(store.f))
                weibull_ok = True
            except Exception as exc:  # statistics must not lose the campaign
                print(f"{cfg.name}: weibull statistics skipped: {exc}", file=sys.stderr)
        weibull_ok = comm.bcast(weibull_ok, root=0)
        done = store.done_mask()
        status = store.status()
        mean_busy = float(np.mean(busy)) if busy else 0.0
        summary = {
            "out": str(out), "tasks": len(tasks), "tasks_total": len(all_tasks),
            "shard": f"{shard[0]}/{shard[1]}", "ranks": comm.Get_size(),
            "policy": cfg.schedule.policy, "resumed": resumed, "skipped": already,
            "ran_now": int(ran), "done": int(done.sum()),
            "failed": int(np.sum(done & (status == STATUS_FAILED))),
            "wall_s": round(wall, 3), "busy_s": [round(b, 3) for b in busy],
            "cpu_s": [round(c, 3) for c in cpu],
            "imbalance": round(max(busy) / mean_busy - 1.0, 4) if mean_busy > 0 else 0.0,
            "efficiency": round(sum(busy) / (len(busy) * wall), 4) if wall > 0 else 0.0,
            "fits_computed": int(fits), "task_crashes": int(crashes),
            "task_processes": int(started), "weibull": weibull_ok,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        summary = comm.bcast(summary, root=0)
        if comm.Get_rank() == 0:
            store.append_run({**record, **summary, "status": "finished"}, slot)
    finally:
        if worker is not None:
            worker.close()
        store.close()
    if comm.Get_rank() == 0:
        from .store import write_xdmf

        try:
            write_xdmf(out)
        except Exception as exc:
            print(f"{cfg.name}: XDMF not written: {exc}", file=sys.stderr)
    comm.Barrier()
    return summary


def _cpu_s() -> float:
    """CPU time [s] of this process and of its reaped children (task processes)."""
    import resource

    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


def limit_threads(n: int) -> dict:
    """Set the BLAS (OpenBLAS, loaded in this process) and numba thread counts to ``n``.

    Works after numpy is imported (the environment variables would be too late): the
    loaded OpenBLAS libraries are found in /proc/self/maps and their
    ``*openblas_set_num_threads*`` entry points called. Returns what was set.
    """
    import ctypes
    import sys as _sys

    done: dict = {}
    try:
        with open("/proc/self/maps") as fh:
            libs = sorted({line.split()[-1] for line in fh if "openblas" in line.lower()
                           and line.split()[-1].startswith("/")})
    except OSError:
        libs = []
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_",
                    "openblas_set_num_threads", "scipy_openblas_set_num_threads"):
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done[Path(path).name] = n
                break
    if "numba" in _sys.modules:
        try:
            import numba

            numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
            done["numba"] = numba.get_num_threads()
        except (ValueError, AttributeError):
            pass
    return done


def _write_grains(store, ctx, tasks: list[Task]) -> None:
    """Rank 0: the /grains rows (volume, size, star-shapedness) of the campaign's grains."""
    from ..shapes.surface import equivalent_diameter

    seen = sorted({t.grain_index for t in tasks})
    for gi in seen:
        try:
            s = ctx.surface(gi)
            vol = s.volume
            star, frac = -1, np.nan
            if ctx.grains[gi][0] != "ellipsoids":
                from ..shapes.star import is_star_shaped

                st = is_star_shaped(s)
                if isinstance(st, tuple):
                    star, frac = int(bool(st[0])), float(st[1])
                else:
                    star = int(bool(st))
            else:
                star = 1
            store.write_grain(gi, s.source, vol, equivalent_diameter(vol), star, frac)
        except Exception as exc:  # a bad grain fails its tasks later, with the reason
            store.write_grain(gi, f"unreadable: {exc}", np.nan, np.nan)
    store.sync()


def check_comm(comm) -> None:
    """Raise ParallelError when ``comm`` cannot run the threaded coordinator."""
    from ..parallel.taskfarm import check_thread_support

    check_thread_support(comm, "the campaign coordinator")

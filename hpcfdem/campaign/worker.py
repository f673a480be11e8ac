"""One rank's tasks in a child process, so that a crash costs one task, not the campaign.

A segmentation fault in native code (gmsh, a numba kernel) or an out-of-memory kill
ends the process it happens in. Run in the rank itself, that ends the rank and with it
the MPI job; run in a child, it ends the child: the rank records the task as failed
with the signal and the stage it was in, keeps the rows the task had sent so far, starts
a new child and goes on.

    rank (MPI, HDF5)                       child (no MPI, no HDF5)
    ────────────────                       ───────────────────────
    start: (cfg, grains, stage_fn, ...) ─► StageContext(cfg, grains, campaign_file)
    send task ───────────────────────────► stage_fn(task, ctx, SerialComm(), res)
              ◄─── ("checkpoint", stage, res)   before the mesh and the crush stage
              ◄─── ("done", res, error, fits, cpu)   the task's rows, its error ('' if
                                                  ok), its SH fits, the child's CPU [s]
    EOF on the socket → the child died: its exit status gives the signal → failed row,
    a new child for the next task

The child is ``python -m hpcfdem.campaign.worker FD``, started by fork and exec (never a
bare fork of an MPI process), talking pickles over one end of a socket pair.
multiprocessing's ``spawn`` and ``forkserver`` would do the same but re-run the parent's
``__main__`` in every child (an MPI launcher's script, a test session), so the child is
started directly. It imports the package the rank runs (its directory first on the
child's PYTHONPATH), never initialises MPI (``mpi4py.MPI`` is made unimportable in it),
never opens the campaign file, and is killed by the kernel when its rank goes
(``PR_SET_PDEATHSIG``), so a killed job leaves no task running. A child keeps its
StageContext (grain surfaces, SH fits, scene, compiled kernels) from task to task;
after a crash the new child starts with an empty one, which changes run times only:
every task stores the same rows whether its fit was cached or not.

Public
------
TaskWorker(cfg, grains, stage_fn, campaign_file)
                                     a rank's child process: run(task) -> (res, error, fits)
WorkerCrashError                     the failure recorded for a task whose process died
SerialComm                           the one-rank communicator stage functions get in the child
crash_message(returncode, stage)     the error text of a task whose process died
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import subprocess
import sys
import time
import traceback
from pathlib import Path

from ..errors import HpcfdemError


class WorkerCrashError(HpcfdemError):
    """A task's process ended without a result (killed by a signal, or exited)."""


class SerialComm:
    """The communicator of a task in a child process: one rank, no messages.

    A one-rank task's stage asks its communicator for size and rank only (groups of
    ranks run in the rank process, :mod:`hpcfdem.campaign.driver`).
    """

    def Get_size(self) -> int:  # noqa: N802 (the mpi4py name)
        return 1

    def Get_rank(self) -> int:  # noqa: N802
        return 0


def crash_message(code: int | None, stage: str) -> str:
    """``task process killed by signal 11 (SIGSEGV) in the mesh stage`` and the like.

    ``code`` is the child's return code as subprocess gives it: −n for signal n, a
    positive exit status, or None when it could not be read.
    """
    if code is not None and code < 0:
        how = f"killed by signal {-code} ({_signal_name(code) or 'unknown signal'})"
        if -code == signal.SIGKILL:
            how += ", e.g. the out-of-memory killer"
    elif code is None:
        how = "ended without a result"
    else:
        how = f"exited with status {code} without a result"
    return f"task process {how} in the {stage} stage; the rank started a new one"


def _die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent ends (Linux prctl)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)          # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):                  # not Linux: the EOF below still ends it
        pass


def _signal_name(returncode: int | None) -> str:
    """``SIGSEGV`` for a return code of −11; '' when it is not a known signal."""
    if returncode is None or returncode >= 0:
        return ""
    try:
        return signal.Signals(-returncode).name
    except ValueError:
        return ""


def _child_main(fd: int) -> None:
    """The child's loop: receive a task, run it, send its rows; return on None or EOF."""
    from multiprocessing.connection import Connection

    _die_with_parent()
    conn = Connection(fd)
    try:
        start = conn.recv()
    except (EOFError, OSError):
        return
    if start is None:
        return
    cfg, grains, stage_fn, campaign_file, rank_pid = start
    if os.getppid() != rank_pid:
        return                                          # the rank is already gone
    from .driver import limit_threads
    from .stages import StageContext
    from .store import TaskResult

    if cfg.schedule.threads_per_rank > 0:
        import numpy  # noqa: F401  (load BLAS so that its thread count can be set)

        limit_threads(cfg.schedule.threads_per_rank)
    ctx = StageContext(cfg, grains, campaign_file)
    ctx.checkpoint = lambda res, stage: conn.send(("checkpoint", stage, res))
    comm = SerialComm()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        res = TaskResult()
        error = ""
        fits0 = ctx.n_fits
        try:
            stage_fn(task, ctx, comm, res)
        except Exception as exc:  # recorded by the rank, the child goes on
            error = f"{type(exc).__name__}: {exc}"
            res.stats["traceback"] = traceback.format_exc(limit=4)[-1500:]
        try:
            conn.send(("done", res, error, ctx.n_fits - fits0, time.process_time()))
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            # a stage put something unpicklable in its rows: the task fails, not the child
            conn.send(("done", TaskResult(stats={"stage": res.stats.get("stage", "")}),
                       f"{error + '; ' if error else ''}{type(exc).__name__}: the "
                       f"task's rows could not be sent to the rank ({exc})",
                       ctx.n_fits - fits0, time.process_time()))


def _child_env() -> dict:
    """The rank's environment with this package's directory first on PYTHONPATH."""
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    return env


class TaskWorker:
    """A rank's child process that runs its tasks; restarted after a crash.

    Parameters
    ----------
    cfg, grains, campaign_file : the campaign, its grains and its file (beside which the
        crush outputs and the fit cache are kept), given to the child's StageContext
    stage_fn : ``f(task, ctx, comm, res)``, a module-level function (it is pickled by
               name into the child)

    ``run(task)`` returns ``(res, error, fits)``: the task's TaskResult (what it had
    sent by its last checkpoint when its process died), its error text ('' if ok) and
    the SH fits it computed. ``crashes`` counts the children that died, ``started``
    the children started, ``live_cpu_s`` is the CPU time [s] of the running child as of
    its last task (a reaped child's CPU time is in ``RUSAGE_CHILDREN`` of the rank).
    """

    def __init__(self, cfg, grains, stage_fn, campaign_file=None):
        from ..errors import ConfigError

        try:
            pickle.dumps(stage_fn)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise ConfigError(
                f"{cfg.name}: the stage function {stage_fn!r} cannot be sent to a task "
                f"process ({exc}); define it at module level or set "
                "schedule.isolation = \"none\"") from None
        self.cfg, self.grains, self.stage_fn = cfg, grains, stage_fn
        self.campaign_file = campaign_file
        self.proc: subprocess.Popen | None = None
        self.conn = None
        self.crashes = 0
        self.started = 0
        self.live_cpu_s = 0.0

    def _start(self) -> None:
        from multiprocessing.connection import Connection

        mine, theirs = socket.socketpair()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hpcfdem.campaign.worker", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=_child_env(),
            close_fds=True)
        theirs.close()                     # only the child holds its end: EOF when it dies
        self.conn = Connection(mine.detach())
        self.conn.send((self.cfg, self.grains, self.stage_fn, self.campaign_file,
                        os.getpid()))
        self.started += 1

    def run(self, task):
        """Run ``task`` in the child (started on first use or after a crash).

        With ``cfg.schedule.task_timeout_s`` > 0 a task still running after that many
        seconds has its child killed (SIGKILL) and is recorded as timed out: a native
        library caught in an endless loop costs that task only.
        """
        from .store import TaskResult

        res, stage = TaskResult(), "shape"
        limit = self.cfg.schedule.task_timeout_s
        deadline = time.monotonic() + limit if limit > 0 else None
        timed_out = False
        try:
            if self.proc is None:
                self._start()
            self.conn.send(task)
            while True:
                if deadline is not None and not self.conn.poll(
                        max(0.0, deadline - time.monotonic())):
                    timed_out = True
                    self.proc.kill()
                    break
                msg = self.conn.recv()
                if msg[0] == "checkpoint":
                    stage, res = msg[1], msg[2]
                    continue
                self.live_cpu_s = msg[4]
                return msg[1], msg[2], msg[3]
        except (EOFError, OSError):
            pass
        # the child died (or was killed) mid-task: reap it, record how, start afresh
        code = self._drop()
        self.crashes += 1
        res.stats["crash"] = {"returncode": code, "signal": _signal_name(code),
                              "stage": stage, "timed_out": timed_out}
        if timed_out:
            text = (f"task still running after schedule.task_timeout_s = {limit:g} s in "
                    f"the {stage} stage, its process killed; the rank started a new one")
        else:
            text = crash_message(code, stage)
        return res, f"{WorkerCrashError.__name__}: {text}", 0

    def _drop(self) -> int | None:
        """Close the socket, reap the child (killed if still alive); its return code."""
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
        code = None
        if self.proc is not None:
            try:
                code = self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                code = self.proc.wait()
        self.proc = self.conn = None
        self.live_cpu_s = 0.0              # reaped: its CPU time is in RUSAGE_CHILDREN now
        return code

    def close(self) -> None:
        """Stop the child (between tasks: it finishes nothing)."""
        if self.proc is None:
            return
        try:
            self.conn.send(None)
        except OSError:
            pass
        self._drop()


if __name__ == "__main__":
    sys.modules["mpi4py.MPI"] = None      # the child must never initialise MPI
    _child_main(int(sys.argv[1]))

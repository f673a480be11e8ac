"""What every benchmark JSON carries about the machine and the code.

Public functions
----------------
machine_info() -> dict    cores, memory, CPU model, python, git hash
peak_rss_mb() -> float    peak resident set size of this process, MB (since the last reset)
rss_mb() -> float         resident set size now, MB
reset_peak_rss() -> bool  restart the peak from the current size (Linux clear_refs)
mpiexec(ranks) -> (argv prefix, env)   how a benchmark launches ranks of itself
"""

from __future__ import annotations

import os
import platform
import resource
import shutil

from ..provenance import git_hash


def mpiexec(ranks: int) -> tuple[list[str], dict]:
    """``mpiexec -n ranks --oversubscribe`` and its environment: Open MPI allowed as root,
    one BLAS/numba thread per rank (ranks = cores) unless the caller's environment says
    otherwise."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        env.setdefault(k, "1")
    return [shutil.which("mpiexec") or "mpiexec", "-n", str(ranks), "--oversubscribe"], env


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MB (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rss_mb() -> float:
    """Resident set size of this process now in MB (VmRSS; the peak where /proc lacks it)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return peak_rss_mb()


def reset_peak_rss() -> bool:
    """Restart this process's peak RSS (VmHWM, and ru_maxrss with it) from its current
    size, so that a later :func:`peak_rss_mb` measures only what came after (a warm-up's
    transient, e.g. numba compiling, then no longer hides the figure). False where the
    kernel does not allow it (not Linux, or /proc/self/clear_refs not writable)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def machine_info() -> dict:
    """Cores, memory, CPU model and code version, for benchmark JSON."""
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem_gb = None
    try:
        mem_gb = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError):
        pass
    return {
        "cores": os.cpu_count(),
        "memory_gib": mem_gb,
        "cpu": cpu,
        "python": platform.python_version(),
        "git_hash": git_hash(),
    }

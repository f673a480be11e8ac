"""SIGKILL a 2-rank campaign mid-run (the whole job, or one rank), resume, and compare
with an uninterrupted run: nothing lost, nothing duplicated, the same rows."""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hpcfdem.campaign.compare import compare_campaigns

ROOT = Path(__file__).resolve().parents[2]
JOB = """name = "kill"
stage = "synthetic"
grains = [{dataset = "ellipsoids", count = 6}]
[shape]
levels = [80, 320, 1280]
[store]
curve_points = 41
raw_points = 400
[synthetic]
delay_s = 0.15
broken = ["ell-004"]
[schedule]
progress_every_s = 0.0
"""
N_TASKS = 6 * 2 * 3


def _env():
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", PYTHONUNBUFFERED="1")
    return env


def _cmd(job: Path, out: Path, *extra: str) -> list[str]:
    return [shutil.which("mpiexec"), "-n", "2", "--oversubscribe", sys.executable, "-m",
            "mpi4py", "-m", "hpcfdem.cli", "campaign", str(job), "--out", str(out), *extra]


def _children(pid: int) -> list[int]:
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(d.name))
    return kids


def _kill_mid_run(job: Path, out: Path, how: str, after: int) -> None:
    proc = subprocess.Popen(_cmd(job, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=_env(), cwd=ROOT, start_new_session=True)
    seen = []
    try:
        for line in proc.stderr:
            seen.append(line)
            m = re.search(r"(\d+)/\d+ done", line)
            if m and int(m.group(1)) >= after:
                break
        else:
            pytest.fail("campaign ended before the kill point:\n" + "".join(seen))
        ranks = _children(proc.pid)
        assert len(ranks) >= 2, "no rank processes found under mpiexec"
        if how == "job":                        # mpiexec and every rank at once
            for pid in [proc.pid, *ranks]:
                os.kill(pid, signal.SIGKILL)
        else:                                   # one rank; mpiexec ends the others
            os.kill(max(ranks), signal.SIGKILL)
        proc.wait(timeout=60)
        deadline = time.monotonic() + 60
        while any(Path(f"/proc/{p}").exists() for p in ranks):
            assert time.monotonic() < deadline, "ranks still alive after the kill"
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same campaign, uninterrupted, on one rank (no delay: same rows)."""
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.store import read_campaign
    from hpcfdem.campaign.tasks import load_campaign

    d = tmp_path_factory.mktemp("ref")
    job = d / "job.toml"
    job.write_text(JOB)
    cfg = load_campaign(job, ["synthetic.delay_s=0.0"])
    run_campaign(cfg, d / "ref.h5", MPI.COMM_SELF, progress=None)
    return read_campaign(d / "ref.h5")


@pytest.mark.skipif(shutil.which("mpiexec") is None, reason="mpiexec not installed")
@pytest.mark.parametrize("how", ["job", "one_rank"])
def test_kill_and_resume_equals_uninterrupted(tmp_path, reference, how):
    import h5py

    from hpcfdem.campaign.store import read_campaign

    job = tmp_path / "job.toml"
    job.write_text(JOB)
    out = tmp_path / "c.h5"
    _kill_mid_run(job, out, how, after=8)
    with h5py.File(out, "r") as f:              # the killed file opens and is consistent
        done = f["meta/done"][...].astype(bool)
        started = f["meta/t_start_unix"][...]
        assert 8 <= done.sum() < N_TASKS
        assert (f["meta/status"][...][done] > 0).all()
        assert np.isfinite(f["meta/wall_s"][...][done]).all()
    t0 = time.monotonic()
    r = subprocess.run(_cmd(job, out, "--resume"), capture_output=True, text=True,
                       env=_env(), cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert time.monotonic() - t0 < 120
    d = read_campaign(out)
    assert d["meta/done"].all()
    assert sorted(d["meta/task_index"]) == list(range(N_TASKS))
    # the tasks finished before the kill were not run again (same start time, attempt 1);
    # a task killed while writing its rows may count that try (attempt 2)
    np.testing.assert_array_equal(d["meta/t_start_unix"][done], started[done])
    assert (d["meta/attempt"][done] == 1).all() and (d["meta/attempt"] <= 2).all()
    runs = d["attrs"]["runs"]
    # the killed run is on record from its start, with the code that ran its tasks
    assert [r["status"] for r in runs] == ["started", "finished"]
    assert runs[0]["git_hash"] == runs[1]["git_hash"] and not runs[0]["resumed"]
    assert runs[1]["resumed"] and runs[1]["skipped"] == done.sum()
    assert runs[1]["ran_now"] == N_TASKS - done.sum()
    # every dataset but timings and placement (attempt is checked above)
    assert [(k, why) for k, ok, why in compare_campaigns(reference, d) if not ok] == []

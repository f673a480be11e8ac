"""Scheduling (largest first, fit affinity, static split), failures, resume, progress."""

import io

import numpy as np
import pytest

from hpcfdem.campaign.driver import Coordinator, run_campaign, static_assignment
from hpcfdem.campaign.stages import hertz_force, run_task, synthetic_ellipsoid
from hpcfdem.campaign.store import CRUSH_COLUMNS, STATUS_FAILED, STATUS_OK, read_campaign
from hpcfdem.campaign.tasks import build_tasks, campaign_from_dict, shape_key
from hpcfdem.errors import ConfigError


@pytest.fixture
def comm():
    from mpi4py import MPI

    return MPI.COMM_SELF


def _cfg(**kw):
    base = {"name": "t", "stage": "synthetic",
            "grains": [{"dataset": "ellipsoids", "count": 4}],
            "shape": {"levels": [80, 320, 1280]},
            "store": {"curve_points": 21, "raw_points": 500},
            "synthetic": {"broken": ["ell-002"]}, "schedule": {"progress_every_s": 0.0}}
    base.update(kw)
    return campaign_from_dict(base)


GRAINS = [("ellipsoids", f"ell-{i:03d}") for i in range(4)]


def test_coordinator_hands_out_largest_first_with_fit_affinity():
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    c = Coordinator(tasks, [0, 1], "dynamic", total=len(tasks), already=0)
    first = [c.next_for(0), c.next_for(1)]
    assert all(t.level == 1280 for t in first)
    assert shape_key(first[0]) != shape_key(first[1])
    # once every 1280 task is out, a worker gets a smaller level of a fit it holds
    got = {0: [first[0]], 1: [first[1]]}
    while True:
        t0, t1 = c.next_for(0), c.next_for(1)
        for w, t in ((0, t0), (1, t1)):
            if t is not None:
                got[w].append(t)
        if t0 is None and t1 is None:
            break
    assert sorted(t.index for w in got for t in got[w]) == list(range(len(tasks)))
    for w in got:
        costs = [t.cost for t in got[w]]
        assert costs[0] == max(costs)
    keys0 = {shape_key(t) for t in got[0]}
    keys1 = {shape_key(t) for t in got[1]}
    assert not keys0 & keys1                 # no fit is needed on both ranks


def test_coarse_first_hands_out_level_by_level():
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    c = Coordinator(tasks, [0, 1], "dynamic", total=len(tasks), already=0,
                    order="coarse_first")
    got = []
    while (t := c.next_for(len(got) % 2)) is not None:
        got.append(t)
    assert sorted(t.index for t in got) == list(range(len(tasks)))
    assert [t.level for t in got] == sorted(t.level for t in got)
    for split in static_assignment(tasks, 2, "coarse_first"):
        assert [t.level for t in split] == sorted(t.level for t in split)


def test_static_assignment_balances_whole_keys():
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    split = static_assignment(tasks, 3)
    assert sorted(t.index for s in split for t in s) == list(range(len(tasks)))
    owners = {}
    for i, s in enumerate(split):
        for t in s:
            assert owners.setdefault(shape_key(t), i) == i
    loads = [sum(t.cost for t in s) for s in split]
    key_cost = sum(t.cost for t in tasks if shape_key(t) == shape_key(tasks[0]))
    assert max(loads) - min(loads) <= key_cost + 1e-12


def test_progress_line_counts_and_eta():
    cfg = _cfg()
    tasks = build_tasks(cfg, GRAINS)
    out = io.StringIO()
    c = Coordinator(tasks, [0], "dynamic", total=len(tasks) + 2, already=2,
                    failed_before=1, stream=out, every_s=0.0, label="demo")
    t = c.next_for(0)
    c.report(0, t.index, False, t.cost)
    line = out.getvalue().strip()
    assert line.startswith(f"demo: 3/{len(tasks) + 2} done, 2 failed, 0 running, elapsed ")
    assert "ETA 0:" in line


def test_campaign_runs_every_task_once_and_records_failures(tmp_path, comm):
    cfg = _cfg()
    s = run_campaign(cfg, tmp_path / "c.h5", comm, progress=None)
    n = 4 * 2 * 3
    assert (s["tasks"], s["done"], s["ran_now"], s["failed"]) == (n, n, n, 6)
    d = read_campaign(tmp_path / "c.h5")
    assert d["meta/done"].all()
    assert sorted(d["meta/task_index"]) == list(range(n))
    bad = d["meta/grain"] == "ell-002"
    assert (d["meta/status"][bad] == STATUS_FAILED).all()
    assert (d["meta/status"][~bad] == STATUS_OK).all()
    assert all("non-finite vertex" in e for e in d["meta/error"][bad])
    # known answers of the synthetic stage: the exact ellipsoid volume at the finest
    # level, and the Hertz force of the equivalent sphere at the end of the travel
    axes, _ = synthetic_ellipsoid(1)
    row = int(np.flatnonzero((d["meta/grain"] == "ell-001") & (d["meta/level"] == 1280))[0])
    vol = d["shapes/indices"][row, 0]
    assert vol == pytest.approx(4 / 3 * np.pi * np.prod(axes), rel=0.01)
    deq = d["shapes/indices"][row, 2]
    peak = d["crush/summary"][row, CRUSH_COLUMNS.index("peak_force_N")]
    assert peak == pytest.approx(float(hertz_force(np.array(6e-5), deq / 2)), rel=1e-12)
    assert d["crush/force"][row, -1] == pytest.approx(peak, rel=1e-12)
    assert (d["meta/wall_s"][d["meta/done"] == 1] >= 0).all()
    assert d["attrs"]["runs"][0]["ran_now"] == n


def test_resume_skips_finished_and_retries_failed_on_request(tmp_path, comm):
    cfg = _cfg()
    run_campaign(cfg, tmp_path / "c.h5", comm, progress=None)
    before = read_campaign(tmp_path / "c.h5")
    s = run_campaign(cfg, tmp_path / "c.h5", comm, resume=True, progress=None)
    assert s["resumed"] and s["ran_now"] == 0 and s["skipped"] == s["tasks"]
    s = run_campaign(cfg, tmp_path / "c.h5", comm, resume=True, retry_failed=True,
                     progress=None)
    assert s["ran_now"] == 6 and s["failed"] == 6
    after = read_campaign(tmp_path / "c.h5")
    bad = after["meta/grain"] == "ell-002"
    assert (after["meta/attempt"][bad] == 2).all() and (after["meta/attempt"][~bad] == 1).all()
    np.testing.assert_array_equal(after["crush/force"], before["crush/force"])
    assert len(after["attrs"]["runs"]) == 3


def test_resume_of_a_missing_file_starts_it(tmp_path, comm):
    s = run_campaign(_cfg(), tmp_path / "new.h5", comm, resume=True, progress=None)
    assert not s["resumed"] and s["done"] == s["tasks"]


def test_a_stage_exception_is_recorded_with_partial_rows(tmp_path, comm):
    def flaky(task, ctx, c, res):
        run_task(task, ctx, c, res)
        if task.level == 320 and task.variant == "cartesian":
            raise RuntimeError("unstable run (energy alarm)")
        return res

    with pytest.raises(ConfigError, match="cannot be sent to a task process"):
        run_campaign(_cfg(synthetic={}), tmp_path / "p.h5", comm, stage_fn=flaky,
                     progress=None)
    cfg = _cfg(synthetic={}, schedule={"isolation": "none"})   # a local function: in the rank
    s = run_campaign(cfg, tmp_path / "c.h5", comm, stage_fn=flaky, progress=None)
    assert s["failed"] == 4
    d = read_campaign(tmp_path / "c.h5")
    sel = (d["meta/level"] == 320) & (d["meta/variant"] == "cartesian")
    assert (d["meta/error"][sel] == "RuntimeError: unstable run (energy alarm)").all()
    assert np.isfinite(d["shapes/indices"][sel, 0]).all()    # the rows it got are kept


def test_static_policy_gives_the_same_rows(tmp_path, comm):
    a = run_campaign(_cfg(), tmp_path / "a.h5", comm, progress=None)
    b = run_campaign(_cfg(schedule={"policy": "static"}), tmp_path / "b.h5", comm,
                     progress=None)
    assert a["done"] == b["done"]
    da, db = read_campaign(tmp_path / "a.h5"), read_campaign(tmp_path / "b.h5")
    np.testing.assert_array_equal(da["crush/force"], db["crush/force"])
    np.testing.assert_array_equal(da["meta/status"], db["meta/status"])


def test_limit_threads_sets_the_loaded_openblas():
    import numpy  # noqa: F401

    from hpcfdem.campaign.driver import limit_threads

    with open("/proc/self/maps") as fh:
        if "openblas" not in fh.read().lower():
            pytest.skip("this numpy is not linked to OpenBLAS")
    done = limit_threads(1)
    assert any("openblas" in k and v == 1 for k, v in done.items()), done

"""A task that kills its process (segfault, OOM kill, endless loop) fails alone; a failed
or aborted task keeps what it computed, and the report's reader sees it."""

import json

import numpy as np
import pytest

from hpcfdem.campaign.compare import compare_campaigns
from hpcfdem.campaign.store import STATUS_FAILED, STATUS_OK, read_campaign
from hpcfdem.campaign.tasks import campaign_from_dict


@pytest.fixture
def comm():
    from mpi4py import MPI

    return MPI.COMM_SELF


def _cfg(synthetic=None, schedule=None):
    return campaign_from_dict({
        "name": "iso", "stage": "synthetic",
        "grains": [{"dataset": "ellipsoids", "count": 3}],
        "shape": {"levels": [80, 320]},
        "store": {"curve_points": 21, "raw_points": 500},
        "synthetic": synthetic or {}, "schedule": schedule or {}})


def _rows(d, grain):
    return d["meta/grain"] == grain


@pytest.mark.parametrize("sig, number", [("SIGSEGV", 11), ("SIGKILL", 9)])
def test_a_task_that_kills_its_process_is_recorded_and_the_others_finish(
        tmp_path, comm, sig, number):
    from hpcfdem.campaign.driver import run_campaign

    cfg = _cfg({"crash": ["ell-001"], "crash_signal": sig})
    s = run_campaign(cfg, tmp_path / "c.h5", comm, progress=None)
    d = read_campaign(tmp_path / "c.h5")
    bad = _rows(d, "ell-001")
    assert d["meta/done"].all() and s["done"] == 12
    assert s["failed"] == 4 and s["task_crashes"] == 4 and s["task_processes"] == 5
    assert (d["meta/status"][bad] == STATUS_FAILED).all()
    assert (d["meta/status"][~bad] == STATUS_OK).all()
    for e in d["meta/error"][bad]:
        assert e.startswith(f"WorkerCrashError: task process killed by signal {number} "
                            f"({sig})") and "in the crush stage" in e
    for text in d["shapes/stats_json"][bad]:
        assert json.loads(text)["crash"] == {"returncode": -number, "signal": sig,
                                             "stage": "crush", "timed_out": False}
    # the shape rows sent before the crash are kept; the crush rows never came
    assert np.isfinite(d["shapes/indices"][bad, 0]).all()
    assert (d["crush/raw_len"][bad] == 0).all()
    # the tasks of the other grains hold the rows of a campaign without the crash
    ref = tmp_path / "ref.h5"
    run_campaign(_cfg(), ref, comm, progress=None)
    r = read_campaign(ref)
    for name in ("crush/force", "crush/summary", "shapes/indices", "meshes/vertices"):
        np.testing.assert_array_equal(d[name][~bad], r[name][~bad], err_msg=name)


def test_a_task_past_its_time_limit_is_killed_and_the_rest_go_on(tmp_path, comm):
    from hpcfdem.campaign.driver import run_campaign

    cfg = campaign_from_dict({
        "name": "slow", "stage": "synthetic",
        "grains": [{"dataset": "ellipsoids", "count": 1}], "shape": {"levels": [80, 320]},
        "store": {"curve_points": 21, "raw_points": 500},
        "synthetic": {"delay_s": 30.0}, "schedule": {"task_timeout_s": 3.0}})
    s = run_campaign(cfg, tmp_path / "c.h5", comm, progress=None)
    d = read_campaign(tmp_path / "c.h5")
    assert s["done"] == 4 and s["failed"] == 4
    assert all(e.startswith("WorkerCrashError: task still running after "
                            "schedule.task_timeout_s = 3 s") for e in d["meta/error"])
    assert all(json.loads(t)["crash"]["signal"] == "SIGKILL" for t in d["shapes/stats_json"])
    # killed by the timeout, not left to sleep out their 30 s
    assert all(json.loads(t)["crash"]["timed_out"] for t in d["shapes/stats_json"])


def test_process_and_in_rank_isolation_store_the_same_rows(tmp_path, comm):
    from hpcfdem.campaign.driver import run_campaign

    syn = {"broken": ["ell-002"], "abort": ["ell-000"]}
    run_campaign(_cfg(syn), tmp_path / "p.h5", comm, progress=None)
    run_campaign(_cfg(syn, {"isolation": "none"}), tmp_path / "n.h5", comm, progress=None)
    diff = [(k, why) for k, ok, why in compare_campaigns(read_campaign(tmp_path / "p.h5"),
                                                         read_campaign(tmp_path / "n.h5"))
            if not ok]
    assert diff == []


def test_an_aborted_crush_keeps_its_partial_curve_and_reason(tmp_path, comm):
    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.report.campaign import load

    run_campaign(_cfg({"abort": ["ell-000"]}), tmp_path / "c.h5", comm, progress=None)
    d = load(tmp_path / "c.h5")                   # the report's reader
    bad = _rows(d, "ell-000")
    assert (d["meta/status"][bad] == STATUS_FAILED).all() and not d["ok"][bad].any()
    for r in np.flatnonzero(bad):
        assert d["meta/error"][r].startswith("SimulationError: crush aborted: synthetic alarm")
        crush = json.loads(d["shapes/stats_json"][r])["crush"]
        assert crush["status"] == "aborted" and crush["reason"].startswith("synthetic alarm")
        assert d["crush/raw_len"][r] == 1000          # half of the 2000-point travel
        f = d["crush/force"][r]
        grid = d["crush/disp_grid"]
        reached = grid <= d["crush/raw_disp"][r, : d["crush/raw_len"][r]].max()
        assert np.isfinite(f[reached]).all() and np.isnan(f[~reached]).all()
        assert np.isfinite(d["crush/summary"][r]).sum() >= 5   # peak, size, strength, ...


def test_an_unpicklable_stage_function_is_one_clear_error(tmp_path, comm):
    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.errors import ConfigError

    with pytest.raises(ConfigError, match='isolation = "none"'):
        run_campaign(_cfg(), tmp_path / "c.h5", comm, stage_fn=lambda *a: None,
                     progress=None)
    assert not (tmp_path / "c.h5").exists()


def test_stats_text_is_valid_json_within_its_row():
    from hpcfdem.campaign.store import stats_text

    st = {"traceback": "x" * 5000, "defects": ["y" * 3000], "valid": False, "reason": "z" * 900}
    text = stats_text(st, 4096)
    back = json.loads(text)
    assert len(text) <= 4096 and back["valid"] is False
    assert back["traceback"].endswith("x" * 100) and len(back["traceback"]) <= 600


def test_a_real_crush_stopped_by_its_alarm_keeps_its_rows_in_the_file(tmp_path, comm):
    """The FDEM crush (in the task process) stopped by an energy tolerance it cannot
    meet: its partial curve, summary, shape and mesh rows and the reason are stored."""
    from hpcfdem.campaign.driver import run_campaign

    cfg = campaign_from_dict({
        "name": "alarm", "stage": "full", "grains": [{"dataset": "ellipsoids", "count": 1}],
        "shape": {"levels": [80], "nmax": 6, "variants": ["spherical"]},
        "crush": {"max_displacement_m": 2e-6,          # 1000 steps at 2 nm per step
                  "overrides": ["output.energy_tolerance=1e-9",
                                "output.energy_floor_fraction=1e-12"]},
        "store": {"curve_points": 21, "raw_points": 1000}})
    s = run_campaign(cfg, tmp_path / "c.h5", comm, progress=None)
    d = read_campaign(tmp_path / "c.h5")
    assert s["failed"] == 1 and d["meta/status"][0] == STATUS_FAILED
    assert d["meta/error"][0].startswith("SimulationError: crush aborted: step ")
    crush = json.loads(d["shapes/stats_json"][0])["crush"]
    assert crush["status"] == "aborted" and "energy_tolerance" in crush["reason"]
    assert 1 <= d["crush/raw_len"][0] < 1000
    assert np.isfinite(d["crush/force"][0, 0]) and np.isnan(d["crush/force"][0, -1])
    assert np.isfinite(d["crush/summary"][0]).all()
    assert d["meshes/n_tets"][0] > 0 and np.isfinite(d["shapes/indices"][0]).all()

"""2-rank campaigns: every task once, attributes set, and 2 ranks equal 1 rank."""

import numpy as np
import pytest

pytestmark = pytest.mark.mpi



def _cfg(**kw):
    from hpcfdem.campaign.tasks import campaign_from_dict

    base = {"name": "mpi", "stage": "synthetic",
            "grains": [{"dataset": "ellipsoids", "count": 5}],
            "shape": {"levels": [80, 320, 1280]},
            "store": {"curve_points": 33, "raw_points": 300},
            "synthetic": {"broken": ["ell-003"]}}
    base.update(kw)
    return campaign_from_dict(base)


def _same_results(a: dict, b: dict) -> None:
    """Every dataset equal but timings and placement (hpcfdem.campaign.compare)."""
    from hpcfdem.campaign.compare import compare_campaigns

    assert [(k, why) for k, ok, why in compare_campaigns(a, b) if not ok] == []


def _run_pair(comm, shared_tmp, cfg, name):
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.store import read_campaign

    two = run_campaign(cfg, shared_tmp / f"{name}2.h5", comm, progress=None)
    one = None
    if comm.Get_rank() == 0:
        one = run_campaign(cfg, shared_tmp / f"{name}1.h5", MPI.COMM_SELF, progress=None)
    comm.Barrier()
    d2 = read_campaign(shared_tmp / f"{name}2.h5")
    d1 = read_campaign(shared_tmp / f"{name}1.h5")
    return two, one, d1, d2


@pytest.mark.parametrize("policy", ["dynamic", "static"])
def test_two_ranks_every_task_once_and_equal_one_rank(comm, shared_tmp, policy):
    cfg = _cfg(schedule={"policy": policy})
    two, one, d1, d2 = _run_pair(comm, shared_tmp, cfg, policy)
    n = 5 * 2 * 3
    assert two["ranks"] == 2 and two["done"] == n and two["failed"] == 6
    assert sorted(d2["meta/task_index"]) == list(range(n))
    assert d2["meta/done"].all() and (d2["meta/attempt"] == 1).all()
    assert set(d2["meta/rank"]) == {0, 1}              # both ranks did work
    attrs = d2["attrs"]
    for key in ("git_hash", "hpcfdem_version", "config_json", "task_digest", "created_utc"):
        assert attrs[key]
    assert attrs["config"]["schedule"]["policy"] == policy
    run = attrs["runs"][0]
    assert run["ranks"] == 2 and len(run["busy_s"]) == 2 and run["imbalance"] >= 0
    _same_results(d1, d2)
    if comm.Get_rank() == 0:
        assert one["done"] == n


def test_group_phase_runs_big_tasks_on_a_sub_communicator(comm, shared_tmp):
    cfg = _cfg(schedule={"group_ranks": 2, "group_min_level": 1280})
    two, _, d1, d2 = _run_pair(comm, shared_tmp, cfg, "group")
    big = d2["meta/level"] == 1280
    assert (d2["meta/rank"][big] == 0).all()           # the group leader wrote them
    assert d2["meta/done"].all()
    _same_results(d1, d2)


def test_a_crashing_task_fails_alone_on_two_ranks(comm, shared_tmp):
    """A task that segfaults its process is recorded with the signal on either rank; the
    other tasks finish and the file equals the 1-rank file (crashes included)."""
    import json

    cfg = _cfg(synthetic={"crash": ["ell-001"], "broken": ["ell-003"]})
    two, _, d1, d2 = _run_pair(comm, shared_tmp, cfg, "crash")
    crashed = d2["meta/grain"] == "ell-001"
    assert two["done"] == 30 and two["failed"] == 12 and two["task_crashes"] == 6
    assert all("killed by signal 11 (SIGSEGV)" in e for e in d2["meta/error"][crashed])
    assert all(json.loads(t)["crash"]["signal"] == "SIGSEGV"
               for t in d2["shapes/stats_json"][crashed])
    ok = ~crashed & (d2["meta/grain"] != "ell-003")
    assert (d2["meta/status"][ok] == 1).all()
    _same_results(d1, d2)


@pytest.mark.slow
def test_real_stages_two_ranks_equal_one_rank(comm, shared_tmp):
    """Shape stage + gmsh tets + a short FDEM crush: 2 ranks give the rows of 1 rank."""
    cfg = _cfg(stage="full", grains=[{"dataset": "ellipsoids", "count": 2}],
               shape={"levels": [80], "nmax": 6}, crush={"max_displacement_m": 4e-7},
               synthetic={})
    two, _, d1, d2 = _run_pair(comm, shared_tmp, cfg, "real")
    assert two["failed"] == 0 and two["done"] == 4, d2["meta/error"]
    _same_results(d1, d2)
    assert np.isfinite(d2["crush/force"]).all() and (d2["meshes/n_tets"] > 0).all()


@pytest.mark.slow
def test_group_tasks_crush_domain_decomposed(comm, shared_tmp):
    """Tasks on the 2-rank group crush over both ranks and match the 1-rank rows."""
    from hpcfdem.campaign.store import CRUSH_COLUMNS

    cfg = _cfg(stage="full", grains=[{"dataset": "ellipsoids", "count": 1}],
               shape={"levels": [80, 320], "nmax": 6}, crush={"max_displacement_m": 4e-7},
               synthetic={}, schedule={"group_ranks": 2, "group_min_level": 320})
    two, _, d1, d2 = _run_pair(comm, shared_tmp, cfg, "dd")
    assert two["failed"] == 0, d2["meta/error"]
    big = d2["meta/level"] == 320
    import json

    assert all(json.loads(s)["crush_ranks"] == 2 for s in d2["shapes/stats_json"][big])
    keep = [i for i, c in enumerate(CRUSH_COLUMNS) if c != "wall_s"]
    np.testing.assert_allclose(d2["crush/summary"][:, keep], d1["crush/summary"][:, keep],
                               rtol=1e-9)
    np.testing.assert_allclose(d2["crush/force"], d1["crush/force"], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(d2["meshes/n_tets"], d1["meshes/n_tets"])

"""Results do not depend on scheduling: a campaign of the real shape stage (SH fits,
geodesic surfaces, indices, gmsh tets) interrupted after its first task and resumed
equals the uninterrupted one in every dataset but timings and placement, although the
resumed run fits again what the uninterrupted one took from its fit cache."""

import shutil

import numpy as np
import pytest

from hpcfdem.campaign.compare import compare_campaigns
from hpcfdem.campaign.store import read_campaign

JOB = {"name": "resume", "stage": "shape",
       "grains": [{"dataset": "ellipsoids", "count": 2}],
       "shape": {"levels": [80, 320], "nmax": 6, "refit_degrees": [2, 4]},
       "store": {"curve_points": 11, "raw_points": 100},
       "schedule": {"progress_every_s": 0.0}}


class Interrupt(BaseException):
    """Stands for Ctrl-C or a job's time limit: not an Exception, so not a task failure."""


def test_interrupted_and_resumed_equals_uninterrupted(tmp_path):
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.stages import run_task
    from hpcfdem.campaign.tasks import campaign_from_dict

    cfg = campaign_from_dict(JOB)
    whole = tmp_path / "whole.h5"
    s = run_campaign(cfg, whole, MPI.COMM_SELF, progress=None)
    assert s["done"] == 8 and s["failed"] == 0 and s["fits_computed"] == 4

    calls = []

    def first_task_only(task, ctx, comm, res):
        calls.append(task.index)
        if len(calls) > 1:
            raise Interrupt
        return run_task(task, ctx, comm, res)

    part = tmp_path / "part.h5"
    with pytest.raises(Interrupt):
        run_campaign(campaign_from_dict({**JOB, "schedule": {"isolation": "none"}}), part,
                     MPI.COMM_SELF, stage_fn=first_task_only, progress=None)
    assert read_campaign(part)["meta/done"].sum() == 1
    shutil.rmtree(tmp_path / "part_fits")   # the resumed run fits again, not from disk
    s = run_campaign(cfg, part, MPI.COMM_SELF, resume=True, progress=None)
    assert s["resumed"] and s["ran_now"] == 7 and s["failed"] == 0

    a, b = read_campaign(whole), read_campaign(part)
    # the two runs were scheduled differently: a fit reused in one was fitted in the other
    assert (a["meta/fit_reused"] != b["meta/fit_reused"]).any()
    assert np.isfinite(a["shapes/nmax_rms_dist"][:, [2, 4, 6]]).all()
    assert np.isfinite(a["shapes/nmax_indices"][:, [2, 4, 6]]).all()
    report = compare_campaigns(a, b)
    assert len(report) > 30
    assert [(k, why) for k, ok, why in report if not ok] == []


def test_fits_on_disk_are_reused_and_give_the_same_rows(tmp_path):
    """A campaign run again beside its fit cache (``<stem>_fits/``) fits nothing and
    stores the same rows; a changed refit list is fitted anew."""
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.tasks import campaign_from_dict

    cfg = campaign_from_dict(JOB)
    first = run_campaign(cfg, tmp_path / "c.h5", MPI.COMM_SELF, progress=None)
    assert first["fits_computed"] == 4 and len(list((tmp_path / "c_fits").iterdir())) == 4
    a = read_campaign(tmp_path / "c.h5")
    (tmp_path / "c.h5").unlink()
    again = run_campaign(cfg, tmp_path / "c.h5", MPI.COMM_SELF, progress=None)
    assert again["fits_computed"] == 0 and again["failed"] == 0
    b = read_campaign(tmp_path / "c.h5")
    assert b["meta/fit_reused"].all()
    assert [(k, why) for k, ok, why in compare_campaigns(a, b) if not ok] == []
    other = campaign_from_dict({**JOB, "shape": {**JOB["shape"], "refit_degrees": [3]}})
    (tmp_path / "c.h5").unlink()
    assert run_campaign(other, tmp_path / "c.h5", MPI.COMM_SELF,
                        progress=None)["fits_computed"] == 4

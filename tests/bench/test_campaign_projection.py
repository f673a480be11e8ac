"""The campaign benchmark's projection arithmetic: largest-first makespan and the
fragment-contact model, on hand-made rows with known answers."""

import json

import numpy as np
import pytest

from hpcfdem.bench.campaign import contact_model, lpt_makespan, project_measured


def test_lpt_makespan():
    assert lpt_makespan([3, 3, 2, 2, 2], 2) == 7        # LPT: {3, 2, 2} and {3, 2}
    assert lpt_makespan([5, 1, 1, 1, 1, 1], 2) == 5
    assert lpt_makespan([1.0] * 8, 4) == 2.0
    assert lpt_makespan([4, 3, 3], 1) == 10


def _rows(levels, s_per_step, contact_on, steps):
    n = len(levels)
    summary = np.full((n, 10), np.nan)
    summary[:, 6] = steps
    return {
        "meta/done": np.ones(n, int), "meta/status": np.ones(n, int),
        "meta/grain": np.array(["g"] * n), "meta/variant": np.array(["cartesian"] * n),
        "meta/level": np.array(levels), "crush/summary": summary,
        "shapes/stats_json": np.array([json.dumps({"crush": {"s_per_step": s,
                                                              "contact_on_step": c}})
                                       for s, c in zip(s_per_step, contact_on, strict=True)]),
    }


def test_contact_model_recovers_the_extra_cost():
    # pre-contact 1e-4 / 4e-4 s/step; with contact on for the last 3/4 of the steps the
    # step costs 1e-4 + 2e-3 (level 80) and 4e-4 + 8e-3 (level 320): extra ∝ level^1
    short = _rows([80, 320], [1e-4, 4e-4], [-1, -1], [300, 300])
    N, nc = 30000, 7500
    mean80 = (1e-4 * nc + (1e-4 + 2e-3) * (N - nc)) / N
    mean320 = (4e-4 * nc + (4e-4 + 8e-3) * (N - nc)) / N
    probe = _rows([80, 320], [mean80, mean320], [nc, nc], [N, N])
    c = contact_model(short, probe)
    assert c["extra_s_per_step"][80] == pytest.approx(2e-3)
    assert c["extra_s_per_step"][320] == pytest.approx(8e-3)
    assert c["exponent"] == pytest.approx(1.0, abs=1e-3)
    assert c["contact_fraction"] == pytest.approx(0.75)


def _measured(walls: dict) -> dict:
    """A read_campaign-like dict: one finished task per (dataset, variant, level, wall)."""
    rows = [(k[0], k[1], k[2], w) for k, ws in walls.items() for w in ws]
    return {"meta/done": np.ones(len(rows), np.uint8),
            "meta/dataset": np.array([r[0] for r in rows]),
            "meta/variant": np.array([r[1] for r in rows]),
            "meta/level": np.array([r[2] for r in rows]),
            "meta/wall_s": np.array([r[3] for r in rows], float)}


def test_projection_from_measured_cells():
    """``bench campaign --measured FILE``: cell by cell, the unmeasured cells named."""
    walls = {("a", "spherical", 80): [1.0, 3.0, 2.0], ("a", "cartesian", 80): [4.0],
             ("a", "spherical", 320): [10.0, 30.0]}
    p = project_measured(_measured(walls), ranks=(1, 2), sets=(("a", 5),), levels=(80, 320))
    assert p["cells"]["a_spherical_80"]["median_task_s"] == 2.0
    assert p["not_measured"] == ["a_cartesian_320"] and not p["complete"]
    assert p["tasks_projected"] == 15 and p["tasks_total"] == 20
    costs = [2.0] * 5 + [20.0] * 5 + [4.0] * 5
    assert p["serial_h"] == pytest.approx(sum(costs) / 3600, abs=1e-3)
    assert p["makespan_2rank_h"] == pytest.approx(lpt_makespan(costs, 2) / 3600, abs=1e-3)
    assert p["largest_task_s"] == 20.0

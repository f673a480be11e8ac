"""``bench crush``: one JSON object with the cost by regime and the answer of the run, and
with ``--converge`` the run at half the speed."""

from __future__ import annotations

import json
from types import SimpleNamespace

from hpcfdem.bench.crush import run_bench


def test_bench_crush_reports_cost_by_regime_and_the_half_speed_run(repo_root, capsys):
    args = SimpleNamespace(mesh=str(repo_root / "data/bench/sphere_320.msh"), speed=20.0,
                           ranks=1, converge=True, max_displacement=1.4e-5,
                           set=["timestep.pair_mass_scaling=0.25"], timeout=600.0)
    assert run_bench(args) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("mesh", "ranks", "speed_m_per_s", "wall_s", "cpu_s", "steps", "dt_s",
              "s_per_step_by_regime", "peak_force_N", "n_fragments", "energy_balance_error",
              "peak_force_half_speed_N", "wall_half_speed_s"):
        assert k in out, k
    assert out["status"] == "ok" and out["ranks"] == 1
    assert out["mass_scaling"]["mass_scaling"] == "pairs"
    # the whole run is split over the regimes, and the grain has failed by 14 µm at 20 m/s
    steps = out["steps_by_regime"]
    assert sum(steps.values()) == out["steps"]
    assert steps["intact"] > 0 and steps["loaded"] + steps["fragmented"] > 0
    assert out["half_speed"]["steps"] > 1.9 * out["steps"]
    assert out["peak_force_N"] > 10.0 and out["peak_force_half_speed_N"] > 10.0
    assert abs(out["peak_change"]) < 1.0

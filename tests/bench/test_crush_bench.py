"""``bench crush``: one JSON object with the cost by regime and the answer of the run, with
``--converge`` the run at half the speed, with ``--seeds`` both over jittered meshes and
the difference with its standard error."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import pytest

from hpcfdem.bench.crush import rate_convergence, run_bench, verdict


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


def test_bench_crush_seeds_sample_the_mesh_and_give_the_difference_with_its_se(
        repo_root, capsys):
    args = SimpleNamespace(mesh=str(repo_root / "data/bench/sphere_320.msh"), speed=20.0,
                           ranks=1, converge=True, max_displacement=1.0e-5, seeds=2,
                           jitter=0.2, jobs=1, set=["timestep.pair_mass_scaling=0.25"],
                           timeout=600.0)
    assert run_bench(args) == 0
    out = json.loads(capsys.readouterr().out)
    runs = out["runs"]
    assert [(r["seed"], r["speed_m_per_s"]) for r in runs] == [
        (1, 20.0), (2, 20.0), (1, 10.0), (2, 10.0)]
    assert all(r["status"] == "ok" for r in runs)
    # each seed is another mesh: another answer
    assert runs[0]["peak_force_N"] != runs[1]["peak_force_N"]
    rc = out["rate_convergence"]
    peaks = [r["peak_force_N"] for r in runs]
    assert rc["peak_mean_N"] == pytest.approx(0.5 * (peaks[0] + peaks[1]))
    assert rc["difference_N"] == pytest.approx(0.5 * (peaks[0] + peaks[1] - peaks[2] - peaks[3]))
    assert rc["difference_se_N"] == pytest.approx(
        0.5 * abs((peaks[0] - peaks[2]) - (peaks[1] - peaks[3])))
    assert rc["verdict"] == verdict(rc["relative_difference"], rc["relative_difference_se"])
    st = out["statistics"]["20.0"]["peak_force_N"]
    assert st["n"] == 2 and st["se"] == pytest.approx(0.5 * abs(peaks[0] - peaks[1]))


def test_verdict_needs_the_difference_resolved_inside_or_outside_the_bar():
    assert verdict(0.01, 0.005) == "rate-converged at 3 %"
    assert verdict(-0.01, 0.005) == "rate-converged at 3 %"
    assert verdict(0.05, 0.005) == "not rate-converged at 3 %"
    assert verdict(0.02, 0.01).startswith("unresolved")  # 2 % ± 2 % straddles 3 %
    assert verdict(0.045, 0.01).startswith("unresolved")
    assert verdict(0.001, None).startswith("unresolved")


def test_rate_convergence_pairs_the_seeds():
    # the same offset on every seed: a resolved difference despite the seeds' spread
    rc = rate_convergence([50.0, 55.0, 60.0], [49.0, 54.0, 59.0])
    assert rc["difference_N"] == pytest.approx(1.0)
    assert rc["difference_se_N"] == pytest.approx(0.0, abs=1e-12)
    assert rc["unpaired_difference_se_N"] == pytest.approx(math.sqrt(2) * 5 / math.sqrt(3))
    assert rc["verdict"] == "rate-converged at 3 %"
    # a difference that swaps sign between seeds is not resolved by 3 of them
    rc = rate_convergence([50.0, 56.0, 47.0], [53.0, 51.0, 50.0])
    assert abs(rc["relative_difference"]) < 0.03
    assert rc["verdict"].startswith("unresolved")
    with pytest.raises(ValueError):
        rate_convergence([1.0, 2.0], [1.0])

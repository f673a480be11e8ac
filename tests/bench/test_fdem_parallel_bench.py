"""bench fdem --ranks: the 1-rank worker also times the serial Stepper, and the JSON
gives the speed-up against it next to the one against the decomposed code on 1 rank."""

from __future__ import annotations

import json

import pytest

from hpcfdem.bench import fdem_parallel


def _args(repo_root, **kw):
    a = fdem_parallel.build_parser().parse_args(
        ["--mesh", str(repo_root / "data/bench/sphere_320.msh"), "--steps", "4", "--warmup",
         "2", "--ranks", "1,2", "--bind", "core", "--timeout", "60", "--json"])
    for k, v in kw.items():
        setattr(a, k, v)
    return a


def test_one_rank_worker_times_the_serial_stepper(repo_root):
    res = fdem_parallel.worker(_args(repo_root))  # one rank: the singleton communicator
    assert res["ranks"] == 1 and res["finite"]
    ser = res["serial_stepper"]
    assert ser["s_per_step"] > 0 and 0 < ser["s_per_step_min"] <= ser["s_per_step_p10"]


def test_speedup_against_the_serial_stepper(repo_root, monkeypatch, capsys):
    one = json.loads(json.dumps(fdem_parallel.worker(_args(repo_root))))
    two = dict(one, ranks=2, s_per_step=one["s_per_step"] / 1.5, serial_stepper=None)
    monkeypatch.setattr(fdem_parallel, "_launch", lambda r, args: one if r == 1 else two)
    assert fdem_parallel.run_ranks(_args(repo_root)) == 0
    out = json.loads(capsys.readouterr().out)
    ser = one["serial_stepper"]["s_per_step"]
    assert out["serial_s_per_step"] == ser
    assert out["speedup"]["2"] == pytest.approx(1.5)
    assert out["speedup_vs_serial_stepper"]["1"] == pytest.approx(ser / one["s_per_step"])
    assert out["speedup_vs_serial_stepper"]["2"] == pytest.approx(1.5 * ser / one["s_per_step"])

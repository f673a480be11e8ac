"""bench kernels runs every before/after pair on one state and reports them in JSON."""

from __future__ import annotations

import argparse
import json

import numpy as np

from hpcfdem.bench.kernels import run_bench


def test_bench_kernels_reports_every_phase(repo_root, capsys):
    args = argparse.Namespace(mesh=str(repo_root / "data/bench/sphere_320.msh"), advance=20,
                              calls=1, rounds=1, json=True)
    assert run_bench(args) == 0
    out = json.loads(capsys.readouterr().out)
    phases = {"tets", "interfaces", "full_law", "hand_over", "integrate", "prefetch_linear",
              "prefetch_full_law", "unsigned_linear", "unsigned_full_law"}
    assert set(out["ms_per_call"]) == phases == set(out["ms_per_call_median"])
    for phase, times in out["ms_per_call"].items():
        assert len(times) == 2, phase
        assert all(np.isfinite(t) and t > 0 for t in times.values()), phase
        median = out["ms_per_call_median"][phase]
        assert all(median[k] >= t for k, t in times.items()), phase  # fastest ≤ median
    assert out["interfaces"] > 0 and out["tets"] > 0

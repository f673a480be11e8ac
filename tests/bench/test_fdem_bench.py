"""The serial ``bench fdem``: its memory baseline holds every kernel the timed steps can
reach (so a cold numba cache does not put the compiler's peak into the per-tet figure),
and its peak restarts after the baseline."""

from __future__ import annotations

import gc
import json
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from hpcfdem.bench.fdem import _compile_full_law, run_bench
from hpcfdem.bench.machine import peak_rss_mb, reset_peak_rss, rss_mb
from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import build_stepper


def test_compile_full_law_runs_the_hand_over_and_the_block_law(repo_root):
    st = build_stepper(load_scene(None, []), repo_root / "data/bench/sphere_320.msh")
    st.step()
    pt = st._pairs
    assert pt.active.size == 0
    _compile_full_law(st)
    # interface 0 went through the hand-over and is now on the full law for good
    assert pt.active.tolist() == [0]
    assert pt.lim[0] < 0.0 and not pt.viol.any()
    assert np.isfinite(st.state.f).all()
    st.step()  # the stepper still steps
    assert np.isfinite(st.state.x).all()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/self/clear_refs")
def test_reset_peak_rss_forgets_a_freed_transient():
    big = np.ones(40 * 2**20 // 8)  # 40 MB, touched
    high = peak_rss_mb()
    del big
    gc.collect()
    if not reset_peak_rss():
        pytest.skip("clear_refs not writable here")
    assert peak_rss_mb() < high - 20.0
    assert abs(peak_rss_mb() - rss_mb()) < 20.0


def test_bench_fdem_json_on_the_320_sphere(repo_root, capsys):
    args = SimpleNamespace(ranks=None, set=[], mesh=str(repo_root / "data/bench/sphere_320.msh"),
                           steps=5, warmup=2, advance=0, repeats=2, akantu=False)
    assert run_bench(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["akantu"] == "skipped (--no-akantu)"  # tests/bench/test_akantu_ref.py runs it
    assert out["tets"] > 0 and out["interfaces"] > 0 and out["steps"] == 5
    assert len(out["s_per_step_repeats"]) == 2
    assert out["s_per_step"] > 0 and out["finite"]
    assert out["peak_rss_mb"] >= out["baseline_rss_mb"] - 1.0
    assert out["triad_bandwidth_gb_per_s"] > 0 and np.isfinite(out["core_latency_ns"])
    assert out["core_fma_gflops"] > 0 and out["tet_kernel_l2_ns_per_tet"] > 0
    assert out["tet_kernel_ns_per_tet_in_step"] > 0
    if sys.platform.startswith("linux"):
        assert out["peak_rss_reset_after_baseline"] is True

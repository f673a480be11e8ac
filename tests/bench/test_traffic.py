"""The traffic model of the step and the triad measurement behind bench fdem's bandwidth
fraction: the model counts what its docstring says, the triad computes a = b + s c."""

from __future__ import annotations

import numpy as np

from hpcfdem.bench.traffic import _chain, _triad, core_latency_ns, step_bytes, triad_bandwidth
from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import build_stepper


def test_step_bytes_counts_every_phase(repo_root):
    st = build_stepper(load_scene(None, []), repo_root / "data/bench/sphere_320.msh")
    s = st.state
    b = step_bytes(s, n_active=10)
    assert b["tets"] == s.n_tets * (4 * 48 + 80 + 4 * 24)
    assert b["interfaces"] == s.n_interfaces * 40 + s.n_nodes * 72 + 10 * 152
    assert b["integrate"] == s.n_nodes * 128
    assert b["total"] == b["tets"] + b["interfaces"] + b["platens"] + b["integrate"]
    # the x, v and f arrays alone are touched at least twice per step (tets, integrate)
    assert b["total"] > 2 * (s.x.nbytes + s.v.nbytes + s.f.nbytes)


def test_triad_computes_and_reports_a_bandwidth():
    a, b, c = np.zeros(1000), np.arange(1000.0), np.full(1000, 2.0)
    _triad(a, b, c, 3.0)
    np.testing.assert_array_equal(a, b + 6.0)
    bw = triad_bandwidth(n=2**16, repeats=2)
    assert np.isfinite(bw) and bw > 0


def test_core_latency_chain_computes_its_fixed_point():
    # x ← x/2 + 1/4 from x = 1: x_n = 1/2 + 2^-(n+1), exact in binary, 1/2 in the limit
    assert _chain(3, 0.5, 0.25) == 0.5 + 2.0**-4
    assert _chain(2000, 0.5, 0.25) == 0.5
    ns = core_latency_ns(n=2**12, repeats=2)
    assert np.isfinite(ns) and ns > 0

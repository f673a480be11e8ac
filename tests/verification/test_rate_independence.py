"""Quasi-static loading: the crush response of sphere_320 (study's parameters) does not
depend on the platen speed once the speed is low enough.

Measured (docs/physics.md, "Loading rate"): the mean platen force averaged over travel
windows (the work per travel, which filters the ringing) at 1.6 and 0.8 m/s agrees within
2 % (0-10, 10-20, 20-40 µm: +1.0, −0.7, 0.0 %), while 2 nm per step (6.5 m/s on this mesh)
is 7-10 % off and damping the deformation velocity (``damping.relative_ratio`` = 0.5)
adds 12-35 % of viscous force at 1.6 m/s. The tolerance asserted is 3 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import crush

WINDOWS = ((0.0, 10e-6), (10e-6, 20e-6), (20e-6, 40e-6))
TOL = 0.03


def _window_means(res):
    d = res.curve["disp_m"]
    fm = 0.5 * (res.curve["force_top_N"] + res.curve["force_bot_N"])
    return np.array([fm[(d >= lo) & (d < hi)].mean() for lo, hi in WINDOWS])


@pytest.mark.slow
def test_crush_response_is_rate_independent_below_the_quasi_static_speed(repo_root):
    out = {}
    for v in (1.6, 0.8):
        sc = load_scene(repo_root / "jobs/sphere_crush.toml",
                        [f"platens.velocity={v}", "platens.max_displacement=4e-5",
                         "output.snapshots=0", "output.record_every=500"])
        res = crush(sc, repo_root / "data/bench/sphere_320.msh")
        e = res.summary["energy_J"]
        assert e["kinetic"] < 0.01 * e["platen_work"]  # quasi-static: little kinetic energy
        assert abs(res.summary["energy_balance_error"]) < 0.01
        out[v] = _window_means(res)
    rel = out[1.6] / out[0.8] - 1.0
    print("window mean force [N] at 1.6 / 0.8 m/s:", out[1.6], out[0.8], "rel:", rel)
    assert np.all(np.abs(rel) < TOL), rel

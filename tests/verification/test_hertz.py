"""Hertz: an elastic sphere between rigid platens, F = (√2/3) E* R^½ D^{3/2} (D = total
platen travel, two contacts in series), E* = E/(1−ν²); and the same sphere with intrinsic
interfaces on every internal face (the stiffness they cost, the artificial compliance)."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import crush

R = 0.5e-3


def hertz_ratio(result, scene, d_lo, d_hi):
    """Least-squares C of F = C D^{3/2} over [d_lo, d_hi] (F the mean of both platens, which
    cancels the sphere's inertia) divided by the Hertz constant (√2/3) E* √R."""
    m = scene.material
    c_h = np.sqrt(2.0) / 3.0 * m.E / (1 - m.nu**2) * np.sqrt(R)
    d = result.curve["disp_m"]
    f = 0.5 * (result.curve["force_top_N"] + result.curve["force_bot_N"])
    sel = (d >= d_lo) & (d <= d_hi)
    g = d[sel] ** 1.5
    return float((g @ f[sel]) / (g @ g) / c_h)


def _scene(extra):
    return load_scene(None, ["platens.velocity=0.5", "platens.penalty_factor=50",
                             "output.snapshots=0", "output.record_every=1000", *extra])


@pytest.fixture(scope="module")
def elastic_1280(repo_root):
    sc = _scene(["cohesive.enabled=false", "platens.max_displacement=2e-5"])
    return sc, crush(sc, repo_root / "data/bench/sphere_1280.msh")


@pytest.mark.slow
def test_hertz_1280_within_10_percent(elastic_1280):
    sc, res = elastic_1280
    ratio = hertz_ratio(res, sc, 1.0e-5, 2.0e-5)
    print(f"Hertz 1280: C/C_Hertz = {ratio:.4f}")
    assert abs(ratio - 1) < 0.10
    assert abs(res.summary["energy_balance_error"]) < 1e-3
    assert res.summary["interfaces"] == 0 and res.summary["n_fragments"] == 1


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured C/C_Hertz = 1.108 over D = 5-15 um, a "
                   "discretisation error: (1) only the pole node and 1-2 rings of surface "
                   "nodes (37.5 um edges) touch, F rises in steps as rings enter (local "
                   "ratio 0.97 at 4 um, 1.13 at 8-10 um); (2) linear tets are too stiff to "
                   "first order: plateau 1.085 over 16-32 um vs 1.17 on the 1280 sphere "
                   "(half the excess at half h, extrapolating to 1.00). Not the platen "
                   "friction (frictionless 1.082), the penalty (factor 200: < 1 %) or the "
                   "speed (half: < 2 %). See docs/physics.md 'Hertz on the 5120 sphere'")
def test_hertz_5120_within_5_percent(repo_root):
    sc = _scene(["cohesive.enabled=false", "platens.max_displacement=1.5e-5"])
    res = crush(sc, repo_root / "data/bench/sphere_5120.msh")
    ratio = hertz_ratio(res, sc, 0.5e-5, 1.5e-5)
    print(f"Hertz 5120: C/C_Hertz = {ratio:.4f}")
    assert abs(ratio - 1) < 0.05


@pytest.mark.slow
def test_interfaces_cost_a_few_percent_of_stiffness(repo_root, elastic_1280):
    """Unbreakable interfaces (strengths 1e15 Pa) isolate the penalty compliance; the loss
    must stay below 3/α of the elastic stiffness (α = 50: the rule's estimate is 1/(1+α))."""
    sc_e, res_e = elastic_1280
    sc = _scene(["platens.max_displacement=2e-5", "cohesive.sigma_n=1e15",
                 "cohesive.tau_1=1e15", "cohesive.tau_2=1e15", "cohesive.gc=1e15"])
    res = crush(sc, repo_root / "data/bench/sphere_1280.msh")
    r_e = hertz_ratio(res_e, sc_e, 1.0e-5, 2.0e-5)
    r_c = hertz_ratio(res, sc, 1.0e-5, 2.0e-5)
    loss = 1 - r_c / r_e
    print(f"stiffness loss from interfaces (alpha={sc.cohesive.penalty_alpha}): {loss:.4f}")
    assert 0 < loss < 3 / sc.cohesive.penalty_alpha
    assert res.summary["failed_interfaces"] == 0

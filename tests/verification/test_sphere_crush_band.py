"""The campaign's crush of the 1 mm quartz sphere (sphere_320, default Mohr–Coulomb law,
2 m/s, ``timestep.pair_mass_scaling = 0.25``, as jobs/paper.toml) stays in the band its
seeded statistic gives.

The band of the peak (mean of both platens) is derived from the stored seeded run
(docs/bench/rate_convergence/sphere_320_2ms_seeds3.json, three jittered meshes of the
grain, ``hpcfdem bench crush --seeds 3``): F̄ ± (3 SE + 4 % F̄). 3 SE bounds the mean of the
path distribution; 4 % is the scatter of one run with its fracture path (docs/physics.md),
and this run is one path: the mesh as read, not one of the three seeds. The other bounds:
at least 2 fragments at 0.06 mm and the largest under ``LARGEST_MAX`` of the grain (0.37–
0.54 over the nine seeded runs at 1, 2 and 4 m/s; a grain that only chips keeps > 0.9), a
drop to under half the peak within 10 µm (brittle; 0.12–0.29 measured at 2 m/s), the
alarm never fired and the worst balance within 1 % (0.14–0.32 % measured).
"""

from __future__ import annotations

import json

import pytest

from hpcfdem.bench.crush import one_run

SEEDED = "docs/bench/rate_convergence/sphere_320_2ms_seeds3.json"
SPEED = 2.0  # m/s, the campaign's
K_SE = 3.0  # standard errors of the seeded mean
PATH_SCATTER = 0.04  # one run's scatter with its fracture path
LARGEST_MAX = 0.65  # volume fraction of the largest fragment


def band(stats: dict) -> tuple[float, float]:
    """[lo, hi] of one run's peak [N] from the seeded mean and SE: F̄ ± (K_SE SE + 4 % F̄)."""
    m, se = stats["mean"], stats["se"]
    half = K_SE * se + PATH_SCATTER * m
    return m - half, m + half


@pytest.mark.slow
def test_the_campaign_sphere_crush_stays_in_its_seeded_band(repo_root):
    seeded = json.loads((repo_root / SEEDED).read_text())
    assert seeded["speed_m_per_s"] == SPEED and seeded["jitter"] > 0
    assert "timestep.pair_mass_scaling=0.25" in seeded["overrides"]
    lo, hi = band(seeded["statistics"][repr(SPEED)]["peak_force_N"])
    r = one_run(str(repo_root / "data/bench/sphere_320.msh"), SPEED,
                ["timestep.pair_mass_scaling=0.25"], None)
    print(f"peak {r['peak_force_N']:.2f} N in [{lo:.2f}, {hi:.2f}]; fragments "
          f"{r['n_fragments']}, largest {r['largest_fragment_fraction']:.3f}; drop(10 µm) "
          f"{r['drop_10um']:.2f}; worst balance {r['energy_balance_worst']:.3%}")
    assert r["status"] == "ok", r["reason"]
    assert lo < r["peak_force_N"] < hi
    assert r["n_fragments"] >= 2 and r["largest_fragment_fraction"] < LARGEST_MAX
    assert r["drop_10um"] < 0.5
    assert r["energy_balance_worst"] < 0.01

"""``hpcfdem report campaign`` on a finished synthetic campaign: figures, summary, and the
error-against-run-time table checked against the file's own numbers."""

import numpy as np
import pytest

from hpcfdem.campaign.driver import run_campaign
from hpcfdem.campaign.tasks import campaign_from_dict


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory):
    from mpi4py import MPI

    cfg = campaign_from_dict({
        "name": "rep", "stage": "synthetic",
        "grains": [{"dataset": "ellipsoids", "count": 5}],
        "shape": {"levels": [80, 320, 1280]},
        "store": {"curve_points": 21, "raw_points": 200},
        "synthetic": {"broken": ["ell-004"]},
    })
    path = tmp_path_factory.mktemp("rep") / "c.h5"
    run_campaign(cfg, path, MPI.COMM_SELF, progress=None)
    return path


def test_error_vs_time_table_matches_the_rows(campaign_file):
    from hpcfdem.report.campaign import error_vs_time_table, load

    d = load(campaign_file)
    rows = {(r["variant"], r["level"]): r for r in error_vs_time_table(d)}
    assert len(rows) == 6
    assert all(r["tasks"] == 4 for r in rows.values())      # ell-004 failed everywhere
    assert rows[("cartesian", 1280)]["peak_error"] == 0.0    # finest against itself
    # by hand: median over grains of |F_80 - F_1280| / F_1280
    f = d["crush:peak_force_N"]
    errs = []
    for g in range(4):
        sel = d["ok"] & (d["meta/grain_index"] == g) & (d["meta/variant"] == "spherical")
        f80 = f[sel & (d["meta/level"] == 80)][0]
        f1280 = f[sel & (d["meta/level"] == 1280)][0]
        errs.append(abs(f80 - f1280) / f1280)
    assert rows[("spherical", 80)]["peak_error"] == pytest.approx(np.median(errs))
    assert rows[("spherical", 80)]["peak_error"] > 0


def test_report_writes_figures_and_summary(campaign_file, tmp_path):
    from hpcfdem.cli import main

    assert main(["report", "campaign", str(campaign_file), "--out", str(tmp_path)]) == 0
    names = {p.name for p in tmp_path.glob("*.png")}
    assert {"curves.png", "fig3_error_vs_nmax.png", "fig4_weibull_indices.png",
            "fig5_mesh_quality.png", "fig7_grain_curves.png", "strength_weibull.png",
            "fragments_vs_level.png", "peak_force_vs_level.png"} <= names
    for p in tmp_path.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    md = (tmp_path / "summary.md").read_text()
    assert "## Error against run time per mesh level" in md
    assert "| spherical | 80 | 4 |" in md and "| cartesian | 1280 | 4 |" in md
    assert md.count("- task ") == 6 and "non-finite vertex" in md
    assert "30 finished, 24 ok, 6 failed, 0 pending" in md

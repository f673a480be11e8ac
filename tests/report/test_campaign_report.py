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


def test_size_axis_campaign_and_its_figure(tmp_path):
    """A size axis: each grain crushed at 0.5, 1 and 2 mm. The synthetic stage's Hertz
    curve over the same nominal strain gives F ∝ d² (a strength F/d² independent of the
    size): the figure sets that against McDowell's means; every other figure keeps
    the 1 mm rows."""
    from mpi4py import MPI

    from hpcfdem.campaign.store import read_campaign
    from hpcfdem.cli import main
    from hpcfdem.report.campaign import load
    from hpcfdem.report.study import size_effect

    cfg = campaign_from_dict({
        "name": "size", "stage": "synthetic",
        "grains": [{"dataset": "ellipsoids", "count": 3}], "shape": {"levels": [80]},
        "crush": {"sizes_m": [0.5e-3, 1.0e-3, 2.0e-3]},
        "store": {"curve_points": 21, "raw_points": 200}})
    path = tmp_path / "s.h5"
    s = run_campaign(cfg, path, MPI.COMM_SELF, progress=None)
    assert s["done"] == 3 * 2 * 3 and s["failed"] == 0
    raw = read_campaign(path)
    assert sorted(set(raw["meta/size_m"])) == [0.5e-3, 1.0e-3, 2.0e-3]
    assert raw["crush/disp_grid"][-1] == pytest.approx(2 * 6e-5)   # the 2 mm travel
    rows = {(r["variant"], r["size_m"]): r for r in size_effect(load(path))}
    for v in ("spherical", "cartesian"):
        f05, f1, f2 = (rows[(v, d)]["mean_peak_N"] for d in (0.5e-3, 1e-3, 2e-3))
        assert f2 / f1 == pytest.approx(4.0, rel=1e-6) and f1 / f05 == pytest.approx(4.0)
        assert rows[(v, 1e-3)]["mcdowell_N"] == 59.0
    d = load(path)
    assert d["ok"].sum() == 6 and d["ok_all_sizes"].sum() == 18
    out = tmp_path / "rep"
    assert main(["report", "campaign", str(path), "--out", str(out)]) == 0
    assert (out / "size_effect.png").stat().st_size > 5000
    assert "## Size effect" in (out / "summary.md").read_text()

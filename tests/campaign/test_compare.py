"""compare_campaigns leaves out timings and placement and nothing else."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from hpcfdem.campaign.compare import compare_campaigns
from hpcfdem.campaign.store import FIT_COLUMNS, read_campaign

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The same small synthetic campaign run twice (different times, same rows)."""
    from mpi4py import MPI

    from hpcfdem.campaign.driver import run_campaign
    from hpcfdem.campaign.tasks import campaign_from_dict

    d = tmp_path_factory.mktemp("cmp")
    cfg = campaign_from_dict({"name": "cmp", "stage": "synthetic",
                              "grains": [{"dataset": "ellipsoids", "count": 2}],
                              "shape": {"levels": [80]},
                              "store": {"curve_points": 11, "raw_points": 100},
                              "synthetic": {"broken": ["ell-001"]},
                              "schedule": {"isolation": "none"}})
    for name in ("a.h5", "b.h5"):
        run_campaign(cfg, d / name, MPI.COMM_SELF, progress=None)
    return d / "a.h5", d / "b.h5"


def _edit(src: Path, dst: Path, name: str, row: int, col: int | None, value) -> Path:
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r+") as f:
        if col is None:
            f[name][row] = value
        else:
            f[name][row, col] = value
    return dst


def test_timings_placement_differ_but_the_files_compare_equal(two_runs):
    a, b = (read_campaign(p) for p in two_runs)
    assert not np.array_equal(a["meta/t_start_unix"], b["meta/t_start_unix"])
    rows = compare_campaigns(a, b)
    assert all(ok for _, ok, _ in rows)
    names = {n for n, _, _ in rows}
    assert {"crush/force", "shapes/nmax_rms_dist", "meta/error", "weibull/strength_n"} <= names
    assert not names & {"meta/rank", "meta/wall_s", "meta/fit_reused", "meta/attempt"}


@pytest.mark.parametrize("name, col, value, equal", [
    ("shapes/fit", FIT_COLUMNS.index("fit_time_s"), 99.0, True),      # a timing column
    ("shapes/fit", FIT_COLUMNS.index("rms_dist"), 0.5, False),        # a result column
    ("meta/wall_s", None, 99.0, True),
    ("crush/force", None, np.full(11, 1.0), False),
    ("shapes/stats_json", None, json.dumps({"stage": "synthetic", "x": 1}), False),
])
def test_one_edit_is_seen_unless_it_is_timing(two_runs, tmp_path, name, col, value, equal):
    a = read_campaign(two_runs[0])
    b = read_campaign(_edit(two_runs[1], tmp_path / "e.h5", name, 0, col, value))
    diff = [n for n, ok, _ in compare_campaigns(a, b) if not ok]
    assert diff == ([] if equal else [name])


def test_the_compare_command_exits_1_on_a_difference(two_runs, tmp_path):
    edited = _edit(two_runs[1], tmp_path / "e.h5", "crush/force", 0, None, np.zeros(11))

    def run(x, y):
        return subprocess.run([sys.executable, "-m", "hpcfdem.cli", "campaign", "compare",
                               str(x), str(y)], capture_output=True, text=True, cwd=ROOT,
                              timeout=120)

    same = run(*two_runs)
    assert same.returncode == 0, same.stderr
    assert json.loads(same.stdout.splitlines()[-1])["differ"] == []
    r = run(two_runs[0], edited)
    assert r.returncode == 1
    assert json.loads(r.stdout.splitlines()[-1])["differ"] == ["crush/force"]
    assert any(line.startswith("crush/force") and "DIFFERS" in line
               for line in r.stdout.splitlines())

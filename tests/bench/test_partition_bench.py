"""bench partition: the active interfaces of a serial crush, and the per-rank shares and
modelled costs each partitioner gives them."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.bench.partition import COSTS, _spans, evaluate, record_active
from hpcfdem.fdem.scene import load_scene


def test_spans_cover_the_run():
    s = _spans([10, 30, 100], 1000)
    assert s.tolist() == [20, 45, 935] and s.sum() == 1000


def test_shares_and_model_on_a_lattice(lattice):
    _, it, cents = lattice(8, 8, 14)
    z = cents[:, 2]
    top = np.flatnonzero((z[it[:, 0]] == z.max()) & (z[it[:, 1]] == z.max()))
    rows = evaluate(cents, it, {100: top}, [2], ("axial", "rcb"), total_steps=200)
    by = {r["method"]: r for r in rows}
    # damage at the moving platen only: each sector has half of it, a bisection across
    # the height gives all of it to one rank
    assert by["axial"]["active_share"][100] == pytest.approx(1.0, abs=0.02)
    assert by["rcb"]["active_share"][100] == 2.0
    assert by["axial"]["busiest_cut"] == by["axial"]["edge_cut"]  # 2 parts: both sides
    # the model, recomputed for the rcb row from its definition
    from hpcfdem.parallel.partition import partition_tets

    part, _ = partition_tets(len(cents), it, 2, centroids=cents, method="rcb")
    a, b = part[it[:, 0]], part[it[:, 1]]
    cost = []
    for p in range(2):
        halo = np.count_nonzero((a != b) & ((a == p) | (b == p)))
        inner = np.count_nonzero((a == p) & (b == p))
        act = 0.5 * (np.count_nonzero(a[top] == p) + np.count_nonzero(b[top] == p))
        cost.append(COSTS["tet"] * np.count_nonzero(part == p) + COSTS["linear"] * inner
                    + COSTS["halo"] * halo + COSTS["active"] * act)
    assert by["rcb"]["model_s"][100] == pytest.approx(max(cost), rel=1e-12)
    assert by["rcb"]["model_crush_s"] == pytest.approx(200 * max(cost), rel=1e-12)
    assert by["axial"]["model_s"][100] < by["rcb"]["model_s"][100]


def test_record_active_grows_irreversibly(repo_root):
    rec = record_active(load_scene(None, []), repo_root / "data/bench/sphere_320.msh",
                        [300, 1200])
    a, b = rec["active"][300], rec["active"][1200]
    assert rec["d_step"] == 2e-9
    assert 0 < a.size < b.size <= len(rec["iface_tets"])
    assert np.all(np.diff(b) > 0)  # ascending, unique
    assert np.isin(a, b).all()  # an interface once active stays active
    assert rec["centroids"].shape == (int(rec["iface_tets"].max()) + 1, 3)

"""The census of invalid SH outputs: one record and the per data set × variant table."""

import numpy as np

from hpcfdem.bench.census import census_record, summarise
from hpcfdem.shapes.geodesic import icosphere
from hpcfdem.shapes.surface import Surface


def test_record_of_an_ellipsoid_is_valid():
    u, f = icosphere(3)
    s = Surface(u * np.array([6e-4, 4e-4, 3e-4]), f, name="ell")
    r = census_record(s, "toy", "spherical", 6, 2)
    assert r["valid"] and r["defects"] == [] and r["self_intersecting_pairs"] == 0
    assert r["hausdorff_dist"] >= r["max_dist"] > 0


def test_summary_counts_invalid_and_defect_names():
    def rec(grain, valid, defects, sane, pairs):
        return {"group": "g", "variant": "spherical", "level": 2, "grain": grain,
                "valid": valid,
                "defects": defects, "sane": sane, "self_intersecting_pairs": pairs,
                "rms_dist": 0.01, "max_dist": 0.02, "hausdorff_dist": 0.5 if pairs else 0.03}

    rows = summarise([
        rec("a", True, [], True, 0),
        rec("b", False, ["self-intersecting: 5 pairs", "non-positive-radius: r <= 0"], True, 5),
        rec("c", False, ["non-positive-radius: r <= 0 at 1"], False, 0),
    ])
    assert len(rows) == 1
    r = rows[0]
    assert (r["surfaces"], r["invalid"], r["invalid_but_sane"]) == (3, 2, 1)
    assert r["defects"] == {"non-positive-radius": 2, "self-intersecting": 1}
    assert r["most_crossings"]["grain"] == "b" and r["hausdorff_dist_max"] == 0.5


def test_record_with_index_errors_and_the_spherical_coverage():
    u, f = icosphere(3)
    s = Surface(u * np.array([6e-4, 4e-4, 3e-4]), f, name="ell")
    r = census_record(s, "toy", "spherical", 8, 3, indices=True)
    assert r["largest_gap_deg"] < 3 and r["multi_hit_fraction"] == 0.0
    for k in ("aspect_ratio", "sphericity", "convexity"):
        assert 0 <= r[f"err_{k}"] < 0.02, k
    assert 0 <= r["err_roundness"] < 0.1
    row = summarise([r])[0]
    assert row["err_roundness_median"] == r["err_roundness"]
    assert row["condition_number_median"] < 1.01


def test_summary_counts_before_and_after_the_repair_per_level():
    def rec(level, before, after, change=None, moved=0):
        r = {"group": "g", "variant": "cartesian", "level": level, "grain": "x",
             "valid": after, "valid_as_evaluated": before, "sane": True,
             "defects": [] if after else ["self-intersecting: 3 pairs"],
             "self_intersecting_pairs": 0 if after else 3, "rms_dist": 0.01,
             "max_dist": 0.02, "hausdorff_dist": 0.03}
        if not before:
            r["repair"] = {"attempted": True, "repaired": after, "moved_vertices": moved,
                           "max_index_change": change}
        return r

    rows = summarise([rec(1, False, True, 0.004, 6), rec(1, False, False, 0.03),
                      rec(1, True, True), rec(2, True, True)])
    assert [(r["level"], r["triangles"]) for r in rows] == [(1, 80), (2, 320)]
    r1, r2 = rows
    assert (r1["invalid_as_evaluated"], r1["invalid"], r1["repaired"]) == (2, 1, 1)
    assert r1["repairs_attempted"] == 2 and r1["repaired_vertices_max"] == 6
    assert r1["repaired_index_change_max"] == 0.004
    assert r1["refused_index_change_min"] == 0.03
    assert (r2["invalid_as_evaluated"], r2["invalid"], r2["repaired"]) == (0, 0, 0)

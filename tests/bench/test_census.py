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
        return {"group": "g", "variant": "spherical", "grain": grain, "valid": valid,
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

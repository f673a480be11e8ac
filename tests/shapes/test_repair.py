"""Local repair of folded outputs: untangled, only near the fold, indices within 1 %.

The fold: on an ellipsoid (a level-3 geodesic sphere, 1280 triangles, scaled to semi-axes
1 : 0.7 : 0.5 mm), one vertex is carried 1.8 edge lengths past a neighbour, so its fan of
triangles folds over the neighbour's and crosses it; everything else is untouched.
"""

import numpy as np
import pytest

from hpcfdem.shapes import reconstruct as rc
from hpcfdem.shapes.geodesic import icosphere
from hpcfdem.shapes.repair import CHECKED_INDICES, repair_output, untangle, vertex_neighbours
from hpcfdem.shapes.surface import Surface
from hpcfdem.shapes.validate import surface_defects

AXES = np.array([1.0e-3, 0.7e-3, 0.5e-3])


def _folded(level=3, vertex=7, past=1.8):
    u, f = icosphere(level)
    v = u * AXES
    good = v.copy()
    indptr, idx = vertex_neighbours(f, len(v))
    j = idx[indptr[vertex]]
    v[vertex] = v[vertex] + past * (v[j] - v[vertex])
    return good, v, f


def test_the_constructed_fold_is_self_intersecting_only():
    _, v, f = _folded()
    out = surface_defects(v, f)
    assert [d.split(":")[0] for d in out["defects"]] == ["self-intersecting"]


def test_repair_untangles_the_fold_and_keeps_every_index():
    good, v, f = _folded()
    x, verdict, rep = repair_output(v, f)
    assert verdict["valid"] and rep["attempted"] and rep["repaired"]
    assert set(rep["index_changes"]) == set(CHECKED_INDICES)
    assert rep["max_index_change"] < 0.01
    moved = np.any(x != v, axis=1)
    assert moved.sum() == rep["moved_vertices"]
    # local: a few vertices around the fold move, all others keep their coordinates
    assert 0 < rep["moved_vertices"] <= 0.02 * len(v)
    edge = np.linalg.norm(good[f[:, 0]] - good[f[:, 1]], axis=1).max()
    far = np.linalg.norm(good - good[7], axis=1) > 4 * edge
    assert not moved[far].any()
    np.testing.assert_array_equal(x[far], v[far])
    # and the moved vertex is back near where the fold took it from
    assert np.linalg.norm(x[7] - good[7]) < np.linalg.norm(v[7] - good[7])


def test_a_repair_that_changes_an_index_too_much_is_refused():
    _, v, f = _folded()
    x, verdict, rep = repair_output(v, f, tolerance=1e-9)
    assert rep["attempted"] and not rep["repaired"]
    assert not verdict["valid"]
    np.testing.assert_array_equal(x, v)
    assert "kept unrepaired" in rep["reason"]


def test_negative_radius_and_inversion_are_not_repaired():
    _, v, f = _folded()
    u, _ = icosphere(3)
    radii = np.full(len(v), 1e-3)
    radii[3] = -1e-5
    x, verdict, rep = repair_output(v, f, radii)
    assert not rep["attempted"] and not verdict["valid"]
    assert "non-positive-radius" in rep["reason"]
    x, verdict, rep = repair_output(v, f[:, ::-1])
    assert not rep["attempted"] and not verdict["valid"]


def test_a_valid_surface_is_returned_as_it_is():
    good, _, f = _folded()
    x, verdict, rep = repair_output(good, f)
    assert verdict["valid"] and not rep["attempted"]
    assert x is good or np.array_equal(x, good)


def test_untangle_gives_up_after_the_cap():
    _, v, f = _folded()
    x, moved, it, rings, left = untangle(v, f, max_iterations=0)
    assert it == 0 and left > 0 and not moved.any()


@pytest.mark.parametrize("repair", [False, True])
def test_reconstruct_records_and_applies_the_repair(monkeypatch, repair):
    good, v, f = _folded()
    surface = Surface(good, f, "ell", "test ellipsoid")
    real = rc.evaluate_on_geodesic

    def folded_eval(model, level, name="grain"):
        out = real(model, level, name=name)
        w = out.vertices.copy()
        indptr, idx = vertex_neighbours(out.faces, len(w))
        w[7] = w[7] + 1.8 * (w[idx[indptr[7]]] - w[7])
        return Surface(w, out.faces, out.name, out.source, out.meta)

    monkeypatch.setattr(rc, "evaluate_on_geodesic", folded_eval)
    _, out, st = rc.reconstruct(surface, "cartesian", 4, 3, warn=False, repair=repair)
    assert st["valid_as_evaluated"] is False
    assert st["valid"] is repair
    if repair:
        assert st["repair"]["repaired"] and st["repair"]["moved_vertices"] > 0
        assert surface_defects(out.vertices, out.faces)["valid"]
    else:
        assert "repair" not in st


def test_the_folded_cartesian_output_of_the_bundled_data_is_repaired():
    """frag46-12-0, Cartesian SH at nmax 15 on 5120 triangles, folds 9 triangle pairs."""
    from hpcfdem.shapes.datasets import load_dataset

    grain = [s for s in load_dataset("frag46") if s.name == "frag46-12-0"][0]
    _, out, st = rc.reconstruct(grain, "cartesian", 15, 4, warn=False)
    assert st["valid_as_evaluated"] is False and st["valid"] is True
    rep = st["repair"]
    assert rep["repaired"] and rep["pairs_before"] > 0 and rep["pairs_left"] == 0
    assert 0 < rep["moved_vertices"] < 0.01 * len(out.vertices)
    assert rep["max_index_change"] < 0.01
    assert surface_defects(out.vertices, out.faces)["valid"]

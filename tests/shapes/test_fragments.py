"""frag46 procedure: determinism, validity, conchoidal scars making pieces non-star."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.shapes.ct import ct_pipeline
from hpcfdem.shapes.datasets import frag46_parent_files, lbs82_files, load_dataset
from hpcfdem.shapes.fragments import (
    FRAG46_PARAMS,
    _Fragment,
    _parent_implicit,
    _Roughness,
    _Scar,
    build_fragment,
    fragment_plan,
    fragments_per_parent,
    principal_extents,
)
from hpcfdem.shapes.nonstar import census, multi_hit_fraction
from hpcfdem.shapes.parameterise import parameterise
from hpcfdem.shapes.validate import surface_defects
from hpcfdem.shapes.voxelise import render_implicit

# a coarser CT than the data set's, for the build tests
SMALL = dict(FRAG46_PARAMS, voxels_across=80, target_faces=1000)
SUBSET = 5  # members of the real data set checked by the fast tests


def test_parents_and_counts():
    parents = frag46_parent_files()
    assert len(parents) == 18
    assert not set(parents) & set(lbs82_files())
    per = fragments_per_parent(18, 46)
    assert sum(per) == 46 and per[:10] == [3] * 10 and per[10:] == [2] * 8


@pytest.fixture(scope="module")
def fragment():
    return build_fragment(frag46_parent_files()[0], 0, 1, SMALL)


def test_fragment_is_a_valid_mappable_piece_of_its_parent(fragment):
    s = fragment
    rep = surface_defects(s.vertices, s.faces)
    assert rep["valid"], rep["defects"]
    assert rep["genus"] == 0 and rep["self_intersecting_pairs"] == 0
    assert parameterise(s.vertices, s.faces).stats["bijective"]
    assert 0.2 <= s.meta["size_ratio"] <= 1.0
    parent, _ = _parent_implicit(frag46_parent_files()[0], FRAG46_PARAMS["parent_d_eq_m"])
    h = s.meta["voxel_size_m"]
    # every vertex lies inside (or within ~2 voxels of) the parent grain
    assert parent(s.vertices).min() > -2.5 * h
    assert s.volume < 0.9 * (np.pi / 6) * FRAG46_PARAMS["parent_d_eq_m"] ** 3
    L, _, S = principal_extents(s)
    assert L / S > 1.3  # elongated


def test_fragment_is_reproducible(fragment):
    again = build_fragment(frag46_parent_files()[0], 0, 1, SMALL)
    np.testing.assert_array_equal(again.vertices, fragment.vertices)
    np.testing.assert_array_equal(again.faces, fragment.faces)


def test_plan_depends_on_the_seed_only():
    parent, pts = _parent_implicit(frag46_parent_files()[2], FRAG46_PARAMS["parent_d_eq_m"])
    x = pts[::7] * 0.8
    a = fragment_plan(parent, pts, np.random.default_rng([46, 2, 0, 0]), FRAG46_PARAMS)
    b = fragment_plan(parent, pts, np.random.default_rng([46, 2, 0, 0]), FRAG46_PARAMS)
    c = fragment_plan(parent, pts, np.random.default_rng([46, 2, 1, 0]), FRAG46_PARAMS)
    np.testing.assert_array_equal(a(x), b(x))
    assert a.meta == b.meta and not np.allclose(a(x), c(x))


def test_roughness_has_the_requested_rms_and_a_red_spectrum():
    rng = np.random.default_rng(3)
    h = _Roughness.draw(rng, size=1.0, rms=0.01, hurst=0.8, n_waves=24)
    x = np.random.default_rng(4).uniform(-5, 5, (20000, 3))
    assert abs(np.std(h(x)) / 0.01 - 1) < 0.25
    kmag = np.linalg.norm(h.k, axis=1)
    assert 2 * np.pi <= kmag.min() and kmag.max() <= 2 * np.pi * 16
    # A ∝ |k|^-(1 + ζ): long waves carry the amplitude
    np.testing.assert_allclose(h.amp * kmag**1.8, (h.amp * kmag**1.8)[0])


def _slab(scar):
    """A 3 × 1.2 × 0.9 box (φ of its six faces) with an optional spherical scar on top."""
    planes = []
    for axis, half in ((np.array([1.0, 0, 0]), 1.5), (np.array([0, 1.0, 0]), 0.6),
                       (np.array([0, 0, 1.0]), 0.45)):  # fmt: skip
        for sgn in (1, -1):
            planes.append((sgn * axis, sgn * axis * half, 0.0))
    return _Fragment(lambda x: np.full(len(x), 10.0), planes, scar=scar)


def test_conchoidal_scar_makes_a_slab_non_star():
    # scar of radius 0.55, bottom 0.3 below the top face: opening radius 0.49 < half-width
    scar = _Scar(q=np.array([0.0, 0.0, 0.70]), frame=np.eye(3), rc=0.55, stretch=1.3,
                 rib=0.0, lam=1.0, rib_phase=0.0)  # fmt: skip
    h = 0.03
    lo, hi = np.array([-1.6, -0.7, -0.55]), np.array([1.6, 0.7, 0.55])
    fr = []
    for frag in (_slab(None), _slab(scar)):
        vol, origin = render_implicit(frag, lo, hi, h, noise=0.0, seed=1)
        (s,) = ct_pipeline(vol, h, origin=origin, target_faces=1500)
        assert surface_defects(s.vertices, s.faces)["valid"]
        fr.append(multi_hit_fraction(s, 8000))
    assert fr[0] < 0.001 and fr[1] > 0.01, fr


@pytest.fixture(scope="module")
def subset():
    return load_dataset("frag46", first=SUBSET)


def test_first_members_are_valid_and_clearly_non_star(subset):
    assert [s.name for s in subset[:2]] == ["frag46-00-0", "frag46-00-1"]
    for s in subset:
        rep = surface_defects(s.vertices, s.faces)
        assert rep["valid"], (s.name, rep["defects"])
        assert s.meta["dataset"] == "frag46" and s.meta["kind"] == "ct"
    assert census(subset)["multi_hit_fraction_median"] >= 0.01


@pytest.mark.slow
def test_whole_frag46_is_valid_mappable_and_mostly_non_star():
    frags = load_dataset("frag46")
    assert len(frags) == 46 and len({s.name for s in frags}) == 46
    bad = []
    for s in frags:
        rep = surface_defects(s.vertices, s.faces)
        if not rep["valid"]:
            bad.append((s.name, rep["defects"]))
        elif not parameterise(s.vertices, s.faces).stats["bijective"]:
            bad.append((s.name, "sphere map not bijective"))
    assert not bad
    out = census(frags)
    assert out["multi_hit_fraction_median"] >= 0.01 and out["at_least_1pc"] > 0.5

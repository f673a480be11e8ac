"""The split interface phase's bookkeeping: flags handed over and the active list."""

from __future__ import annotations

import numpy as np

from hpcfdem.fdem.kernels_cohesive import merge_active, take_flagged


def test_take_flagged_returns_every_flag_in_order_and_clears_them():
    rng = np.random.default_rng(3)
    viol = np.zeros(8 * 1000, np.uint8)
    hit = np.sort(rng.choice(viol.size, 57, replace=False))
    viol[hit] = rng.integers(1, 8, hit.size)
    viol[[0, viol.size - 1]] = [1, 4]  # the first and the last interface
    want_q = np.flatnonzero(viol)
    want_pairs = np.sort(np.concatenate(
        [3 * want_q[(viol[want_q] >> k) & 1 == 1] + k for k in range(3)]))
    q, pairs = take_flagged(viol)
    np.testing.assert_array_equal(q, want_q)
    np.testing.assert_array_equal(pairs, want_pairs)
    assert not viol.any()
    q, pairs = take_flagged(viol)
    assert q.size == 0 and pairs.size == 0


def test_merge_active_is_the_sorted_union_and_marks_lim():
    rng = np.random.default_rng(4)
    lim = rng.random(5000)
    active = np.sort(rng.choice(lim.size, 300, replace=False)).astype(np.int64)
    lim[active] = -1.0
    ids = np.sort(np.concatenate([rng.choice(lim.size, 40, replace=False),
                                  active[:5], [0, lim.size - 1]]))
    ids = np.unique(ids).astype(np.int64)
    out = merge_active(active, ids, lim)
    np.testing.assert_array_equal(out, np.union1d(active, ids))
    np.testing.assert_array_equal(np.flatnonzero(lim < 0.0), out)
    # activating the empty list, or into an empty list
    np.testing.assert_array_equal(merge_active(out, np.zeros(0, np.int64), lim), out)
    lim2 = np.ones(10)
    np.testing.assert_array_equal(merge_active(np.zeros(0, np.int64), np.array([2, 7]), lim2),
                                  [2, 7])

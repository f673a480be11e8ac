"""Tet partitioning: balanced work, a small cut, determinism, every method."""

import numpy as np
import pytest

from hpcfdem.errors import ParallelError
from hpcfdem.parallel.partition import (
    AXIAL_MAX_PARTS,
    AXIAL_START_ANGLES,
    DEFAULT_PARTITION,
    axial_sectors,
    partition_tets,
    tet_work_weights,
)


def test_weights_count_interfaces():
    w = tet_work_weights(3, np.array([[0, 1], [1, 2]]))
    assert w.tolist() == [3, 4, 3]


@pytest.mark.parametrize("method", ["metis", "rcb", "axial"])
def test_two_parts_balanced_and_cut_small(method, lattice):
    n, ifaces, cents = lattice(12, 12, 12)
    part, st = partition_tets(n, ifaces, 2, centroids=cents, method=method)
    assert set(np.unique(part)) == {0, 1}
    assert st["imbalance"] < 1.03
    # a plane through a 12^3 lattice cuts 144 faces; allow a little for METIS
    assert st["edge_cut"] <= 1.3 * 144
    assert st["edge_cut"] == int(np.count_nonzero(part[ifaces[:, 0]] != part[ifaces[:, 1]]))


@pytest.mark.parametrize("method", ["metis", "rcb", "axial"])
def test_deterministic(method, lattice):
    n, ifaces, cents = lattice(8, 8, 8)
    a, _ = partition_tets(n, ifaces, 4, centroids=cents, method=method)
    b, _ = partition_tets(n, ifaces, 4, centroids=cents, method=method)
    np.testing.assert_array_equal(a, b)


def _loaded_share(part, cents, nparts):
    """max/mean over parts of the cells at the top end (the moving platen, where damage
    starts), at the bottom end, and about the z axis."""
    z = cents[:, 2]
    centre = cents[:, :2].mean(axis=0)
    core = np.hypot(*(cents[:, :2] - centre).T) < 2.5
    shares = []
    for sel in (z == z.max(), z == z.min(), core):
        c = np.bincount(part[sel], minlength=nparts)
        shares.append(c.max() / c.mean())
    return shares


@pytest.mark.parametrize("nparts", [2, 3, 4])
def test_axial_sectors_share_the_loaded_ends(nparts, lattice):
    """Each sector spans the whole height, so the cells next to either platen (z ends) and
    along the axis between them, where a crush damages interfaces first, are shared evenly;
    on a tall lattice a bisection puts each end on one rank instead."""
    n, ifaces, cents = lattice(10, 10, 16)
    part, st = partition_tets(n, ifaces, nparts, centroids=cents, method="axial")
    assert st["imbalance"] < 1.05
    z = cents[:, 2]
    for p in range(nparts):
        assert z[part == p].min() == z.min() and z[part == p].max() == z.max()
    top, bottom, core = _loaded_share(part, cents, nparts)
    assert top < 1.1 and bottom < 1.1 and core < 1.25
    rcb, _ = partition_tets(n, ifaces, 2, centroids=cents, method="rcb")
    assert _loaded_share(rcb, cents, 2)[0] == 2.0  # the bisection is across z


def test_axial_start_angle_takes_the_fewest_cut(lattice):
    n, ifaces, cents = lattice(10, 10, 10)
    w = tet_work_weights(n, ifaces)
    part = axial_sectors(cents, w, 2, ifaces)
    cut = np.count_nonzero(part[ifaces[:, 0]] != part[ifaces[:, 1]])
    # a lattice's best half-cut through its axis is a lattice plane: 10 × 10 faces
    assert cut == 100
    assert AXIAL_START_ANGLES >= 2


def test_auto_takes_sectors_for_few_ranks_and_metis_for_many(lattice):
    assert DEFAULT_PARTITION == "auto"
    n, ifaces, cents = lattice(12, 12, 12)
    few, st_few = partition_tets(n, ifaces, 2, centroids=cents, method="auto")
    axial, _ = partition_tets(n, ifaces, 2, centroids=cents, method="axial")
    assert st_few["method"] == "axial"
    np.testing.assert_array_equal(few, axial)
    many, st_many = partition_tets(n, ifaces, AXIAL_MAX_PARTS + 1, centroids=cents,
                                   method="auto")
    metis, _ = partition_tets(n, ifaces, AXIAL_MAX_PARTS + 1, method="metis")
    assert st_many["method"] == "metis"
    np.testing.assert_array_equal(many, metis)
    _, st_nc = partition_tets(n, ifaces, 2, method="auto")
    assert st_nc["method"] == "metis"


def test_errors():
    with pytest.raises(ParallelError):
        partition_tets(1, np.zeros((0, 2), int), 2)
    with pytest.raises(ParallelError, match="centroids"):
        partition_tets(10, np.array([[0, 1]]), 2, method="rcb")
    with pytest.raises(ParallelError, match="centroids"):
        partition_tets(10, np.array([[0, 1]]), 2, method="axial")
    with pytest.raises(ParallelError, match="unknown partition method"):
        partition_tets(10, np.array([[0, 1]]), 2, method="spectral")

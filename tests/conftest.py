"""Shared fixtures: the MPI communicator for tests/mpi, temporary output, markers.

Serial tests run with ``-m "not mpi"``; the 2-rank tests in ``tests/mpi`` run under
``mpiexec -n 2 python -m mpi4py -m pytest -m mpi tests/mpi`` (``make test``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
os.environ.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")


@pytest.fixture(scope="session")
def comm():
    """``MPI.COMM_WORLD`` with the abort hook; skips unless run with ≥ 2 ranks."""
    from hpcfdem.parallel.comm import init_mpi

    c = init_mpi()
    if c.Get_size() < 2:
        pytest.skip("needs mpiexec -n 2")
    return c


@pytest.fixture
def shared_tmp(comm, tmp_path_factory):
    """A temporary directory that every rank sees (rank 0 makes it, the path is broadcast)."""
    path = str(tmp_path_factory.mktemp("mpi")) if comm.Get_rank() == 0 else None
    return Path(comm.bcast(path, root=0))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The checkout's top directory."""
    return ROOT


def _lattice(nx: int, ny: int, nz: int):
    """nx × ny × nz unit cells as stand-in 'tets': (n cells, (i, 2) face-neighbour pairs as
    interfaces, (n, 3) cell centres)."""
    idx = np.arange(nx * ny * nz).reshape(nx, ny, nz)
    pairs = [np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
             np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
             np.stack([idx[:, :, :-1].ravel(), idx[:, :, 1:].ravel()], 1)]
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                 -1).reshape(-1, 3)
    return nx * ny * nz, np.concatenate(pairs), g.astype(float)


@pytest.fixture(scope="session")
def lattice():
    """A cell lattice with face neighbours as interfaces (the partitioners' test graph):
    ``lattice(nx, ny, nz) -> (n, iface pairs, centres)``."""
    return _lattice

"""read_surface / write_surface over every mesh format, anm files and corrupt input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hpcfdem.errors import GrainFileError
from hpcfdem.shapes.anm import icosphere
from hpcfdem.shapes.io import read_surface, read_surface_with_report, write_surface
from hpcfdem.shapes.surface import Surface

ROOT = Path(__file__).resolve().parents[2]
OTTAWA = sorted((ROOT / "data" / "vcctl" / "Ottawa-sand").glob("*.dat"))


@pytest.fixture(scope="module")
def ellipsoid():
    v, f = icosphere(3)
    return Surface(v * np.array([1.0, 0.7, 0.4]) * 1e-3, f, name="ell")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off", ".vtk", ".vtu"])
def test_round_trip_each_format(tmp_path, ellipsoid, suffix):
    p = write_surface(ellipsoid, tmp_path / f"e{suffix}", unit=1e-3)
    s = read_surface(p, unit=1e-3)
    assert s.n_faces == ellipsoid.n_faces and s.n_vertices == ellipsoid.n_vertices
    assert s.volume == pytest.approx(ellipsoid.volume, rel=1e-6)


def test_ascii_stl(tmp_path, ellipsoid):
    p = write_surface(ellipsoid, tmp_path / "a.stl", binary=False)
    assert p.read_bytes()[:5] == b"solid"
    s = read_surface(p)
    assert s.volume == pytest.approx(ellipsoid.volume, rel=1e-6)


def test_anm_file_is_meshed_in_micrometres():
    s, rep = read_surface_with_report(OTTAWA[0])
    assert rep.genus == 0 and rep.self_intersections == 0
    assert 50e-6 < rep.equivalent_diameter_m < 1e-3  # 100-600 file units read as um
    assert s.n_faces == 5120


def test_truncated_binary_stl(tmp_path, ellipsoid):
    p = write_surface(ellipsoid, tmp_path / "t.stl")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(GrainFileError, match="truncated"):
        read_surface(p)


@pytest.mark.parametrize(
    "name, content, fragment",
    [
        ("e.stl", b"", "empty file"),
        ("g.obj", b"this is not an obj file\n\x00\x01", "cannot parse|no surface|no vertices"),
        ("g.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n", "cannot parse"),
        ("g.xyz", b"1 2 3\n", "unknown surface format"),
        # meshio.read would print this reader's ReadError and exit the process
        ("g.vtu", b"garbage here\n", "cannot parse as VTU"),
    ],
)
def test_corrupt_files_are_grainfileerrors(tmp_path, name, content, fragment):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(GrainFileError, match=fragment) as e:
        read_surface(p)
    assert str(p) in str(e.value)


def test_unit_warning(tmp_path, ellipsoid):
    p = write_surface(ellipsoid, tmp_path / "e.stl", unit=1e-3)
    with pytest.warns(UserWarning, match="implausible grain size"):
        read_surface(p, unit=1e3)  # pretend the file is in km

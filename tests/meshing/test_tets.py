"""Tet meshes: reading, gmsh from a surface (boundary kept), normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.errors import GrainFileError, MeshError
from hpcfdem.meshing.tets import (
    TetMesh,
    boundary_triangles,
    load_grain_mesh,
    mesh_surface,
    normalise_grain,
    principal_axes,
    read_tet_mesh,
    tet_volumes,
)
from hpcfdem.shapes.surface import Surface


def test_read_bundled_sphere(repo_root):
    m = read_tet_mesh(repo_root / "data/bench/sphere_320.msh")
    assert m.n_tets == 629
    assert np.all(tet_volumes(m.points, m.tets) > 0)
    # the file is in metres: a 0.5 mm radius sphere
    assert np.isclose(np.abs(m.points).max(), 5e-4, rtol=1e-3)
    # closed boundary: Euler characteristic of a sphere
    b = m.boundary
    edges = np.unique(np.sort(b[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    nv = np.unique(b).size
    assert nv - edges.shape[0] + b.shape[0] == 2


def test_reading_a_msh_prints_nothing(repo_root, capfd):
    """A bench's JSON is the whole of stdout: meshio must not try (and report) ANSYS first."""
    read_tet_mesh(repo_root / "data/bench/sphere_320.msh")
    assert capfd.readouterr().out == ""


def test_garbage_msh_names_the_file(tmp_path):
    bad = tmp_path / "garbage.msh"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(GrainFileError, match="garbage.msh"):
        read_tet_mesh(bad)


def test_missing_file_names_it(tmp_path):
    with pytest.raises(GrainFileError, match="nope.msh"):
        read_tet_mesh(tmp_path / "nope.msh")


def test_normalise_scales_to_equivalent_diameter(repo_root):
    m = normalise_grain(read_tet_mesh(repo_root / "data/bench/sphere_320.msh"), 1e-3)
    d = (6 * m.volume / np.pi) ** (1 / 3)
    assert np.isclose(d, 1e-3, rtol=1e-12)
    assert not m.meta["rotated"]  # a sphere is isotropic: left as it is


def _box_tets(lx, ly, lz):
    """A box split into 6 tets (Kuhn triangulation)."""
    p = np.array([[i * lx, j * ly, k * lz] for k in (0, 1) for j in (0, 1) for i in (0, 1)],
                 float)
    t = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7],
                  [0, 4, 6, 7]])
    v = tet_volumes(p, t)
    t[v < 0] = t[v < 0][:, [0, 2, 1, 3]]
    return TetMesh(p, t, boundary_triangles(t))


def test_orientation_puts_smallest_dimension_on_z():
    m = _box_tets(3.0, 0.5, 2.0)  # smallest along y
    n = normalise_grain(m, None, orient=True)
    ext = n.points.max(0) - n.points.min(0)
    assert np.isclose(ext[2], 0.5) and np.isclose(ext[0], 3.0)
    assert np.all(tet_volumes(n.points, n.tets) > 0)  # a proper rotation
    c, _, _ = principal_axes(n.points, n.tets)
    assert np.allclose(c, 0, atol=1e-12)


def _icosphere(levels=2):
    t = (1 + 5**0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
         [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    v = [np.array(p) / np.linalg.norm(p) for p in v]
    for _ in range(levels):
        cache, nf = {}, []
        for a, b, c in f:
            mids = []
            for i, j in ((a, b), (b, c), (c, a)):
                key = (min(i, j), max(i, j))
                if key not in cache:
                    m = v[i] + v[j]
                    v.append(m / np.linalg.norm(m))
                    cache[key] = len(v) - 1
                mids.append(cache[key])
            nf += [[a, mids[0], mids[2]], [b, mids[1], mids[0]], [c, mids[2], mids[1]],
                   mids]
        f = nf
    return np.array(v) * 5e-4, np.array(f)


def test_gmsh_keeps_the_surface_triangles():
    v, f = _icosphere(2)
    s = Surface(v, f, name="ico")
    assert s.volume > 0
    m = mesh_surface(s)
    assert m.boundary.shape[0] == f.shape[0]
    # boundary vertices are exactly the input vertices
    bpts = np.unique(m.points[np.unique(m.boundary)].round(15), axis=0)
    assert np.allclose(np.sort(bpts, axis=0), np.sort(v, axis=0), atol=1e-15)
    assert np.isclose(m.volume, s.volume, rtol=1e-10)


def test_load_grain_mesh_from_surface_file(tmp_path):
    import meshio

    v, f = _icosphere(1)
    p = tmp_path / "grain.obj"
    meshio.write(p, meshio.Mesh(v, [("triangle", f)]))
    m = load_grain_mesh(p, equivalent_diameter=1e-3)
    assert np.isclose((6 * m.volume / np.pi) ** (1 / 3), 1e-3)


def test_inward_surface_is_rejected():
    v, f = _icosphere(1)
    with pytest.raises(MeshError, match="outward"):
        mesh_surface(Surface(v, f[:, ::-1]))

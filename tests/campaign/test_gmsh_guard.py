"""The surface that crashed the campaign never reaches gmsh, on any route.

data/frag46-04-1_spherical_320.stl is the spherical-SH reconstruction (nmax 15, 320
triangles) of fragment frag46-04-1, the task whose gmsh volume meshing took rank 1 and
the whole 512-task campaign down with a segmentation fault: its triangles cross each
other, and gmsh's boundary recovery on such a surface may raise a PLC error, loop
without end, or crash. Both routes to gmsh (``hpcfdem crush --mesh`` through
load_grain_mesh, and the campaign's mesh stage) go through meshing.tets.mesh_surface,
which validates first.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hpcfdem.errors import MeshError

ROOT = Path(__file__).resolve().parents[2]
STL = Path(__file__).parent / "data" / "frag46-04-1_spherical_320.stl"


@pytest.fixture
def no_gmsh(monkeypatch):
    """gmsh.initialize and gmsh's 3-D mesher raise: a call to gmsh fails the test."""
    import gmsh

    def called(*a, **k):
        raise AssertionError("gmsh was called with an invalid surface")

    monkeypatch.setattr(gmsh, "initialize", called)
    monkeypatch.setattr(gmsh.model.mesh, "generate", called)


def test_the_crash_surface_is_self_intersecting():
    from hpcfdem.meshing.tets import read_mesh_file
    from hpcfdem.shapes.validate import surface_defects

    m = read_mesh_file(STL)
    verdict = surface_defects(m.points, m.cells[0].data)
    assert not verdict["valid"]
    assert any(d.startswith("self-intersecting") for d in verdict["defects"])


def test_crush_mesh_route_refuses_it_before_gmsh(no_gmsh):
    from hpcfdem.meshing.tets import load_grain_mesh

    with pytest.raises(MeshError, match="not a valid closed surface, not meshed: "
                                        "self-intersecting"):
        load_grain_mesh(STL)


def test_campaign_mesh_stage_refuses_it_before_gmsh(no_gmsh):
    from hpcfdem.campaign.stages import _mesh_stage
    from hpcfdem.campaign.store import TaskResult
    from hpcfdem.meshing.tets import read_mesh_file
    from hpcfdem.shapes.surface import Surface

    m = read_mesh_file(STL)
    res = TaskResult()
    with pytest.raises(MeshError, match="self-intersecting"):
        _mesh_stage(Surface(m.points, m.cells[0].data, name="frag46-04-1"), res)
    assert res.mesh == {}


def test_hpcfdem_crush_mesh_is_one_line_and_exit_2(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "hpcfdem.cli", "crush",
                        str(ROOT / "jobs" / "sphere_crush.toml"), "--mesh", str(STL),
                        "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(STL) in lines[0] and "self-intersecting" in lines[0]

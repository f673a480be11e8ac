"""The Akantu reference of ``bench fdem``: Akantu's models are hpcfdem's mesh (same tets,
split nodes, facets), its stable dt is the tet bound hpcfdem computes, and the bench's JSON
carries the measured ratios, or says that akantu is not installed."""

from __future__ import annotations

import json
from types import SimpleNamespace

import meshio
import numpy as np
import pytest

from hpcfdem.bench import akantu_ref
from hpcfdem.bench.fdem import run_bench
from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import build_stepper
from hpcfdem.fdem.timestep import C_TET

needs_akantu = pytest.mark.skipif(akantu_ref.akantu_version() is None,
                                  reason=f"akantu not installed ({akantu_ref.PIN})")


@pytest.fixture(scope="module")
def stepper(repo_root):
    return build_stepper(load_scene(None, []), repo_root / "data/bench/sphere_320.msh")


def test_the_gmsh_file_keeps_nodes_and_tets_in_order(stepper, tmp_path):
    tm = stepper.mesh
    akantu_ref.write_gmsh22(tm, tmp_path / "g.msh")
    back = meshio.read(tmp_path / "g.msh")
    assert np.array_equal(back.points, tm.points)
    assert np.array_equal(back.cells_dict["tetra"], tm.tets)


def test_without_akantu_the_json_says_how_to_install_it(stepper, monkeypatch):
    monkeypatch.setattr(akantu_ref, "akantu_version", lambda: None)
    out = akantu_ref.compare(stepper.mesh, None, None, None, {}, penalty=1.0, dt=1.0)
    assert out == {"akantu": "not installed: pip install akantu==5.0.7.post1"}


@needs_akantu
@pytest.mark.parametrize("mode", akantu_ref.MODES)
def test_akantu_model_is_the_hpcfdem_mesh(stepper, mode, tmp_path):
    scene, s = load_scene(None, []), stepper.state
    a = akantu_ref.AkantuStep(stepper.mesh, scene.material, scene.cohesive, mode,
                              float(np.median(s.stiff)), stepper.dt, 0.0, tmp_path)
    a.block(3)
    rep = a.report()
    assert rep["tets"] == s.n_tets and rep["finite"] and rep["steps"] == 3
    # every Akantu tet sits where hpcfdem's tet of the same index does
    X = a.mesh.getNodes()
    conn = a.mesh.getConnectivity(a.aka._tetrahedron_4)
    assert np.allclose(X[conn], stepper.mesh.points[stepper.mesh.tets], rtol=0, atol=1e-15)
    if mode == "intrinsic":  # one cohesive element per internal face, every node split
        assert rep["cohesive_elements"] == s.n_interfaces and rep["nodes"] == s.n_nodes
    else:  # nothing inserted, the shared nodes, every internal face checked
        assert rep["cohesive_elements"] == 0 and rep["inserted"] == 0
        assert rep["nodes"] == stepper.mesh.points.shape[0]
        assert rep["facets_checked"] == s.n_interfaces
    # Akantu's stable step is 2 r_in / c_p; hpcfdem's tet bound divides it by C_TET
    tet_dt = stepper.dt_info.components["dt_tets_s"]
    assert rep["stable_dt_s"] == pytest.approx(C_TET * tet_dt, rel=1e-3)


@needs_akantu
def test_bench_fdem_reports_both_ratios_measured_in_the_run(repo_root, capsys):
    args = SimpleNamespace(ranks=None, set=[], mesh=str(repo_root / "data/bench/sphere_320.msh"),
                           steps=4, warmup=2, advance=0, repeats=2, akantu=True, akantu_steps=2)
    assert run_bench(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["akantu_version"].startswith("5.0.7")
    assert "speedup_vs_akantu_0.10s" not in out
    for mode in akantu_ref.MODES:
        assert out[f"akantu_{mode}_s_per_step"] > 0
        assert len(out[f"akantu_{mode}_s_per_step_repeats"]) == 2
        assert len(out[f"speedup_vs_akantu_{mode}_repeats"]) == 2
        ratio = out[f"akantu_{mode}_s_per_step"] / out["hpcfdem_s_per_step_alternated"]
        assert out[f"speedup_vs_akantu_{mode}"] > 0 and np.isfinite(ratio)
    assert len(out["hpcfdem_s_per_step_alternated_repeats"]) == 5  # H AI H AE H AI H AE H
    ak = out["akantu"]
    assert ak["same_mesh"] and ak["state"] == "intact"
    assert ak["intrinsic"]["tets"] == ak["extrinsic"]["tets"] == out["tets"]
    assert ak["intrinsic"]["cohesive_elements"] == out["interfaces"]
    assert ak["intrinsic"]["nodes"] == out["nodes"]
    assert ak["intrinsic"]["dt_s"] == out["dt_s"]

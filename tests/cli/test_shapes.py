"""`hpcfdem shapes reconstruct | indices`: JSON output, written files, one-line errors."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from hpcfdem.shapes.indices import INDEX_KEYS

_SHAPES_TESTS = Path(__file__).resolve().parents[1] / "shapes"


def _helper(name: str, file: str):
    spec = importlib.util.spec_from_file_location(name, _SHAPES_TESTS / file)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


M = _helper("_shape_meshes", "_meshes.py")
H = _helper("_sh_shapes", "_sh_shapes.py")


def test_cli_reconstruct_json(tmp_path, capsys):
    from hpcfdem.cli import main
    from hpcfdem.shapes.io import read_surface, write_surface

    s, _ = H.cart_surface(H.banana_coeffs(nmax=6), level=3)
    src = tmp_path / "banana.stl"
    write_surface(s, src)
    out = tmp_path / "rec.stl"
    rc = main(["shapes", "reconstruct", str(src), "--variant", "cartesian", "--nmax", "10",
               "--level", "2", "--out", str(out), "--model", str(tmp_path / "m.h5"), "--json"])
    assert rc == 0
    st = json.loads(capsys.readouterr().out)
    assert st["flipped_faces"] == 0 and st["n_faces_out"] == 320
    assert st["fit_time_s"] > 0 and "log_area_ratio_std" in st
    back = read_surface(out)
    assert back.n_faces == 320
    from hpcfdem.shapes.sh_model import read_model_h5

    assert read_model_h5(tmp_path / "m.h5").nmax == 10
    rc = main(["shapes", "reconstruct", str(src), "--variant", "cartesian", "--out",
               str(tmp_path / "x.anm.stl"), "--anm", str(tmp_path / "x.anm")])
    assert rc == 2  # anm is for spherical SH only: one-line error
    assert "spherical" in capsys.readouterr().err


def test_cli_indices_json(tmp_path, capsys):
    import json

    import meshio

    from hpcfdem.cli import main

    v, f = M.ellipsoid(1.5, 1.0, 0.8, level=4)
    path = tmp_path / "ell.stl"
    meshio.write_points_cells(str(path), v, [("triangle", f)], binary=True)
    assert main(["shapes", "indices", str(path), "--json", "--unit", "1e-3"]) == 0
    out = json.loads(capsys.readouterr().out)[str(path)]
    assert list(out) == list(INDEX_KEYS)
    vol, _ = M.ellipsoid_volume_area(1.5e-3, 1.0e-3, 0.8e-3)
    assert out["volume_m3"] == pytest.approx(vol, rel=5e-3)
    assert out["L"] == pytest.approx(3e-3, rel=1e-3)
    assert out["inscribed_radius_m"] == pytest.approx(0.8e-3, rel=1e-2)
    assert main(["shapes", "indices", str(path), "--unit", "1e-3", "--no-roundness"]) == 0
    assert "sphericity" in capsys.readouterr().out


def test_cli_indices_missing_file(tmp_path, capsys):
    from hpcfdem.cli import main

    assert main(["shapes", "indices", str(tmp_path / "nope.stl")]) == 2
    assert "nope.stl" in capsys.readouterr().err


def test_cli_convergence_runs_and_prints_the_table(monkeypatch, tmp_path, capsys):
    """`hpcfdem shapes convergence` on a 2-grain lbs82 built small in a temporary cache."""
    from hpcfdem.cli import main
    from hpcfdem.shapes import datasets as ds

    monkeypatch.setenv("HPCFDEM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setitem(ds.LBS82_PARAMS, "count", 2)
    monkeypatch.setitem(ds.LBS82_PARAMS, "voxels_across", 60)
    rc = main(["shapes", "convergence", "--dataset", "lbs82", "--variants", "spherical",
               "--nmax", "2,4", "--level", "2", "--limit", "1", "--out",
               str(tmp_path / "conv"), "--json"])
    assert rc == 0
    out = capsys.readouterr().out
    table = json.loads(out[out.index("{"):])
    assert table
    assert any((tmp_path / "conv").iterdir())

"""The shape report: error bookkeeping, Weibull per level, quality pools, files written.

The analysis functions take the reconstruction as an argument. Here an exact stand-in is
used: each "grain" is an ellipsoid mesh and its "SH model" the analytic ellipsoid with
semi-axes off by a known factor (1 + 2^-nmax), so the index errors of every reconstruction
are known in closed form. A second test runs the real SH code when it is present.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from hpcfdem.errors import FitError
from hpcfdem.report import shapes as rs
from hpcfdem.shapes.surface import Surface

_spec = importlib.util.spec_from_file_location(
    "_shape_meshes", Path(__file__).resolve().parent.parent / "shapes" / "_meshes.py"
)
M = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(M)


class _Ellipsoid:
    """Stand-in SH model: x(u) = diag(a, b, c) u (what points_at returns for an ellipsoid)."""

    def __init__(self, axes, variant, nmax):
        self.axes = np.asarray(axes, float)
        self.variant, self.nmax, self.name = variant, nmax, "e"

    def points_at(self, u):
        return u * self.axes


def _grains():
    out = []
    for i, ax in enumerate([(1.2e-3, 0.9e-3, 0.7e-3), (1.0e-3, 0.8e-3, 0.5e-3)]):
        v, f = M.ellipsoid(*ax, level=4)
        out.append(Surface(v, f, name=f"g{i}", meta={"axes": ax}))
    return out


def _standin(surface, variant, nmax, level):
    if variant == "spherical" and surface.name == "g1" and nmax == 2:
        raise FitError("g1: stand-in failure (volume −1 m³)")  # non-ASCII on purpose
    a, b, c = surface.meta["axes"]
    scale = 1.0 + 2.0**-nmax if variant == "spherical" else 1.0 + 4.0**-nmax
    model = _Ellipsoid((a * scale, b, c), variant, nmax)
    from hpcfdem.shapes.geodesic import evaluate_on_geodesic

    return model, evaluate_on_geodesic(model, level, name=surface.name), {}


def test_relative_errors():
    e = rs.relative_errors({"volume_m3": 2.0, "area_m2": 0.0}, {"volume_m3": 2.5, "area_m2": 1.0},
                           ["volume_m3", "area_m2"])  # fmt: skip
    assert e["volume_m3"] == pytest.approx(0.25)
    assert np.isnan(e["area_m2"])


def test_error_vs_nmax_known_errors():
    grains = _grains()
    rows = rs.error_vs_nmax(grains, [1, 2, 6], rs.VARIANTS, level=4, reconstruct=_standin)
    assert len(rows) == 2 * 2 * 3
    failed = [r for r in rows if not r["ok"]]
    assert len(failed) == 1 and "stand-in failure" in failed[0]["error"]
    for r in rows:
        if not r["ok"]:
            continue
        s = 1 + (2.0 if r["variant"] == "spherical" else 4.0) ** -r["nmax"]
        # same geodesic level as the original, so only the axis stretch differs: V ∝ a
        assert r["err_volume_m3"] == pytest.approx(s - 1, rel=1e-6)
        assert r["time_s"] >= 0
    summ = rs.summarise_errors(rows)
    sph1 = next(s for s in summ if s["variant"] == "spherical" and s["nmax"] == 1)
    assert sph1["mean_err_volume_m3"] == pytest.approx(0.5, rel=1e-6)
    sph2 = next(s for s in summ if s["variant"] == "spherical" and s["nmax"] == 2)
    assert sph2["n_failed"] == 1 and sph2["n"] == 2
    car6 = next(s for s in summ if s["variant"] == "cartesian" and s["nmax"] == 6)
    assert car6["max_err_volume_m3"] == pytest.approx(4.0**-6, rel=1e-6)
    assert car6["median_err_volume_m3"] == pytest.approx(4.0**-6, rel=1e-6)


def test_discretisation_study_weibull_per_level():
    grains = _grains() * 2  # four values per level
    rows, fits = rs.discretisation_study(grains, nmax=15, levels=(2, 3), reconstruct=_standin)
    assert {r["n_triangles"] for r in rows} == {320, 1280}
    assert len(fits) == 2 * len(rs.WEIBULL_KEYS)
    r320 = [f for f in fits if f["n_triangles"] == 320 and f["index"] == "sphericity"][0]
    assert r320["n"] == 4 and np.isfinite(r320["modulus"]) and r320["scale"] > 0


def test_discretisation_study_keeps_going_past_an_inverted_surface():
    def inverted_at_level_2(surface, variant, nmax, level):
        model, surf, st = _standin(surface, variant, nmax, level)
        if surface.name == "g1":
            model.axes = model.axes * np.array([-1.0, 1.0, 1.0])  # mirror: inside-out
        return model, surf, st

    rows, fits = rs.discretisation_study(_grains(), nmax=15, levels=(2,),
                                         reconstruct=inverted_at_level_2)  # fmt: skip
    bad = [r for r in rows if r["grain"] == "g1"][0]
    assert "not positive" in bad["error"] and np.isnan(bad["sphericity"])
    good = [r for r in rows if r["grain"] == "g0"][0]
    assert good["error"] == "" and good["sphericity"] > 0.9


def test_mesh_quality_pools_and_table():
    q = rs.mesh_quality_study(_grains(), nmax=3, level=3, reconstruct=_standin)
    assert set(q) == {"marching_cubes", "spherical", "cartesian"}
    assert q["cartesian"]["n_A"].size == 2 * 1280
    assert q["marching_cubes"]["n_A"].size == 2 * 5120
    t = {r["source"]: r for r in rs.quality_table(q)}
    assert 0 < t["spherical"]["valence6_fraction"] < 1


def test_statements_logic():
    summ = [{"variant": v, "nmax": n, **{f"mean_err_{k}": e for k in rs.STUDY_KEYS}}
            for v, e in (("spherical", 0.02), ("cartesian", 0.01)) for n in (5, 10, 15)]
    fits = [{"n_triangles": n, "index": "roundness", "mean": m}
            for n, m in ((320, 0.6), (1280, 0.5), (5120, 0.49))]  # fmt: skip
    st = rs.statements({"x": summ}, {"x": fits}, {})
    by = {s["statement"]: s for s in st}
    assert by["Ar error < 5 % at nmax = 5 (spherical)"]["holds"]
    assert by["all indices ≲ 3 % at nmax = 15 (cartesian)"]["holds"]
    sph = [s for s in st if s["statement"].startswith("spherical-SH")][0]
    assert sph["holds"]
    rd = [s for s in st if "roundness" in s["statement"]][0]
    assert rd["holds"] and "+22.4 %" in rd["measured"]


def test_run_report_writes_everything(tmp_path):
    import h5py

    res = rs.run_report(["ell"], tmp_path, nmaxs=[1, 2, 5, 15], level=3,
                        reconstruct=_standin, grains_by_name={"ell": _grains()})  # fmt: skip
    for p in res["written"].values():
        assert Path(p).stat().st_size > 0
    for fig in ("fig3_error_vs_nmax", "fig4_weibull_levels", "fig5_mesh_quality"):
        assert (tmp_path / f"ell_{fig}.png").read_bytes()[:4] == b"\x89PNG"
    with h5py.File(tmp_path / "ell_shapes.h5") as h5:
        assert h5["error_vs_nmax/err_volume_m3"].shape == (2 * 2 * 4,)
        assert h5["quality/cartesian/n_H"].shape == (2 * 1280,)
        errs = [e.decode() for e in h5["error_vs_nmax/error"][...]]
        assert any("stand-in failure" in e for e in errs)
    md = (tmp_path / "summary.md").read_text()
    assert "The study's statements" in md and "Ar error" in md
    json.dumps(res, default=str)


def test_parse_nmax():
    assert rs.parse_nmax("1:4") == [1, 2, 3, 4]
    assert rs.parse_nmax("5,10") == [5, 10]
    from hpcfdem.errors import ConfigError

    with pytest.raises(ConfigError):
        rs.parse_nmax("x")


def test_cli_is_registered():
    from hpcfdem.cli import build_parser

    args = build_parser().parse_args(["report", "shapes", "--dataset", "frag46", "--out", "d"])
    assert args.dataset == ["frag46"] and args.func is rs._run_cli


def test_error_vs_nmax_with_the_real_sh_code():
    pytest.importorskip("hpcfdem.shapes.reconstruct")
    # level 4: the spherical fit samples the input's flat triangles, so input and output
    # each lose their chord volume (1 % at level 3, 0.26 % at level 4)
    v, f = M.ellipsoid(1.0e-3, 0.8e-3, 0.6e-3, level=4)
    g = Surface(v, f, name="ell")
    rows = rs.error_vs_nmax([g], [2, 10], level=4)
    assert all(r["ok"] for r in rows) and len(rows) == 4
    for r in rows:
        if r["nmax"] == 10:  # an ellipsoid is smooth: both variants converge fast
            for k in ("volume_m3", "area_m2", "aspect_ratio", "sphericity", "convexity"):
                assert r[f"err_{k}"] < 0.01, (r["variant"], k)
            assert r["err_roundness"] < 0.05, r["variant"]


def test_invalid_outputs_are_counted_and_left_out_of_the_errors():
    def invalid_g1(surface, variant, nmax, level):
        model, surf, st = _standin(surface, variant, nmax, level)
        if surface.name == "g1":  # blown up 2x as well: its error would show in the mean
            st = {"valid": False, "defects": ["self-intersecting: 3 triangle pairs cross"]}
            surf = Surface(2.0 * surf.vertices, surf.faces, name=surf.name)
        return model, surf, st

    rows = rs.error_vs_nmax(_grains(), [1, 6], ("cartesian",), level=4, reconstruct=invalid_g1)
    bad = [r for r in rows if not r["valid"]]
    assert {r["grain"] for r in bad} == {"g1"} and all(r["ok"] for r in bad)
    assert all(r["err_volume_m3"] > 6.0 for r in bad)  # V x 8
    assert bad[0]["defects"].startswith("self-intersecting")
    for s in rs.summarise_errors(rows):
        assert (s["n"], s["n_failed"], s["n_invalid"]) == (2, 0, 1)
        # only g0 is left: its error, not the mean with g1's
        g0 = next(r for r in rows if r["grain"] == "g0" and r["nmax"] == s["nmax"])
        assert s["max_err_volume_m3"] == pytest.approx(g0["err_volume_m3"], rel=1e-12)
        assert s["mean_err_volume_m3"] == pytest.approx(g0["err_volume_m3"], rel=1e-12)

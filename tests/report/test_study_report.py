"""The study's figures and the claims table of ``hpcfdem report campaign``.

A synthetic campaign (exact ellipsoids, Hertz curves) is run once; copies of its file
are then edited with h5py to hold what a test needs (validity flags, per-nmax refits,
chosen peak forces). Crush output directories are written from a small Delaunay tet
mesh split by the solver's own :func:`split_for_cohesion`, so the report's rebuilt
interface order is checked against the solver's.
"""

import json
import shutil

import numpy as np
import pytest

from hpcfdem.campaign.driver import run_campaign
from hpcfdem.campaign.store import INDEX_COLUMNS
from hpcfdem.campaign.tasks import campaign_from_dict

LEVELS = [80, 320, 1280, 5120]
FIGURES = ("fig3_error_vs_nmax.png", "fig4_weibull_indices.png", "fig5_mesh_quality.png",
           "fig6_sphere_curves.png", "fig7_grain_curves.png", "fig8_fields.png",
           "strength_weibull.png", "curves.png", "fragments_vs_level.png",
           "peak_force_vs_level.png")


def _mark_validity(path, invalid_row: int) -> None:
    """Every finished synthetic task gets a validity verdict; one row is made invalid."""
    import h5py

    with h5py.File(path, "r+") as f:
        st = f["shapes/stats_json"]
        done = f["meta/done"][...] == 1
        err = f["meta/error"][...]
        for r in np.flatnonzero(done):
            if err[r]:                       # a corrupted grain stops before the check
                continue
            s = json.loads(st[r] or b"{}")
            s["valid"] = bool(r != invalid_row)
            st[r] = json.dumps(s).encode()


@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    from mpi4py import MPI

    cfg = campaign_from_dict({
        "name": "study", "stage": "synthetic",
        "grains": [{"dataset": "ellipsoids", "count": 6}],
        "shape": {"levels": LEVELS},
        "store": {"curve_points": 21, "raw_points": 200},
        "synthetic": {"broken": ["ell-005"]},
    })
    path = tmp_path_factory.mktemp("study") / "c.h5"
    run_campaign(cfg, path, MPI.COMM_SELF, progress=None)
    _mark_validity(path, invalid_row=_row(path, "ell-000", "cartesian", 80))
    return path


def _row(path, grain, variant, level) -> int:
    import h5py

    with h5py.File(path, "r") as f:
        g = np.char.decode(f["meta/grain"][...])
        v = np.char.decode(f["meta/variant"][...])
        lv = f["meta/level"][...]
    return int(np.flatnonzero((g == grain) & (v == variant) & (lv == level))[0])


@pytest.fixture
def campaign(base_file, tmp_path):
    p = tmp_path / "c.h5"
    shutil.copy(base_file, p)
    return p


def _tet_ball(n_points: int, seed: int):
    """A Delaunay tet mesh of random points in a 1 mm cube (positively oriented)."""
    from scipy.spatial import Delaunay

    from hpcfdem.meshing.tets import TetMesh

    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.5e-3, 0.5e-3, size=(n_points, 3))
    dl = Delaunay(pts)
    tets = dl.simplices.astype(np.int64)
    x = pts[tets]
    vol = np.einsum("ij,ij->i", x[:, 1] - x[:, 0], np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]))
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    return TetMesh(pts, tets, dl.convex_hull.astype(np.int64))


def _crush_dir(path, n_points: int, seed: int, peak: float, stiffness: float):
    """A crush output directory as ``hpcfdem crush`` writes it, with known contents.

    Returns (directory, the solver's interface tet pairs, its surface face count)."""
    import h5py
    import meshio

    from hpcfdem.meshing.cohesive import split_for_cohesion

    topo = split_for_cohesion(_tet_ball(n_points, seed))
    t, i = len(topo.tets), len(topo.iface)
    disp = 0.01 * topo.X
    path.mkdir(parents=True)
    meshio.write(path / "fields.vtu", meshio.Mesh(
        topo.X + disp, [("tetra", topo.tets)], point_data={"displacement": disp},
        cell_data={"von_mises_peak_Pa": [np.linspace(0, 1e8, t)],
                   "fragment": [np.arange(t) % 2], "interface_damage_max": [np.zeros(t)]}))
    dmg = np.zeros((i, 3))
    dmg[::3] = 1.0
    with h5py.File(path / "fields.h5", "w") as f:
        f["damage"] = dmg
    d = np.linspace(0, 6e-5, 50)
    f_top = peak * np.sin(np.pi * d / 6e-5)
    with (path / "curve.csv").open("w") as fh:
        fh.write("step,disp_m,force_top_N,force_bot_N\n")
        for k, (x, y) in enumerate(zip(d, f_top, strict=True)):
            fh.write(f"{k},{x},{y},{y}\n")
    (path / "summary.json").write_text(json.dumps({
        "peak_force_N": peak, "initial_stiffness_N_per_m": stiffness, "n_fragments": 2,
        "failed_interfaces": int(np.all(dmg >= 1, axis=1).sum()), "final_disp_m": 6e-5,
        "platen_step_m": 2e-9, "cohesive_law": {"law": "study"}}))
    return path, topo.iface_tets, len(topo.surface)


def test_rebuilt_interfaces_are_the_solvers(tmp_path):
    from hpcfdem.report.crush_dirs import interface_faces, read_crush_dir

    path, iface_tets, n_surface = _crush_dir(tmp_path / "c", 60, 1, 50.0, 1e6)
    cd = read_crush_dir(path, fields=True)
    _, _, pairs = cd.faces()
    np.testing.assert_array_equal(pairs, iface_tets)
    assert cd.n_surface_triangles == n_surface
    tri, dmg = interface_faces(cd)
    assert tri.shape == (len(iface_tets), 3, 3) and dmg.shape == (len(iface_tets), 3)


def test_report_writes_every_figure_and_results(campaign, tmp_path):
    from hpcfdem.cli import main

    spheres = [_crush_dir(tmp_path / f"s{k}", n, k, 55.0 - 10 * k, 2e6 / (k + 1))[0]
               for k, n in enumerate((20, 60))]
    grains = [_crush_dir(tmp_path / f"g{k}", n, 10 + k, 40.0, 1e6)[0]
              for k, n in enumerate((20, 60))]
    out, res = tmp_path / "figs", tmp_path / "docs" / "results.md"
    assert main(["report", "campaign", str(campaign), "--out", str(out), "--results",
                 str(res), "--spheres", *map(str, spheres), "--fields", *map(str, grains)]) == 0
    for name in FIGURES:
        p = out / name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert 5_000 < p.stat().st_size < 400_000, name
    md = res.read_text()
    assert "(../figs/fig8_fields.png)" in md
    # ell-005 is corrupted: never validated; one Cartesian 80 surface marked invalid
    assert "| cartesian | 80 | 6 | 6 | 4 | 1 | 1 | 5 |" in md
    assert "| spherical | 80 | 6 | 6 | 5 | 0 | 1 | 5 |" in md
    # no per-nmax refits nor source surfaces in this file: said, not invented
    rows = {line.split(" | ")[0][2:]: line for line in md.splitlines()
            if line.startswith("| ") and line.endswith("** |")}
    assert "**not measured in this file**" in rows["Ar within 5 % at nmax = 5"]
    assert "**not measured in this file**" in rows[
        "both SH variants mesh better than marching cubes"]
    assert "`shapes/nmax_indices`" in md and "`grains/indices`" in md
    # sphere stiffness falls with the mesh size (2e6 then 1e6 N/m): supports
    assert "**supports**" in rows[
        "more surface elements → lower initial stiffness (1 mm sphere)"]
    assert f"--fields {grains[0]} {grains[1]}" in md


def _add_refits(path, ar_error_at_5: float) -> None:
    """Per-nmax refit indices: every index approaches its source value as 0.2/n, except
    Ar at n = 5, which is off by ``ar_error_at_5`` (relative)."""
    import h5py

    with h5py.File(path, "r+") as f:
        T, G, K = f["meta/done"].shape[0], f["grains/name"].shape[0], len(INDEX_COLUMNS)
        ref = np.full((G, K), 0.8)
        n = np.arange(16, dtype=float)
        rel = np.where(n > 0, 0.2 / np.maximum(n, 1), np.nan)
        idx = np.broadcast_to((ref[0] * (1 + rel[:, None]))[None], (T, 16, K)).copy()
        idx[:, 5, INDEX_COLUMNS.index("aspect_ratio")] = 0.8 * (1 + ar_error_at_5)
        for name in ("shapes/nmax_indices", "grains/indices"):   # the stage left them NaN
            if name in f:
                del f[name]
        f["shapes/nmax_indices"] = idx
        f["shapes/nmax_indices"].attrs["columns"] = json.dumps(INDEX_COLUMNS)
        f["grains/indices"] = ref
        f["grains/indices"].attrs["columns"] = json.dumps(INDEX_COLUMNS)


@pytest.mark.parametrize(("ar5", "verdict"), [(0.01, "supports"), (0.10, "contradicts")])
def test_nmax_claims_from_refits(campaign, ar5, verdict):
    from hpcfdem.report.campaign import load
    from hpcfdem.report.claims import claims_table

    _add_refits(campaign, ar5)
    rows = {r["key"]: r for r in claims_table(load(campaign))}
    assert rows["ar5"]["verdict"] == verdict
    assert rows["rest10"]["verdict"] == "supports"             # 0.2/10 = 2 % < 5 %
    assert rows["all15"]["verdict"] == "supports"              # 0.2/15 = 1.3 % < 3 %


def test_peak_force_far_from_the_study_contradicts(campaign):
    import h5py

    from hpcfdem.campaign.store import CRUSH_COLUMNS
    from hpcfdem.report.campaign import load
    from hpcfdem.report.claims import claims_table

    with h5py.File(campaign, "r+") as f:
        s = f["crush/summary"][...]
        s[:, CRUSH_COLUMNS.index("peak_force_N")] = 20.0        # 55 N claimed
        f["crush/summary"][...] = s
    rows = {r["key"]: r for r in claims_table(load(campaign))}
    assert rows["peak_grains"]["verdict"] == "contradicts"
    assert "20.0 N" in rows["peak_grains"]["measured"]


def test_judge_and_fluctuation():
    from hpcfdem.report.claims import judge
    from hpcfdem.report.study import fluctuation

    assert judge([True, True]) == "supports"
    assert judge([False]) == "contradicts"
    assert judge([True, False]) == judge([True, None]) == "partly"
    assert judge([]) == "not measured in this file"
    d = np.linspace(0, 1, 11)
    assert fluctuation(d, d) == pytest.approx(0.0)
    dip = np.array([0.0, 2.0, 1.0, 3.0, 4.0, 1.0])             # |Δ| up to the peak: 6, rise 4
    assert fluctuation(d[:6], dip) == pytest.approx(0.5)


def test_fig3_falls_back_to_the_rms_distance_and_says_how_it_was_made(campaign, tmp_path):
    import h5py

    from hpcfdem.report.campaign import load
    from hpcfdem.report.claims import claims_table
    from hpcfdem.report.study import plot_fig3

    with h5py.File(campaign, "r+") as f:
        e = f["shapes/nmax_rms_dist"]
        e[...] = np.broadcast_to(0.1 / (1 + np.arange(e.shape[1])), e.shape)
        e.attrs["method"] = "refit"
    d = load(campaign)
    _, ne = plot_fig3(d, tmp_path / "f3.png")
    assert ne["method"] == "rms:refit"
    assert ne["errors"]["spherical"]["rms_dist"][4] == pytest.approx(0.1 / 6)
    rows = {r["key"]: r for r in claims_table(d)}
    assert rows["ar5"]["verdict"] == "not measured in this file"
    assert "refits at each nmax, not their indices" in rows["ar5"]["measured"]


def test_nmax_claims_are_judged_per_data_set(campaign):
    """Real sands and fragments converge differently: a claim that holds for one data set
    and fails for the other is "partly", with both named."""
    import h5py

    from hpcfdem.report.campaign import load
    from hpcfdem.report.claims import claims_table

    _add_refits(campaign, 0.01)
    with h5py.File(campaign, "r+") as f:
        gi = f["meta/grain_index"][...]
        ds = np.where(gi >= 3, b"frag", b"sand")
        f["meta/dataset"][...] = ds
        idx = f["shapes/nmax_indices"][...]
        idx[gi >= 3, 5, INDEX_COLUMNS.index("aspect_ratio")] = 0.8 * 1.10   # 10 % off
        f["shapes/nmax_indices"][...] = idx
    row = {r["key"]: r for r in claims_table(load(campaign))}["ar5"]
    assert row["verdict"] == "partly"
    assert "sand spherical: 1.0 %" in row["measured"] and "frag cartesian: 10.0 %" in row[
        "measured"]

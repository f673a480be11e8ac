"""One grain domain-decomposed over 2 ranks equals the 1-rank run, through fracture.

Reference: the same code on one rank (``crush`` on COMM_SELF, rank 0) and the
serial solver (:func:`hpcfdem.fdem.solver.crush`). Against the 1-rank run, positions,
damage and fragments are bit-identical (every node gathers its interface forces in a
fixed order, category by category in global interface order); the force curve and the
energies differ only by the order of the final per-rank sum, so they are compared to
1e-10 relative (measured: ≤ 4e-16 on the curve, ≤ 4e-15 on energies). The serial solver
adds a node's interface forces in the same order (linear pairs, active interfaces, pairs
handed over in the step: each in ascending interface id), so its curve, damage and
fragments equal the 1-rank ones too (measured: identical through fracture).
"""

import numpy as np
import pytest

pytestmark = pytest.mark.mpi

# a short crush of the 320-level sphere with a 30 nm platen step: peak, then fracture into
# many fragments in ~2700 steps (weak interfaces, G_c = 10 J/m²)
FRACTURE = {"platens": {"step_displacement": 3e-8, "max_displacement": 8e-5},
            "contact": {"enabled": False}, "cohesive": {"gc": 10.0}}
# the study's interfaces with fragment contact on: contact switches on at the first
# failed node pair and runs with the replicated contact surface
CONTACT = {"platens": {"step_displacement": 3e-8, "max_displacement": 4e-5}}


def _runs(comm, repo_root, cfg, max_steps=None, mesh=None, serial=True):
    from mpi4py import MPI

    from hpcfdem.fdem.scene import scene_from_dict
    from hpcfdem.fdem.solver import crush

    if mesh is None:
        mesh = repo_root / "data" / "bench" / "sphere_320.msh"
    scene = scene_from_dict(cfg)
    two = crush(scene, mesh, max_steps=max_steps, comm=comm)
    if comm.Get_rank() != 0:
        return None
    one = crush(scene, mesh, max_steps=max_steps, comm=MPI.COMM_SELF)
    return two, one, (crush(scene, mesh, max_steps=max_steps) if serial else None)


def _assert_equal_runs(two, one):
    f1, f2 = one.curve["force_top_N"], two.curve["force_top_N"]
    assert f1.shape == f2.shape
    scale = np.abs(f1).max()
    np.testing.assert_allclose(f2, f1, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(two.curve["force_bot_N"], one.curve["force_bot_N"], rtol=0,
                               atol=1e-10 * scale)
    np.testing.assert_array_equal(two.damage, one.damage)
    np.testing.assert_array_equal(two.fragments, one.fragments)
    np.testing.assert_allclose(two.fragment_volumes, one.fragment_volumes, rtol=1e-12)
    w = float(np.max(one.energy["platen_work"]))
    assert w > 0
    for k in ("kinetic", "strain", "interface_elastic", "platen_penalty", "contact_penalty",
              "fracture", "damping", "friction", "platen_work"):
        np.testing.assert_allclose(two.energy[k], one.energy[k], rtol=0, atol=1e-10 * w,
                                   err_msg=k)
    np.testing.assert_array_equal(two.energy["n_failed_pairs"], one.energy["n_failed_pairs"])
    assert two.summary["dt_s"] == one.summary["dt_s"]
    assert two.summary["ranks"] == 2 and one.summary["ranks"] == 1
    assert two.summary["halo_bytes_per_step"] > 0


def test_two_ranks_equal_one_rank_through_fracture(comm, repo_root):
    out = _runs(comm, repo_root, FRACTURE)
    if out is None:
        return
    two, one, serial = out
    assert one.summary["n_fragments"] > 10  # really through fracture
    assert one.summary["failed_interfaces"] > 100
    ftop = one.curve["force_top_N"]
    assert ftop[-1] < 0.5 * ftop.max()  # past the peak
    _assert_equal_runs(two, one)
    # and the 1-rank run is the serial solver's run
    np.testing.assert_allclose(one.curve["force_top_N"], serial.curve["force_top_N"],
                               rtol=0, atol=1e-10 * ftop.max())
    np.testing.assert_array_equal(one.fragments, serial.fragments)
    np.testing.assert_array_equal(one.damage, serial.damage)
    # the parallel summary carries every figure of the serial one, with the same values
    assert set(serial.summary) <= set(one.summary)
    for k in ("peak_force_N", "peak_force_top_N", "initial_stiffness_N_per_m",
              "n_fragments", "failed_interfaces", "steps", "dt_s"):
        assert two.summary[k] == pytest.approx(serial.summary[k], rel=1e-10), k
    assert two.summary["dt_constraint"] == serial.summary["dt_constraint"]
    assert two.summary["cohesive_law"] == serial.summary["cohesive_law"]
    # where each run's time went: the serial phases, and per phase the slowest rank's time
    assert set(serial.summary["phase_s"]) == {"tets", "interfaces", "platens", "contact",
                                              "integrate"}
    assert {"interior", "halo_wait", "gather", "integrate"} <= set(two.summary["phase_s"])
    assert two.summary["phase_s"]["interior"] > 0


def test_two_ranks_equal_one_rank_with_pair_mass_scaling(comm, repo_root):
    """Mass-scaled vertex clusters cut by the partition (fdem.inertia): the remote copies'
    forces enter each cluster's sum in global order, so the runs stay equal."""
    cfg = {**FRACTURE, "timestep": {"pair_mass_scaling": 0.25}}
    out = _runs(comm, repo_root, cfg)
    if out is None:
        return
    two, one, serial = out
    assert one.summary["n_fragments"] > 10
    assert serial.summary["dt_s"] == one.summary["dt_s"]
    _assert_equal_runs(two, one)
    np.testing.assert_array_equal(one.damage, serial.damage)
    np.testing.assert_allclose(one.curve["force_top_N"], serial.curve["force_top_N"],
                               rtol=0, atol=1e-10 * np.abs(serial.curve["force_top_N"]).max())


def test_two_ranks_equal_one_rank_real_grain_through_fracture(comm, repo_root):
    """An Ottawa-sand grain (SH coefficients → level-2 geodesic surface → gmsh tets)."""
    from hpcfdem.meshing.tets import mesh_surface
    from hpcfdem.shapes.io import read_surface

    anm = sorted((repo_root / "data" / "vcctl" / "Ottawa-sand").glob("*.dat"))
    if not anm:
        pytest.skip("no Ottawa-sand coefficient files in data/vcctl")
    # rank 0 meshes (a decomposed crush prepares the mesh on rank 0 and broadcasts it)
    tm = mesh_surface(read_surface(anm[0], anm_level=2)) if comm.Get_rank() == 0 else None
    out = _runs(comm, repo_root, FRACTURE, mesh=tm, serial=False)
    if out is None:
        return
    two, one, _ = out
    assert 300 < one.summary["tets"] < 3000
    assert one.summary["n_fragments"] > 10
    _assert_equal_runs(two, one)


def test_two_ranks_equal_one_rank_with_fragment_contact(comm, repo_root):
    out = _runs(comm, repo_root, CONTACT, max_steps=1100)
    if out is None:
        return
    two, one, serial = out
    on = one.summary["contact_on_step"]
    assert 0 <= on < 1100 - 100  # contact active for a good part of the run
    assert two.summary["contact_on_step"] == on
    assert two.summary["contact_bytes_sent"] > 0
    _assert_equal_runs(two, one)
    np.testing.assert_allclose(one.curve["force_top_N"], serial.curve["force_top_N"],
                               rtol=0, atol=1e-10 * np.abs(serial.curve["force_top_N"]).max())


def test_crush_cli_writes_serial_outputs_and_parallel_fields(comm, shared_tmp, repo_root,
                                                             capsys):
    import argparse
    import json

    import h5py

    from hpcfdem.cli.crush import run as crush_cli

    scene = shared_tmp / "scene.toml"
    mesh = repo_root / "data" / "bench" / "sphere_320.msh"
    if comm.Get_rank() == 0:
        scene.write_text('name = "dd"\n[platens]\nstep_displacement = 3e-8\n'
                         '[output]\nrecord_every = 20\nsnapshots = 3\n')
    comm.Barrier()
    out = shared_tmp / "out"
    args = argparse.Namespace(scene=str(scene), out=str(out), mesh=str(mesh), set=[],
                              max_steps=300)
    assert crush_cli(args) == 0
    if comm.Get_rank() != 0:
        return
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["ranks"] == 2 and line["steps"] == 300
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partition"]["edge_cut"] > 0
    assert len((out / "curve.csv").read_text().splitlines()) == 301
    assert (out / "fields.vtu").exists() and (out / "fields.xdmf").exists()
    snaps = sorted(out.glob("snapshot_*.vtu"))
    assert len(snaps) == 3  # the serial SnapshotHook's schedule: 3 over 300 steps
    import meshio

    m = meshio.read(snaps[-1])
    assert m.cells[0].data.shape == (summary["tets"], 4)
    with h5py.File(out / "fields.h5", "r") as h, h5py.File(out / "curve.h5", "r") as c:
        nodes = h["nodes"][...]
        assert nodes.shape == (4 * summary["tets"], 3) and np.isfinite(nodes).all()
        # every rank wrote its rows: no node left at the zero fill
        assert np.all(np.abs(nodes).sum(axis=1) > 0)
        t = summary["tets"]  # split numbering: node j·t + k is vertex j of tet k
        np.testing.assert_array_equal(h["tets"][...], np.arange(4)[None, :] * t
                                      + np.arange(t)[:, None])
        np.testing.assert_array_equal(h["damage"][...], c["damage"][...])
        np.testing.assert_array_equal(h["von_mises_peak"][...], c["von_mises_peak_Pa"][...])
        assert np.all(h["von_mises"][...] > 0)


@pytest.mark.parametrize("arm_all", [True, False])
def test_replicated_fragment_contact_equals_serial_across_the_partition(comm, repo_root,
                                                                     monkeypatch, arm_all):
    """A grain cut in two by failed interfaces, the upper piece pushed into the lower one:
    the contact forces of the 2-rank replicated contact equal the serial contact phase.

    The press puts nodes behind faces at detection, which the arming rule (contact module)
    does not push: ``arm_all`` lifts the rule (every pair armed) to compare forces; with
    the rule, both sides must arm the same pairs."""
    import hpcfdem.fdem.solver as solver_mod

    if arm_all:
        monkeypatch.setattr(solver_mod, "ARM_TOLERANCE", np.inf)
    from hpcfdem.fdem.decomposition.domain import build_domain
    from hpcfdem.fdem.decomposition.ranks import RankDecomposition
    from hpcfdem.fdem.scene import scene_from_dict
    from hpcfdem.fdem.solver import Stepper, prepare_mesh
    from hpcfdem.fdem.state import build_state
    from hpcfdem.meshing.cohesive import split_for_cohesion

    scene = scene_from_dict({})
    tm = prepare_mesh(scene, repo_root / "data" / "bench" / "sphere_320.msh")
    topo = split_for_cohesion(tm)

    def cut_state():
        gs = build_state(topo, scene.material, scene.cohesive, scene.platens)
        zc = gs.X[gs.tets][:, :, 2].mean(axis=1)
        up = zc > np.median(zc)
        cut = up[gs.iface_tets[:, 0]] != up[gs.iface_tets[:, 1]]
        gs.dmg[cut] = 1.0
        h = float(np.ptp(gs.X[:, 2]))
        move = np.tile(up, 4)  # node j·t + k belongs to tet k
        gs.x[move] += np.array([0.06, 0.035, -0.004]) * h  # slide half an edge, press
        return gs, int(cut.sum()), up

    def contact_only(st):
        st.contact_on = True
        st.contact_step = st.step_index = 0
        st.state.f[:] = 0.0
        st.contact_phase()
        return st

    gs, n_cut, up = cut_state()
    # the crack is the partition boundary: every contact pair has its node on one rank and
    # its face on the other (the hardest case for a ghost-less contact)
    part = up.astype(np.int64) % comm.Get_size()
    dom = build_domain(gs, topo, part, comm.Get_rank())
    st = contact_only(Stepper(dom.state, scene, tm, RankDecomposition(comm, dom)))
    f2 = st.decomposition.gather_nodes(st.state.f)
    e2 = st.global_ledger().contact_penalty
    mine = float(np.abs(st.state.f[: dom.n_owned]).max())
    loaded = comm.allgather(mine > 0)
    if comm.Get_rank() != 0:
        return
    ref = contact_only(Stepper(cut_state()[0], scene, tm))
    o2, o1 = np.argsort(st._keys), np.argsort(ref._keys)
    np.testing.assert_array_equal(st._keys[o2], ref._keys[o1])  # the same pairs ...
    np.testing.assert_array_equal(st._armed[o2], ref._armed[o1])  # ... armed alike
    assert n_cut > 20 and ref._cand[0].size > 0
    if arm_all:
        assert all(loaded)  # contact forces on the nodes of both ranks
        assert ref.ledger.contact_penalty > 0
    np.testing.assert_allclose(f2, ref.state.f, rtol=0,
                               atol=1e-12 * np.abs(ref.state.f).max())
    assert e2 == pytest.approx(ref.ledger.contact_penalty, rel=1e-12)


def test_a_bad_mesh_raises_on_every_rank(comm, shared_tmp):
    from hpcfdem.errors import HpcfdemError
    from hpcfdem.fdem.scene import scene_from_dict
    from hpcfdem.fdem.solver import crush

    with pytest.raises(HpcfdemError, match="nothing_here.msh"):
        crush(scene_from_dict({}), shared_tmp / "nothing_here.msh", comm=comm)
    comm.Barrier()  # every rank got here: none was left waiting


@pytest.mark.parametrize("frac", [0.0, 0.3, 0.6, 1.0])
def test_fragment_label_propagation_gives_the_serial_roots(comm, repo_root, frac):
    """Labels by propagation over halo interfaces = smallest tet id of each serial fragment,
    from one piece (nothing failed) to many (a random fraction of interfaces failed)."""
    from hpcfdem.fdem.decomposition.domain import build_domain
    from hpcfdem.fdem.decomposition.ranks import RankDecomposition
    from hpcfdem.fdem.fragments import fragment_labels
    from hpcfdem.fdem.scene import scene_from_dict
    from hpcfdem.fdem.solver import prepare_mesh
    from hpcfdem.fdem.state import build_state
    from hpcfdem.meshing.cohesive import split_for_cohesion
    from hpcfdem.parallel.partition import partition_tets

    scene = scene_from_dict({})
    tm = prepare_mesh(scene, repo_root / "data" / "bench" / "sphere_320.msh")
    topo = split_for_cohesion(tm)
    gs = build_state(topo, scene.material, scene.cohesive, scene.platens)
    rng = np.random.default_rng(11)
    gs.dmg[rng.random(gs.n_interfaces) < frac] = 1.0
    lab = fragment_labels(gs.n_tets, gs.iface_tets, gs.dmg)
    roots = np.full(lab.max() + 1, gs.n_tets)
    np.minimum.at(roots, lab, np.arange(gs.n_tets))
    part, _ = partition_tets(gs.n_tets, gs.iface_tets, comm.Get_size())
    dec = RankDecomposition(comm, build_domain(gs, topo, part, comm.Get_rank()))
    got = dec.gather_tets(dec.fragment_roots())
    dec.free()
    if comm.Get_rank() == 0:
        np.testing.assert_array_equal(got, roots[lab])
        n_frag = np.unique(got).size
        assert n_frag == {0.0: 1, 1.0: gs.n_tets}.get(frac, n_frag) and n_frag >= 1

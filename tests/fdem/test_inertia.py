"""Selective mass scaling of the vertex-copy modes (fdem.inertia): the modified force is
M_c M⁻¹ f on every cluster, the energies are those of M_c, and a scaled crush keeps its
energy balance at a larger step."""

from __future__ import annotations

import numpy as np
import pytest

from hpcfdem.fdem.inertia import scaled_inertia_forces
from hpcfdem.fdem.scene import load_scene
from hpcfdem.fdem.solver import build_stepper, run


def _clusters():
    """7 nodes: clusters {0, 2, 5} (β 3), {1, 4} (β 0.5); nodes 3 and 6 unscaled."""
    node_cluster = np.array([0, 1, 0, -1, 1, 0, -1])
    beta = np.array([3.0, 0.5])
    mass = np.array([1.0, 2.0, 0.5, 1.5, 3.0, 0.25, 1.0])
    cmass = np.array([mass[[0, 2, 5]].sum(), mass[[1, 4]].sum()])
    return node_cluster, beta, mass, cmass


def _apply(f, fr, mass, node_cluster, beta, cmass, P, split=None, split_ids=None,
           ptr=None, rows=None, dt=1e-3):
    nc = beta.size
    if split is None:
        split, split_ids = np.zeros(nc, bool), np.zeros(0, np.int64)
        ptr, rows = np.zeros(1, np.int64), np.zeros(0, np.int64)
    return scaled_inertia_forces(f, fr, mass, node_cluster, beta, cmass, np.ones(nc, bool),
                                 P, split, split_ids, ptr, rows, np.zeros((nc, 3)), dt, 0.0)


def _mc(mass, node_cluster, beta, cmass):
    """The scaled mass matrix M_c (n, n)."""
    M = np.diag(mass.copy())
    for q in range(beta.size):
        c = np.flatnonzero(node_cluster == q)
        M[np.ix_(c, c)] += beta[q] * (np.diag(mass[c]) - np.outer(mass[c], mass[c]) / cmass[q])
    return M


def test_scaled_force_is_the_scaled_mass_matrix_acceleration():
    node_cluster, beta, mass, cmass = _clusters()
    rng = np.random.default_rng(3)
    f = rng.normal(size=(3, 7))
    v = rng.normal(size=(3, 7))
    P = np.zeros((2, 3))
    for q in range(2):
        c = node_cluster == q
        P[q] = (mass[c] * v[:, c]).sum(axis=1)
    P0 = P.copy()
    ft = f.copy()
    dt = 1e-3
    dke, ddd = _apply(ft, np.zeros((0, 3)), mass, node_cluster, beta, cmass, P, dt=dt)
    Mc = _mc(mass, node_cluster, beta, cmass)
    acc = np.linalg.solve(Mc, f.T)  # (7, 3)
    np.testing.assert_allclose(ft.T / mass[:, None], acc, rtol=1e-12, atol=1e-12)
    # the cluster force is kept, the unscaled nodes are untouched
    for q in range(2):
        c = node_cluster == q
        np.testing.assert_allclose(ft[:, c].sum(axis=1), f[:, c].sum(axis=1), rtol=1e-12)
    np.testing.assert_array_equal(ft[:, [3, 6]], f[:, [3, 6]])
    # kinetic energy at the integer step: the leapfrog's (1 + β) m weights plus the
    # kernel's momentum term is ½ v⁻ᵀ M_c v⁺; the momenta are carried over
    vp = v + dt * acc.T
    kw = mass * (1.0 + np.where(node_cluster >= 0, beta[node_cluster], 0.0))
    ke_weighted = 0.5 * (kw * (v * vp).sum(axis=0)).sum()
    ke_mc = 0.5 * np.einsum("di,ij,dj->", v, Mc, vp)
    assert ke_weighted + dke == pytest.approx(ke_mc, rel=1e-12)
    assert ddd == 0.0
    for q in range(2):
        c = node_cluster == q
        np.testing.assert_allclose(P[q], P0[q] + dt * f[:, c].sum(axis=1), rtol=1e-12)


def test_rigid_motion_of_a_cluster_is_not_scaled():
    node_cluster, beta, mass, cmass = _clusters()
    a = np.array([1.0, -2.0, 0.5])
    f = a[:, None] * mass[None, :]
    ft = f.copy()
    _apply(ft, np.zeros((0, 3)), mass, node_cluster, beta, cmass, np.zeros((2, 3)))
    np.testing.assert_allclose(ft, f, rtol=1e-13)


def test_remote_copies_enter_the_cluster_sum_in_the_serial_order():
    """Both clusters split over two processes: A holds nodes 0, 1, 2 and receives the
    forces of 4 and 5; its copies come out bit for bit as on one process."""
    node_cluster, beta, mass, cmass = _clusters()
    rng = np.random.default_rng(5)
    f = rng.normal(size=(3, 7))
    whole = f.copy()
    _apply(whole, np.zeros((0, 3)), mass, node_cluster, beta, cmass, np.zeros((2, 3)))
    fa = np.ascontiguousarray(f[:, [0, 1, 2]])
    fr = np.ascontiguousarray(f[:, [5, 4]].T)  # remote entries 0 (node 5) and 1 (node 4)
    split = np.ones(2, bool)
    split_ids = np.array([0, 1])
    ptr = np.array([0, 3, 5])
    rows = np.array([0, 2, -1, 1, -2])  # every copy in ascending global id
    _apply(fa, fr, mass[[0, 1, 2]], node_cluster[[0, 1, 2]], beta, cmass, np.zeros((2, 3)),
           split, split_ids, ptr, rows)
    np.testing.assert_array_equal(fa, whole[:, [0, 1, 2]])


@pytest.mark.parametrize("share", [0.25])
def test_scaled_crush_keeps_its_energy_balance_at_a_larger_step(repo_root, share):
    mesh = repo_root / "data/bench/sphere_320.msh"
    base = ["platens.velocity=2.0", "platens.max_displacement=6e-6", "output.snapshots=0"]
    plain = build_stepper(load_scene(None, base), mesh)
    scaled = build_stepper(load_scene(None, base + [f"timestep.pair_mass_scaling={share}"]),
                           mesh)
    assert scaled.dt > 1.5 * plain.dt
    assert scaled.dt_info.components["mass_scaling"] == "pairs"
    res = run(scaled)
    s = res.summary
    assert s["status"] == "ok"
    assert abs(s["energy_balance_error"]) < 0.01
    assert s["peak_force_N"] > 5.0

"""The computed time step: the tet bound holds, the constraint is named, users only lower."""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

from hpcfdem.fdem.inertia import pair_mode_scaling
from hpcfdem.fdem.scene import Cohesive, Material, Platens
from hpcfdem.fdem.state import build_state
from hpcfdem.fdem.timestep import lame, stable_time_step, tet_omega
from hpcfdem.meshing.cohesive import conforming_topology, split_for_cohesion
from hpcfdem.meshing.tets import TetMesh, read_tet_mesh


def _tet_stiffness(X, lam, mu):
    """The 12×12 stiffness of a linear tet with nodes X (4, 3), and its volume."""
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[range(3), range(3)] += 2 * mu
    D[range(3, 6), range(3, 6)] = mu
    Dm = (X[1:] - X[0]).T
    V = np.linalg.det(Dm) / 6
    G = np.zeros((4, 3))
    G[1:] = np.linalg.inv(Dm)
    G[0] = -G[1:].sum(0)
    B = np.zeros((6, 12))
    for a in range(4):
        gx, gy, gz = G[a]
        B[0, 3 * a], B[1, 3 * a + 1], B[2, 3 * a + 2] = gx, gy, gz
        B[3, 3 * a + 1], B[3, 3 * a + 2] = gz, gy
        B[4, 3 * a], B[4, 3 * a + 2] = gz, gx
        B[5, 3 * a], B[5, 3 * a + 1] = gy, gx
    return V * B.T @ D @ B, V


def _exact_tet_omega(X, rho, lam, mu):
    """Highest eigenfrequency of a lumped-mass linear CST tet (12×12)."""
    K, V = _tet_stiffness(X, lam, mu)
    return np.sqrt(np.linalg.eigvalsh(K / (rho * V / 4)).max())


def test_tet_frequency_bound_holds_on_a_mesh(repo_root):
    mat = Material()
    lam, mu = lame(mat)
    mesh = read_tet_mesh(repo_root / "data/bench/sphere_1280.msh")
    st = build_state(conforming_topology(mesh), mat, Cohesive(enabled=False), Platens())
    bound = tet_omega(st, mat)
    for k in range(0, st.n_tets, 11):
        assert _exact_tet_omega(st.X[st.tets[k]], mat.rho, lam, mu) <= bound[k]


def test_interfaces_set_the_step_of_the_cohesive_sphere(repo_root):
    mat = Material()
    mesh = read_tet_mesh(repo_root / "data/bench/sphere_320.msh")
    st_c = build_state(split_for_cohesion(mesh), mat, Cohesive(), Platens())
    st_e = build_state(conforming_topology(mesh), mat, Cohesive(enabled=False), Platens())
    info_c = stable_time_step(st_c, mat, 0.05, 0.5)
    info_e = stable_time_step(st_e, mat, 0.05, 0.5)
    assert info_c.constraint == "interfaces"
    assert info_e.constraint in ("tets", "platen contact")
    assert info_c.dt < info_e.dt
    # damping lowers the stable step; a user may lower but never raise it
    assert stable_time_step(st_c, mat, 0.0, 0.5).dt > info_c.dt
    low = stable_time_step(st_c, mat, 0.05, 0.5, user_dt=info_c.dt / 3)
    assert low.dt == info_c.dt / 3 and low.constraint == "user"
    high = stable_time_step(st_c, mat, 0.05, 0.5, user_dt=info_c.dt * 3)
    assert high.dt == info_c.dt


def _cube_mesh(h=1e-4):
    """A cube of side h in six Kuhn tets (8 nodes), positively oriented."""
    P = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float) * h
    tets = []
    for path in ((1, 2, 4), (1, 4, 2), (2, 1, 4), (2, 4, 1), (4, 1, 2), (4, 2, 1)):
        v = [0, path[0], path[0] + path[1], 7]
        tets.append(v)
    tets = np.array(tets)
    for k in range(len(tets)):
        a, b, c, d = P[tets[k]]
        if np.linalg.det(np.stack([b - a, c - a, d - a], axis=1)) < 0:
            tets[k, [1, 2]] = tets[k, [2, 1]]
    return TetMesh(P, tets, np.zeros((0, 3), np.int64))


def _split_system(st, lam, mu, kp):
    """Stiffness of the split grain (tets, isotropic interface springs K A/3 per node
    pair, the platen penalty on every z row) and its lumped masses, (3n, 3n), (n,)."""
    n = st.n_nodes
    K = np.zeros((3 * n, 3 * n))
    for k in range(st.n_tets):
        ke, _ = _tet_stiffness(st.X[st.tets[k]], lam, mu)
        dof = (3 * st.tets[k][:, None] + np.arange(3)).ravel()
        K[np.ix_(dof, dof)] += ke
    k_pair = st.stiff * st.area / 3.0
    for i in range(st.n_interfaces):
        for j in range(3):
            a, b = st.iface[i, j], st.iface[i, 3 + j]
            for d in range(3):
                K[3 * a + d, 3 * a + d] += k_pair[i]
                K[3 * b + d, 3 * b + d] += k_pair[i]
                K[3 * a + d, 3 * b + d] -= k_pair[i]
                K[3 * b + d, 3 * a + d] -= k_pair[i]
    K[2::3, 2::3] += np.diag(kp)
    return K


def test_pair_mass_scaling_bound_holds_and_raises_the_step():
    """The exact highest frequency of a split cube against the scaled mass matrix M_c of
    fdem.inertia stays under the bound of the computed step, which is several times
    that of the unscaled grain."""
    mat = Material()
    lam, mu = lame(mat)
    st = build_state(split_for_cohesion(_cube_mesh()), mat, Cohesive(), Platens())
    K = _split_system(st, lam, mu, st.kp)
    m3 = np.repeat(st.mass, 3)
    w_plain = np.sqrt(eigh(K, np.diag(m3), eigvals_only=True).max())
    info_plain = stable_time_step(st, mat, 0.0, 1.0)
    assert w_plain <= info_plain.omega_max
    for name, a in pair_mode_scaling(st, mat, 0.25).items():
        setattr(st, name, a)
    assert st.beta.max() > 1.0
    Mc = np.diag(m3 * (1.0 + np.repeat(st.beta, 3)))
    for o in np.unique(st.orig):
        c = np.flatnonzero(st.orig == o)
        for d in range(3):
            dof = 3 * c + d
            Mc[np.ix_(dof, dof)] -= st.beta[c[0]] * np.outer(st.mass[c], st.mass[c]) / \
                st.cmass[c[0]]
    w_scaled = np.sqrt(eigh(K, Mc, eigvals_only=True).max())
    info = stable_time_step(st, mat, 0.0, 1.0)
    assert w_scaled <= info.omega_max
    assert info.dt > 1.5 * info_plain.dt
    assert w_scaled < w_plain / 1.5
    assert info.components["mass_scaling"] == "pairs"

r"""An independent static reference for the platen tests: small-strain linear elasticity on
the same tet mesh, 4-node (T4) or 10-node (T10) tets, frictionless rigid platens.

The explicit solver is checked against this where an analytic answer does not separate
the discretisation error from the solver's own (Hertz on a faceted sphere, see
docs/physics.md "Hertz on the 5120 sphere"): the same mesh solved statically and
implicitly, with a different element order, tells which part of a deviation is the
mesh and which the element.

Method
------
* K assembled from element matrices: T4 one point, T10 the 4-point Gauss rule (exact for
  the quadratic products of T10 gradients); T10 midside nodes at the edge midpoints, or
  (``project_radius``) the midside nodes of surface edges moved radially to the mean
  radius of their end nodes (the curved sphere surface instead of its chords).
* Platens at z = z_max − D/2 and z_min + D/2 (the grain centred between them, D the total
  travel). Active set: nodes beyond a platen get u_z prescribed to the platen plane
  (frictionless: u_x, u_y free); nodes whose reaction pulls are released, nodes that
  penetrate are added, until the set repeats.
* Rigid-body modes (x, y translation, rotation about z) are held by a spring of 1e-9 × the
  mean diagonal of K on every dof (its force is below 1e-8 of the platen force).
* Solved by conjugate gradients with a smoothed-aggregation AMG preconditioner (pyamg)
  given the six rigid-body modes, relative residual 1e-11.

Public
------
quadratic_tets(points, tets, boundary=None, project_radius=False) -> (points10, tets10)
stiffness_matrix(points, tets, E, nu) -> scipy CSR (3n, 3n) [N/m]
platen_forces_static(points, tets, E, nu, travels) -> forces (m,) [N], contact node counts
"""

from __future__ import annotations

import numpy as np

# T10 local edge order: midside node 4 + e sits on edge _EDGES[e]
_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))
_DL = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def quadratic_tets(points: np.ndarray, tets: np.ndarray, boundary: np.ndarray | None = None,
                   project_radius: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """10-node tets from 4-node ones.

    Parameters
    ----------
    points : (n, 3) [m];  tets : (t, 4) int
    boundary : (b, 3) surface triangles (needed with ``project_radius``)
    project_radius : move surface-edge midside nodes radially (from the origin) to the mean
        radius of the edge's end nodes (for a sphere centred at the origin)

    Returns
    -------
    points10 : (n + e, 3) [m] (the n corner nodes first);  tets10 : (t, 10) int64, corners
    then the midside nodes of edges (01, 12, 02, 03, 13, 23)
    """
    n = points.shape[0]
    ends = np.concatenate([np.sort(tets[:, list(p)], axis=1) for p in _EDGES])
    edges, inv = np.unique(ends, axis=0, return_inverse=True)
    inv = inv.reshape(len(_EDGES), -1).T
    mid = 0.5 * (points[edges[:, 0]] + points[edges[:, 1]])
    if project_radius:
        if boundary is None:
            raise ValueError("project_radius needs the boundary triangles")
        bends = np.unique(np.concatenate([np.sort(boundary[:, list(p)], axis=1)
                                          for p in ((0, 1), (1, 2), (0, 2))]), axis=0)
        key = edges[:, 0] * n + edges[:, 1]
        on_surface = np.isin(key, bends[:, 0] * n + bends[:, 1])
        r_end = 0.5 * (np.linalg.norm(points[edges[on_surface, 0]], axis=1)
                       + np.linalg.norm(points[edges[on_surface, 1]], axis=1))
        mid[on_surface] *= (r_end / np.linalg.norm(mid[on_surface], axis=1))[:, None]
    return np.vstack([points, mid]), np.hstack([tets, n + inv]).astype(np.int64)


def _quadrature(nodes_per_tet: int):
    """Shape-function gradients in the reference tet at each point (q, k, 3) and weights."""
    if nodes_per_tet == 4:
        return _DL[None], np.array([1.0 / 6.0])
    a, b = 0.5854101966249685, 0.1381966011250105
    grads = []
    for r, s, t in ((b, b, b), (a, b, b), (b, a, b), (b, b, a)):
        lam = (1.0 - r - s - t, r, s, t)
        g = np.zeros((10, 3))
        for i in range(4):
            g[i] = (4.0 * lam[i] - 1.0) * _DL[i]
        for e, (i, j) in enumerate(_EDGES):
            g[4 + e] = 4.0 * (lam[i] * _DL[j] + lam[j] * _DL[i])
        grads.append(g)
    return np.array(grads), np.full(4, 1.0 / 24.0)


def stiffness_matrix(points: np.ndarray, tets: np.ndarray, E: float, nu: float):
    """Small-strain linear-elastic stiffness of T4 (t, 4) or T10 (t, 10) tets.

    Returns a scipy CSR matrix (3n, 3n) [N/m], dof 3·node + component. Raises ValueError on
    a tet with non-positive Jacobian at a quadrature point.
    """
    import scipy.sparse as sp

    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    C = np.zeros((6, 6))
    C[:3, :3] = lam
    C[range(3), range(3)] += 2 * mu
    C[3:, 3:] = mu * np.eye(3)
    nt, nk = tets.shape
    grads, weights = _quadrature(nk)
    xe = points[tets]
    ke = np.zeros((nt, 3 * nk, 3 * nk))
    for g, w in zip(grads, weights, strict=True):
        jac = np.einsum("tka,kb->tab", xe, g)
        det = np.linalg.det(jac)
        if det.min() <= 0:
            raise ValueError(f"tet {int(np.argmin(det))}: Jacobian {det.min():.3g} ≤ 0")
        dn = np.einsum("kb,tba->tka", g, np.linalg.inv(jac))
        B = np.zeros((nt, 6, 3 * nk))
        for a in range(3):
            B[:, a, a::3] = dn[:, :, a]
        B[:, 3, 1::3], B[:, 3, 2::3] = dn[:, :, 2], dn[:, :, 1]
        B[:, 4, 0::3], B[:, 4, 2::3] = dn[:, :, 2], dn[:, :, 0]
        B[:, 5, 0::3], B[:, 5, 1::3] = dn[:, :, 1], dn[:, :, 0]
        ke += np.einsum("tji,jk,tkl->til", B, C, B) * (w * det)[:, None, None]
    dof = (3 * tets[:, :, None] + np.arange(3)).reshape(nt, -1)
    rows = np.repeat(dof, 3 * nk, axis=1).ravel()
    cols = np.tile(dof, (1, 3 * nk)).ravel()
    n = 3 * points.shape[0]
    return sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(n, n))


def _rigid_modes(points: np.ndarray) -> np.ndarray:
    n = points.shape[0]
    b = np.zeros((3 * n, 6))
    for a in range(3):
        b[a::3, a] = 1.0
    x, y, z = points.T
    b[0::3, 3], b[1::3, 3] = -y, x
    b[1::3, 4], b[2::3, 4] = -z, y
    b[0::3, 5], b[2::3, 5] = z, -x
    return b


def platen_forces_static(points: np.ndarray, tets: np.ndarray, E: float, nu: float,
                         travels, max_iter: int = 30):
    """Platen force at each total travel D between frictionless rigid platens.

    Parameters
    ----------
    points : (n, 3) [m];  tets : (t, 4) or (t, 10) int
    E [Pa], nu : isotropic linear elasticity (small strain)
    travels : (m,) total platen travels D [m] (each platen moves D/2 towards the centre)

    Returns
    -------
    forces : (m,) mean of the two platen forces [N] (≥ 0);  contacts : (m, 2) int, nodes in
    contact with the top and bottom platen
    """
    import pyamg

    K = stiffness_matrix(points, tets, E, nu)
    n = points.shape[0]
    K = (K + K.diagonal().mean() * 1e-9 * _eye(3 * n)).tocsr()
    rbm = _rigid_modes(points)
    z = points[:, 2]
    z_top0, z_bot0 = float(z.max()), float(z.min())
    forces, contacts = [], []
    u = np.zeros(3 * n)
    for D in np.asarray(travels, float):
        zt, zb = z_top0 - 0.5 * D, z_bot0 + 0.5 * D
        top, bot = np.flatnonzero(z > zt), np.flatnonzero(z < zb)
        for _ in range(max_iter):
            fixed = np.concatenate([3 * top + 2, 3 * bot + 2])
            free = np.setdiff1d(np.arange(3 * n), fixed)
            u[fixed] = np.concatenate([zt - z[top], zb - z[bot]])
            kff = K[free][:, free].tocsr()
            ml = pyamg.smoothed_aggregation_solver(kff, B=rbm[free], max_coarse=2000)
            u[free] = ml.solve(-(K[free][:, fixed] @ u[fixed]), x0=u[free], tol=1e-11,
                               accel="cg", maxiter=3000)
            r = K @ u
            zz = z + u[2::3]
            new_top = np.union1d(top[r[3 * top + 2] < 0], np.flatnonzero(zz > zt + 1e-15))
            new_bot = np.union1d(bot[r[3 * bot + 2] > 0], np.flatnonzero(zz < zb - 1e-15))
            if np.array_equal(new_top, top) and np.array_equal(new_bot, bot):
                break
            top, bot = new_top, new_bot
        else:
            raise RuntimeError(f"D = {D:g} m: contact set did not settle in {max_iter} passes")
        forces.append(0.5 * (-r[3 * top + 2].sum() + r[3 * bot + 2].sum()))
        contacts.append((top.size, bot.size))
    return np.array(forces), np.array(contacts, dtype=np.int64)


def _eye(n: int):
    import scipy.sparse as sp

    return sp.identity(n, format="csr")


def main(argv=None) -> int:
    """``python -m hpcfdem.fdem.static_reference MESH [--order 2] [--project-radius]``:
    the mesh normalised as a crush scene's grain (1 mm equivalent sphere, centred), the
    study's quartz, the Hertz ratio F/F_H per travel and C/C_H over 5–15 µm."""
    import argparse

    from .scene import load_scene
    from .solver import prepare_mesh

    ap = argparse.ArgumentParser(prog="python -m hpcfdem.fdem.static_reference")
    ap.add_argument("mesh")
    ap.add_argument("--order", type=int, choices=(1, 2), default=1)
    ap.add_argument("--project-radius", action="store_true")
    ap.add_argument("--travels-um", default="2.5,5,7.5,10,12.5,15,20")
    a = ap.parse_args(argv)
    sc = load_scene(None, ["cohesive.enabled=false"])
    tm = prepare_mesh(sc, a.mesh)
    pts = tm.points - 0.5 * (tm.points.max(axis=0) + tm.points.min(axis=0))
    tets = tm.tets
    if a.order == 2:
        pts, tets = quadratic_tets(pts, tets, tm.boundary, a.project_radius)
    d = np.array([float(s) for s in a.travels_um.split(",")]) * 1e-6
    m = sc.material
    r = 0.5 * (sc.grain.equivalent_diameter or float(np.ptp(pts[:, 2])))
    c_h = np.sqrt(2.0) / 3.0 * m.E / (1 - m.nu**2) * np.sqrt(r)
    f, nc = platen_forces_static(pts, tets, m.E, m.nu, d)
    for di, fi, ci in zip(d, f, nc, strict=True):
        print(f"D = {di * 1e6:5.1f} um  F = {fi:8.3f} N  F/F_H = {fi / (c_h * di**1.5):.4f}  "
              f"contact nodes {ci[0]}/{ci[1]}")
    sel = (d >= 5e-6) & (d <= 15e-6)
    if sel.any():
        g = d[sel] ** 1.5
        print(f"C/C_H over 5-15 um: {(g @ f[sel]) / (g @ g) / c_h:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

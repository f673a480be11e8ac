"""The simulation state: flat arrays in one small object the solver unpacks.

Public
------
State                                  every array of a run (dataclass, mutable arrays)
build_state(topo, material, cohesive, platens)   CohesiveTopology + parameters → State
reference_geometry(X, nt)              (bmat (t, 9), vol (t,)) from reference positions
interface_geometry(X, iface, vol, iface_tets)   areas, local heights, edge frames
state_bytes(state)                     memory held by the arrays [bytes]
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..errors import MeshError
from ..meshing.cohesive import CohesiveTopology
from .cohesive_law import check_softening, penalty_stiffness


@dataclass
class State:
    """Flat arrays of one grain (split nodes: node j·t + k is vertex j of tet k).

    Nodes (n = 4t split, or the mesh's nodes if shared): x, v, f (n, 3) [m, m/s, N],
    stored component-major (Fortran order: ``x.T`` is the C-contiguous (3, n) array the
    step kernels of :mod:`hpcfdem.fdem.kernels_tets` stream; enforced on construction);
    X (n, 3) reference [m]; mass, inv_m (n,); orig (n,) unsplit node id.
    Tets: tets (t, 4) node ids; shared (nodes shared between tets: elastic scene);
    bmat (t, 9) D_m⁻¹ [1/m] (Fortran order too: ``bmat.T`` is (9, t) C); vol (t,) V₀ [m³].
    Interfaces: iface (i, 6), iface_tets (i, 2), area (i,) [m²], stiff (i,) [Pa/m],
    frame_w (i, 2) the face's frame weights (T1 = w1 E + w2 G, pair_law.convected_frame),
    dmg (i, 3),
    slip (i, 3, 3) pair history: friction slip (t1, t2) [m] and the left flag of a failed
    pair (pair_law.pair_law_values), ids (i,) the serial interface list.
    Surface: surface (b, 3) faces, surface_tet (b,), snodes (s,) the nodes of boundary faces.
    Platens: kp (n,) penalty of every node [N/m] (any node may reach a platen: every copy
    of a split surface vertex, the nodes of crack faces), ut (n, 2) [m] friction springs.
    Platens: z_bot, z_top [m] (current planes).
    Mass scaling of the vertex-copy modes (:mod:`hpcfdem.fdem.inertia`): beta (n,) β of
    the node's cluster (0: none), cmass (n,) the cluster's mass M [kg]; the stable-step
    bounds w_platen (n,) of the platen penalty [rad²/s²] (k_p/m unscaled) and
    contact_inv_m (n,) of a unit contact penalty [1/kg] (1/m unscaled).
    """

    x: np.ndarray
    v: np.ndarray
    f: np.ndarray
    X: np.ndarray
    mass: np.ndarray
    inv_m: np.ndarray
    orig: np.ndarray
    tets: np.ndarray
    shared: bool
    bmat: np.ndarray
    vol: np.ndarray
    iface: np.ndarray
    iface_tets: np.ndarray
    area: np.ndarray
    stiff: np.ndarray
    frame_w: np.ndarray
    dmg: np.ndarray
    slip: np.ndarray
    ids: np.ndarray
    surface: np.ndarray
    surface_tet: np.ndarray
    snodes: np.ndarray
    kp: np.ndarray
    ut: np.ndarray
    z_bot: float
    z_top: float
    beta: np.ndarray | None = None
    cmass: np.ndarray | None = None
    w_platen: np.ndarray | None = None
    contact_inv_m: np.ndarray | None = None

    def __post_init__(self):
        # without mass scaling (inertia.pair_mode_scaling sets these): the lumped bounds
        if self.beta is None:
            self.beta = np.zeros(self.mass.shape[0])
        if self.cmass is None:
            self.cmass = self.mass.copy()
        if self.w_platen is None:
            self.w_platen = self.kp / self.mass
        if self.contact_inv_m is None:
            self.contact_inv_m = 1.0 / self.mass
        for name in ("x", "v", "f", "bmat"):
            a = getattr(self, name)
            if not a.flags.f_contiguous:
                setattr(self, name, np.asfortranarray(a))

    @property
    def n_tets(self) -> int:
        return int(self.vol.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_interfaces(self) -> int:
        return int(self.iface.shape[0])


def reference_geometry(X: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse edge matrices B = D_m⁻¹ (t, 9) row-major and volumes V₀ = det D_m / 6 (t,).

    D_m = [X1−X0, X2−X0, X3−X0] (columns) of each tet's nodes tets[k].
    """
    nt = tets.shape[0]
    Xt = X[tets]
    Dm = np.stack([Xt[:, k] - Xt[:, 0] for k in (1, 2, 3)], axis=2)  # (t, 3, 3) columns
    det = np.linalg.det(Dm)
    if np.any(det <= 0):
        raise MeshError(f"{int((det <= 0).sum())} tets with non-positive volume")
    B = np.linalg.inv(Dm)
    return np.ascontiguousarray(B.reshape(nt, 9)), det / 6.0


def frame_weights(X: np.ndarray, iface: np.ndarray) -> np.ndarray:
    """(w1, w2) per interface (i, 2): the reference shear direction T1 (global x projected on
    the face, global z where |n·x| ≥ 0.99) in the face's edges, T1 = w1 E + w2 G with
    E = X1 − X0, G = X2 − X0 of side A's nodes (X (n, 3) [m], iface (i, 6))."""
    a = X[iface[:, :3]]
    e1 = a[:, 1] - a[:, 0]
    e2 = a[:, 2] - a[:, 0]
    nvec = np.cross(e1, e2)
    n = nvec / np.linalg.norm(nvec, axis=1)[:, None]
    ref = np.zeros_like(n)
    ref[:, 0] = 1.0
    near = np.abs(n[:, 0]) >= 0.99
    ref[near] = [0.0, 0.0, 1.0]
    t1 = ref - np.einsum("ij,ij->i", ref, n)[:, None] * n
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    # T1 = w1 E + w2 G: the 2 × 2 Gram system of the edges (T1 lies in their plane)
    ee = np.einsum("ij,ij->i", e1, e1)
    eg = np.einsum("ij,ij->i", e1, e2)
    gg = np.einsum("ij,ij->i", e2, e2)
    te = np.einsum("ij,ij->i", t1, e1)
    tg = np.einsum("ij,ij->i", t1, e2)
    det = ee * gg - eg * eg
    cs = np.stack([(te * gg - tg * eg) / det, (tg * ee - te * eg) / det], axis=1)
    return np.ascontiguousarray(cs)


def interface_geometry(X, iface, vol, iface_tets):
    """Reference areas (i,), local height h_local (i,) and frame weights (i, 2).

    h_local = ½(h_A + h_B) with h = 3V/A the height of each tet over the shared face.
    Frame weights (w1, w2): the reference shear direction T1 (global x projected on the
    face, global z where |n·x| ≥ 0.99) in the face's edges, T1 = w1 E + w2 G with
    E = X1 − X0, G = X2 − X0 (side A's nodes; at the reference the mid-plane is the face):
    the kernels carry T1 with the face as t1 ∝ w1 e + w2 g (pair_law.convected_frame).
    """
    a = X[iface[:, :3]]
    e1 = a[:, 1] - a[:, 0]
    e2 = a[:, 2] - a[:, 0]
    nvec = np.cross(e1, e2)
    nn = np.linalg.norm(nvec, axis=1)
    area = 0.5 * nn
    cs = frame_weights(X, iface)
    h = 3.0 * vol[iface_tets] / area[:, None]
    return area, h.mean(axis=1), np.ascontiguousarray(cs)


def platen_penalty(X, tets, vol, surface, surface_tet, E, factor):
    """Boundary-face node ids (s,) and the platen penalty of every node (n,) [N/m].

    k = factor·E·A_node/h_node: on the nodes of boundary faces A_node is a third of their
    faces' area and h_node the mean height of their tets over those faces; on any other
    node (a copy of a surface vertex in a tet without a boundary face there, or a node
    that a crack will expose) a third of the mean face area of its tet over that tet's
    height over it, 3V/A: the penalty of the face it would touch the platen with.
    """
    snodes, k_s = _surface_node_penalty(X, surface, surface_tet, vol, E, factor)
    xt = X[tets]
    a_f = np.zeros(tets.shape[0])
    for a, b, c in ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)):
        a_f += 0.25 * 0.5 * np.linalg.norm(np.cross(xt[:, b] - xt[:, a], xt[:, c] - xt[:, a]),
                                           axis=1)
    k_t = factor * E * (a_f / 3.0) / (3.0 * vol / a_f)
    kp = np.zeros(X.shape[0])
    np.maximum.at(kp, tets.ravel(), np.repeat(k_t, 4))
    kp[snodes] = k_s
    return snodes, kp


def _surface_node_penalty(X, surface, surface_tet, vol, E, factor):
    """Surface node ids (s,) and platen penalty k = factor·E·A_node/h_node (s,)."""
    a = X[surface]
    area = 0.5 * np.linalg.norm(np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]), axis=1)
    h = 3.0 * vol[surface_tet] / area
    nodes = np.unique(surface)
    pos = np.searchsorted(nodes, surface)
    a_node = np.zeros(nodes.size)
    hk = np.zeros(nodes.size)
    cnt = np.zeros(nodes.size)
    for j in range(3):
        np.add.at(a_node, pos[:, j], area / 3.0)
        np.add.at(hk, pos[:, j], h)
        np.add.at(cnt, pos[:, j], 1.0)
    return nodes.astype(np.int64), factor * E * a_node / (hk / cnt)


def build_state(topo: CohesiveTopology, material, cohesive, platens) -> State:
    """Assemble the :class:`State` of a split mesh.

    Lumped masses ρV/4 per node; interfaces only if ``cohesive.enabled``; platens start
    touching the grain (z_bot = min z, z_top = max z of the nodes).
    """
    X = np.ascontiguousarray(topo.X, np.float64)
    tets = np.ascontiguousarray(topo.tets, np.int64)
    bmat, vol = reference_geometry(X, tets)
    mass = np.zeros(X.shape[0])
    np.add.at(mass, tets.ravel(), np.repeat(material.rho * vol / 4.0, 4))
    if cohesive.enabled and topo.n_interfaces:
        iface = topo.iface.astype(np.int64)
        iface_tets = topo.iface_tets.astype(np.int64)
        area, h_local, cs = interface_geometry(X, iface, vol, iface_tets)
        stiff = penalty_stiffness(material.E, h_local, cohesive.penalty_alpha)
        check_softening(stiff, cohesive)
    else:
        iface = np.zeros((0, 6), np.int64)
        iface_tets = np.zeros((0, 2), np.int64)
        area = np.zeros(0)
        stiff = np.zeros(0)
        cs = np.zeros((0, 2))
    snodes, kp = platen_penalty(X, tets, vol, topo.surface, topo.surface_tet, material.E,
                                       platens.penalty_factor)
    return State(
        x=np.array(X, order="F"), v=np.zeros(X.shape, order="F"), f=np.zeros(X.shape, order="F"),
        X=X, mass=mass,
        inv_m=1.0 / mass, orig=topo.orig.astype(np.int64), tets=tets, shared=not topo.split,
        bmat=np.asfortranarray(bmat), vol=vol,
        iface=iface, iface_tets=iface_tets, area=area, stiff=stiff, frame_w=cs,
        dmg=np.zeros((iface.shape[0], 3)), slip=np.zeros((iface.shape[0], 3, 3)),
        ids=np.arange(iface.shape[0], dtype=np.int64),
        surface=topo.surface.astype(np.int64), surface_tet=topo.surface_tet.astype(np.int64),
        snodes=snodes, kp=kp, ut=np.zeros((X.shape[0], 2)),
        z_bot=float(X[:, 2].min()), z_top=float(X[:, 2].max()),
    )


def state_bytes(state: State) -> int:
    """Bytes held by the state's arrays."""
    return int(sum(getattr(state, f.name).nbytes for f in fields(state)
                   if isinstance(getattr(state, f.name), np.ndarray)))

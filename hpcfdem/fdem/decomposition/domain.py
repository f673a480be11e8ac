"""The local share of one grain on one rank: a :class:`~hpcfdem.fdem.state.State` over the
rank's tets, in the local numbering of its halo plan.

Local numbering (see :mod:`hpcfdem.parallel.halo_plan`)::

    nodes  [0 .. n_owned)            owned split nodes: j·t_l + p is vertex j of local tet p
           [n_owned .. n_owned + g)  ghosts (remote side of halo-compute interfaces),
                                     grouped by neighbour rank, ascending global id
    slots  [0 .. q)                  every interface touching a local tet, ascending global id

The local State holds exactly the serial State's rows, so every per-tet, per-interface and
per-node value (geometry, penalties, masses) is bit-identical to the 1-rank run:

    x, v, f, X, mass, orig      rows ``plan.nodes`` of the global arrays
    inv_m                       1/m on owned nodes, 0 on ghosts (the leapfrog skips them)
    tets, shared                (t_l, 4) = j·t_l + p (local split nodes), False
    bmat, vol                   rows ``plan.tets``
    iface                       (q, 6) ``plan.iface_local`` (−1: not held here)
    iface_tets, ids             global tets and global id of every slot
    area, stiff, frame_w, dmg  rows ``plan.need``
    surface, surface_tet        the local tets' boundary faces (local node ids / tet positions)
    snodes                      owned boundary-face nodes (same order as the serial list)
    kp, ut                      rows ``plan.nodes`` (platen penalty and springs of every node)
    beta, cmass, w_platen,      rows ``plan.nodes`` (pair-mode mass scaling and its
    contact_inv_m               step bounds, fdem.inertia)

Set-up cost: every rank builds the global State once (replicated O(t) work and memory,
~0.5 KB per tet: ~0.5 GB per rank at 1 M tets) and keeps only its rows; a set-up that
reads and scatters from rank 0 is the step to take beyond ~10⁶ tets (docs/scaling.md).

Public
------
LocalDomain                                  the local State + plan + global scalars
build_domain(gstate, topo, part, rank)       one rank's LocalDomain (serial, no MPI)
nodal_omega_sq(dom, material, contact_k)     ω² bound per owned node (for the MIN-reduced dt)
direct_scatter_mask(plan)                    which slot nodes scatter, which gather
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from types import SimpleNamespace

import numpy as np

from ...errors import ParallelError
from ...meshing.cohesive import split_tets
from ...parallel.halo_plan import HaloPlan, build_plan
from ..state import State
from ..timestep import scaling_figures, tet_omega


@dataclass
class LocalDomain:
    """One rank's share of a partitioned grain.

    state : the local State (module docstring);  plan : the rank's HaloPlan
    rank, nranks : this rank and the number of parts
    part : (t,) rank of every global tet;  tet_pos : (t,) local position of each global tet
        (−1 if not local)
    iface_mass : (q, 6) masses of the 6 nodes of every slot [kg] (remote ones included)
    n_tets, n_interfaces, n_nodes : global sizes
    h_median : median regular-tet edge from the inscribed radii of all tets [m]
    height : z extent of the grain in the reference [m]
    surface_global : (b, 3), surface_tet_global (b,) every boundary face (global ids)
    iface_global, iface_tets_global : (i, 6), (i, 2) the global interface table
    orig_global : (n,) unsplit node id of every global split node
    X_global : (n, 3) reference positions [m], vol_global (t,) reference volumes [m³]
    scaling : the grain's pair-mode mass scaling figures (timestep.scaling_figures)
    """

    state: State
    plan: HaloPlan
    rank: int
    nranks: int
    part: np.ndarray
    tet_pos: np.ndarray
    iface_mass: np.ndarray
    n_tets: int
    n_interfaces: int
    n_nodes: int
    h_median: float
    height: float
    surface_global: np.ndarray
    surface_tet_global: np.ndarray
    iface_global: np.ndarray
    iface_tets_global: np.ndarray
    orig_global: np.ndarray
    X_global: np.ndarray
    vol_global: np.ndarray
    scaling: dict = field(default_factory=dict)

    @property
    def n_owned(self) -> int:
        return self.plan.n_owned

    @property
    def owned_nodes(self) -> np.ndarray:
        """Global split-node ids of the owned nodes (n_owned,)."""
        return self.plan.nodes[: self.plan.n_owned]

    def local_of(self, gnodes: np.ndarray) -> np.ndarray:
        """Local id of global split nodes owned by this rank (−1 where not owned)."""
        g = np.asarray(gnodes, np.int64)
        p = self.tet_pos[g % self.n_tets]
        return np.where(p >= 0, (g // self.n_tets) * self.plan.tets.shape[0] + p, -1)


def build_domain(gstate: State, topo, part: np.ndarray, rank: int,
                 plan: HaloPlan | None = None) -> LocalDomain:
    """The LocalDomain of ``rank`` from the global State and the tet partition.

    Parameters
    ----------
    gstate : the global State (:func:`hpcfdem.fdem.state.build_state` of ``topo``)
    topo : the CohesiveTopology it was built from (surface faces)
    part : (t,) rank of every tet (:func:`hpcfdem.parallel.partition.partition_tets`)
    rank : the rank whose share to build
    plan : its HaloPlan if already built (else built here)
    """
    from ..timestep import inscribed_radii

    if getattr(gstate, "shared", False):
        raise ParallelError("domain decomposition needs split nodes (cohesive.enabled = true); "
                            "an elastic-only scene runs on one rank")
    part = np.asarray(part, np.int64)
    nranks = int(part.max()) + 1 if part.size else 1
    nt = gstate.n_tets
    if plan is None:
        plan = build_plan(part, rank, gstate.iface, gstate.iface_tets, nt)
    nodes, n_owned, need = plan.nodes, plan.n_owned, plan.need
    tet_pos = np.full(nt, -1, np.int64)
    tet_pos[plan.tets] = np.arange(plan.tets.shape[0])

    t_l = plan.tets.shape[0]
    local_tets = split_tets(t_l)

    def to_local(g):  # owned global split nodes → local j·t_l + position
        return (g // nt) * t_l + tet_pos[g % nt]

    inv_m = np.zeros(nodes.shape[0])
    inv_m[:n_owned] = gstate.inv_m[nodes[:n_owned]]
    # boundary faces of local tets, in the serial order
    smask = part[topo.surface_tet] == rank
    sg = topo.surface[smask]
    s_tet = tet_pos[topo.surface_tet[smask]]
    surface = to_local(sg)
    # owned surface nodes, ascending global id (= ascending local id for owned nodes)
    own_s = part[gstate.snodes % nt] == rank
    sn_g = gstate.snodes[own_s]
    snodes = to_local(sn_g)

    if gstate.n_interfaces:
        iface_mass = gstate.mass[gstate.iface[need]]
    else:
        iface_mass = np.zeros((0, 6))
    special = {
        "x": gstate.x[nodes].copy(), "v": gstate.v[nodes].copy(),
        "f": np.zeros((nodes.shape[0], 3)), "inv_m": inv_m, "tets": local_tets,
        "shared": False, "iface": plan.iface_local.copy(), "ids": need.copy(),
        "surface": np.ascontiguousarray(surface, np.int64), "surface_tet": s_tet,
        "snodes": np.ascontiguousarray(snodes, np.int64),
        "z_bot": float(gstate.z_bot), "z_top": float(gstate.z_top),
    }
    rows = {"node": nodes, "tet": plan.tets, "iface": need, "snode": np.flatnonzero(own_s)}
    kw = {}
    for fld in fields(State):
        name = fld.name
        if name in special:
            kw[name] = special[name]
            continue
        val = getattr(gstate, name)
        kind = _ROW_KIND.get(name) or _infer_kind(name, val, gstate)
        kw[name] = np.ascontiguousarray(val[rows[kind]]) if kind else val
    state = State(**kw)
    r_in = inscribed_radii(gstate.X, gstate.tets, gstate.vol)
    return LocalDomain(
        state=state, plan=plan, rank=int(rank), nranks=nranks, part=part, tet_pos=tet_pos,
        iface_mass=np.ascontiguousarray(iface_mass), n_tets=nt,
        n_interfaces=gstate.n_interfaces, n_nodes=gstate.n_nodes,
        h_median=float(np.median(r_in)) * 2.0 * np.sqrt(6.0),
        height=float(gstate.X[:, 2].max() - gstate.X[:, 2].min()),
        surface_global=np.asarray(topo.surface, np.int64),
        surface_tet_global=np.asarray(topo.surface_tet, np.int64),
        iface_global=gstate.iface, iface_tets_global=gstate.iface_tets,
        orig_global=gstate.orig, X_global=gstate.X, vol_global=gstate.vol,
        scaling=scaling_figures(gstate.beta, gstate.mass),
    )


# which rows of the global State each field keeps ("node", "tet", "iface", "snode")
_ROW_KIND = {"X": "node", "mass": "node", "orig": "node", "bmat": "tet", "vol": "tet",
             "iface_tets": "iface", "area": "iface", "stiff": "iface", "frame_w": "iface",
             "dmg": "iface", "slip": "iface", "kp": "node", "ut": "node",
             "beta": "node", "cmass": "node", "w_platen": "node", "contact_inv_m": "node"}


def _infer_kind(name: str, val, gstate) -> str | None:
    """Row kind of a State field not in _ROW_KIND, by its length (None: a scalar)."""
    if not isinstance(val, np.ndarray) or val.ndim == 0:
        return None
    sizes = {"node": gstate.n_nodes, "tet": gstate.n_tets, "iface": gstate.n_interfaces,
             "snode": int(gstate.snodes.shape[0])}
    kinds = [k for k, n in sizes.items() if val.shape[0] == n]
    if len(kinds) != 1:
        raise ParallelError(f"State.{name}: cannot tell which rows a rank keeps "
                            f"(length {val.shape[0]} matches {kinds or 'nothing'}); "
                            "add it to hpcfdem/fdem/decomposition/domain.py _ROW_KIND")
    return kinds[0]


def nodal_omega_sq(dom: LocalDomain, material, contact_k: float = 0.0):
    """Upper bound of ω² at every owned node, split by source (the serial rule).

    Same estimate as :func:`hpcfdem.fdem.timestep.stable_time_step`, restricted to the
    owned nodes: every interface of an owned node is a slot of this rank and the masses
    of its remote nodes are in ``dom.iface_mass``, so each owned node's value equals the
    serial one bit for bit (same terms, same order) and the maximum over ranks is the
    serial maximum.

    Returns
    -------
    dict of (n_owned,) arrays: "tets", "interfaces", "platen contact", "fragment contact"
    [rad²/s²]
    """
    s = dom.state
    n = dom.n_owned
    w_tet = np.zeros(n)
    np.maximum.at(w_tet, s.tets.ravel(),
                  np.repeat(tet_omega(SimpleNamespace(X=s.X, tets=s.tets, vol=s.vol),
                                      material) ** 2, 4))
    w_if = np.zeros(s.n_nodes)
    if s.n_interfaces:
        k = s.stiff * s.area / 3.0
        m = dom.iface_mass
        sink = s.n_nodes  # rows not held here (−1) go to a dropped extra row
        w_ext = np.zeros(s.n_nodes + 1)
        for j in range(3):
            a = np.where(s.iface[:, j] >= 0, s.iface[:, j], sink)
            b = np.where(s.iface[:, 3 + j] >= 0, s.iface[:, 3 + j], sink)
            ma, mb = m[:, j], m[:, 3 + j]
            np.add.at(w_ext, a, k * (1.0 / ma + 1.0 / np.sqrt(ma * mb)))
            np.add.at(w_ext, b, k * (1.0 / mb + 1.0 / np.sqrt(ma * mb)))
        w_if = w_ext[: s.n_nodes]
    w_pl = s.w_platen
    w_c = contact_k * s.contact_inv_m[:n]
    return {"tets": w_tet, "interfaces": w_if[:n], "platen contact": w_pl[:n],
            "fragment contact": w_c}


def direct_scatter_mask(plan: HaloPlan) -> tuple[np.ndarray, np.ndarray]:
    """Nodes that take their interface forces straight into f, and the others.

    An owned node is *direct* when every interface it belongs to is an interior slot: the
    interior kernel call visits them in ascending global order, exactly the order of the
    gather (and of the serial scatter), so scattering there gives the same bits. Nodes on
    a halo interface (computed here or received) gather after the messages.

    Returns
    -------
    direct : (q, 6) bool per slot column (False for ghosts and nodes not held here)
    gathered : (m,) int64 owned nodes that gather, ascending
    """
    n = plan.n_owned
    q = plan.need.shape[0]
    interior = np.zeros(q, bool)
    interior[plan.interior_slots] = True
    ent_node = np.repeat(np.arange(n), np.diff(plan.gather_ptr))
    gathers = np.zeros(n, bool)
    gathers[ent_node[~interior[plan.gather_slot]]] = True
    il = plan.iface_local
    owned = (il >= 0) & (il < n)
    direct = np.zeros((q, 6), bool)
    direct[owned] = ~gathers[il[owned]]
    direct &= interior[:, None]
    return direct, np.flatnonzero(gathers).astype(np.int64)

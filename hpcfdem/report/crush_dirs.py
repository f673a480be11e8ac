"""Output directories of ``hpcfdem crush --out DIR`` read back for the report.

A directory holds ``summary.json`` (the run's figures and its scene), the curve
(``curve.h5`` group ``curve``, or ``curve.csv``: step, disp_m, force_top_N, force_bot_N)
and the fields of the end of the run (``fields.vtu``: the split tet mesh at its final
positions with the point field ``displacement`` [m] and the cell fields
``von_mises_peak_Pa``, ``fragment``; ``fields.h5``: ``damage`` (i, 3) of every interface
in the solver's order). See :mod:`hpcfdem.fdem.output`.

The interfaces are not stored with their tets, but their order is fixed by the mesh:
:func:`hpcfdem.meshing.cohesive.split_for_cohesion` makes one interface per pair of tets
sharing a face, sorted by (lower tet, higher tet). Merging the split nodes by their
reference positions (final position − displacement) gives that pairing back, so the
damage rows can be drawn on their faces (:func:`interface_faces`).

Public
------
CrushDir                          one directory: summary, curve, optional fields
read_crush_dir(path, fields)      a :class:`CrushDir` (fields read when asked)
merged_faces(X, tets)             boundary faces and interface pairs of a split tet mesh
interface_faces(cd)               (i, 3, 3) interface triangles [m] at the final positions
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import GrainFileError

# outward faces of a positively oriented tet (hpcfdem.meshing.tets.TET_FACES)
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]], dtype=np.int64)


@dataclass
class CrushDir:
    """One crush output directory.

    summary : the decoded ``summary.json``
    disp : (s,) platen displacement [m];  force : (s,) mean of both platen forces [N]
    points : (n, 3) final node positions [m];  disp_nodes : (n, 3) their displacement [m]
    tets : (t, 4) split connectivity;  cell : cell fields by name, (t,) each
    damage : (i, 3) interface damage (node pairs), or None
    """

    path: Path
    summary: dict
    disp: np.ndarray
    force: np.ndarray
    points: np.ndarray | None = None
    disp_nodes: np.ndarray | None = None
    tets: np.ndarray | None = None
    cell: dict = field(default_factory=dict)
    damage: np.ndarray | None = None
    _faces: tuple | None = None

    @property
    def reference(self) -> np.ndarray:
        """(n, 3) node positions before loading [m]."""
        return self.points - self.disp_nodes

    def faces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(boundary faces (b, 3) node ids, their tets (b,), interface tet pairs (i, 2))."""
        if self._faces is None:
            self._faces = merged_faces(self.reference, self.tets)
        return self._faces

    @property
    def n_surface_triangles(self) -> int:
        """Triangles on the grain's surface (the boundary faces of its tet mesh)."""
        return int(len(self.faces()[0]))


def _read_curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    h5 = path / "curve.h5"
    if h5.exists():
        import h5py

        with h5py.File(h5, "r") as f:
            c = f["curve"]
            d, top, bot = (c[k][...] for k in ("disp_m", "force_top_N", "force_bot_N"))
    elif (path / "curve.csv").exists():
        with (path / "curve.csv").open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        d, top, bot = (np.array([float(r[k]) for r in rows])
                       for k in ("disp_m", "force_top_N", "force_bot_N"))
    else:
        raise GrainFileError(f"{path}: no curve.h5 or curve.csv; is it an `hpcfdem crush "
                             "--out` directory?")
    # the mean of both platens, as the campaign stores it: the top platen alone also
    # carries the grain's inertia
    return np.asarray(d, float), 0.5 * (np.asarray(top, float) + np.asarray(bot, float))


def read_crush_dir(path, fields: bool = False) -> CrushDir:
    """Read a crush output directory; ``fields`` also reads fields.vtu and the damage.

    Raises :class:`GrainFileError` naming the directory when a needed file is missing.
    """
    path = Path(path)
    sj = path / "summary.json"
    if not sj.exists():
        raise GrainFileError(f"{path}: no summary.json; pass directories written by "
                             "`hpcfdem crush --out DIR`")
    summary = json.loads(sj.read_text())
    disp, force = _read_curve(path)
    cd = CrushDir(path, summary, disp, force)
    if not fields:
        return cd
    vtu = path / "fields.vtu"
    if not vtu.exists():
        raise GrainFileError(f"{path}: no fields.vtu (the crush writes it at the end)")
    import meshio

    m = meshio.read(vtu)
    cd.points = np.asarray(m.points, float)
    cd.disp_nodes = np.asarray(m.point_data["displacement"], float)
    cd.tets = np.asarray(m.cells_dict["tetra"], np.int64)
    cd.cell = {k: np.asarray(v[0]) for k, v in m.cell_data.items()}
    for name, key in (("fields.h5", "damage"), ("curve.h5", "damage")):
        if (path / name).exists():
            import h5py

            with h5py.File(path / name, "r") as f:
                if key in f:
                    cd.damage = f[key][...]
                    break
    return cd


def _vertex_ids(X: np.ndarray) -> np.ndarray:
    """(n,) one id per distinct reference position (to 1e-9 of the mesh span)."""
    span = float(np.ptp(X, axis=0).max()) or 1.0
    q = np.round((X - X.min(axis=0)) / (1e-9 * span)).astype(np.int64)
    _, vid = np.unique(q, axis=0, return_inverse=True)
    return vid.ravel()


def merged_faces(X: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boundary faces and interface pairs of a split tet mesh.

    X (n, 3) reference node positions [m], tets (t, 4) (every tet owning its nodes).
    Nodes at the same reference position (to 1e-9 of the mesh span) are one vertex.
    Returns the boundary faces (b, 3) as node ids of their tet (outward), the tet of each
    (b,), and the tet pairs (i, 2) sharing a face, lower tet first, sorted as the
    solver's interfaces are.
    """
    vid = _vertex_ids(X)
    t = len(tets)
    local = tets[:, _TET_FACES].reshape(-1, 3)          # (4t, 3) split node ids
    key = np.sort(vid[local], axis=1)
    ftet = np.repeat(np.arange(t), 4)
    order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
    ks = key[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    first, second = order[:-1][same], order[1:][same]
    paired = np.zeros(4 * t, bool)
    paired[first] = paired[second] = True
    pairs = np.sort(np.stack([ftet[first], ftet[second]], axis=1), axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    bnd = np.flatnonzero(~paired)
    return local[bnd], ftet[bnd], pairs


def interface_faces(cd: CrushDir) -> tuple[np.ndarray, np.ndarray] | None:
    """The interface triangles at the final positions and their damage.

    Returns ((i, 3, 3) triangle corners [m] on the lower tet, (i, 3) damage), or None when
    the damage rows do not match the interfaces rebuilt from the mesh (then the failed
    faces cannot be placed).
    """
    if cd.damage is None:
        return None
    _, _, pairs = cd.faces()
    if len(pairs) != len(cd.damage):
        return None
    vid = _vertex_ids(cd.reference)
    a, b = cd.tets[pairs[:, 0]], cd.tets[pairs[:, 1]]
    # the three nodes of tet a whose vertices tet b also has
    shared = (vid[a][:, :, None] == vid[b][:, None, :]).any(axis=2)      # (i, 4), 3 True
    nodes = a[shared].reshape(-1, 3)
    return cd.points[nodes], cd.damage

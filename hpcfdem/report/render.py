"""Fig. 8: von Mises stress at the peak and the fracture pattern, rendered per level.

From crush output directories (:mod:`hpcfdem.report.crush_dirs`), one row per grain mesh
(sorted by surface triangles):

* left: the grain's surface (the boundary faces of its tet mesh, before loading), each
  face coloured by the von Mises stress [MPa] of its tet at the peak force
  (``von_mises_peak_Pa`` of fields.vtu);
* right: the surface at the end of the run (the final platen displacement, 0.06 mm in the
  study's scenes) drawn translucent, with the failed interfaces (all three node pairs at
  damage 1, as ``failed_interfaces`` of summary.json counts them) as red faces.

The load axis z is vertical. Rendering is matplotlib's ``Poly3DCollection`` (painter's
order, no depth buffer), enough for a small PNG.

Public
------
plot_fig8(dirs, path) -> Path
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .crush_dirs import interface_faces
from .study import DPI, _plt, crush_label

_LIGHT = np.array([0.4, -0.6, 0.7]) / np.linalg.norm([0.4, -0.6, 0.7])


def _shade(tris: np.ndarray) -> np.ndarray:
    """(f,) Lambert factor in [0.45, 1] of the triangles (f, 3, 3) for a fixed light."""
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return 0.45 + 0.55 * np.clip(n @ _LIGHT, 0.0, 1.0)


def _frame(a, pts: np.ndarray) -> None:
    c = 0.5 * (pts.max(0) + pts.min(0))
    r = 0.5 * float(np.ptp(pts, axis=0).max())
    a.set_xlim(c[0] - r, c[0] + r)
    a.set_ylim(c[1] - r, c[1] + r)
    a.set_zlim(c[2] - r, c[2] + r)
    a.view_init(elev=12, azim=-60)
    a.set_box_aspect((1, 1, 1), zoom=1.4)
    a.set_axis_off()


def plot_fig8(dirs: list, path: Path) -> Path:
    """Fig. 8 from crush directories read with fields; returns the PNG path."""
    plt = _plt()
    from matplotlib import cm, colors
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    dirs = sorted(dirs, key=lambda c: c.n_surface_triangles)
    fig = plt.figure(figsize=(7.0, 3.2 * len(dirs)))
    for row, cd in enumerate(dirs):
        faces, ftet, _ = cd.faces()
        ref = cd.reference[faces] * 1e3                              # (b, 3, 3) mm
        vm = cd.cell["von_mises_peak_Pa"][ftet] / 1e6
        norm = colors.Normalize(0.0, float(np.nanpercentile(vm, 95)) or 1.0)
        rgba = cm.viridis(norm(vm))
        rgba[:, :3] *= _shade(ref)[:, None]
        a = fig.add_subplot(len(dirs), 2, 2 * row + 1, projection="3d")
        a.add_collection3d(Poly3DCollection(ref, facecolors=rgba, edgecolors="none"))
        _frame(a, ref.reshape(-1, 3))
        s = cd.summary
        a.set_title(f"{cd.path.name}\n{crush_label(cd)}\nvon Mises at the peak "
                    f"({s.get('peak_force_N', float('nan')):.1f} N)", fontsize=7)
        fig.colorbar(cm.ScalarMappable(norm, "viridis"), ax=a, shrink=0.6, pad=0.0,
                     label="σ_vM [MPa]")
        b = fig.add_subplot(len(dirs), 2, 2 * row + 2, projection="3d")
        cur = cd.points[faces] * 1e3
        grey = np.ones((len(cur), 4)) * 0.85
        grey[:, :3] *= _shade(cur)[:, None]
        grey[:, 3] = 0.25
        b.add_collection3d(Poly3DCollection(cur, facecolors=grey, edgecolors="none"))
        got = interface_faces(cd)
        n_failed = "?"
        if got is not None:
            tri, dmg = got
            failed = np.all(dmg >= 1.0, axis=1)
            n_failed = int(failed.sum())
            if n_failed:
                b.add_collection3d(Poly3DCollection(tri[failed] * 1e3, facecolors="C3",
                                                    edgecolors="none", alpha=0.9))
        _frame(b, cur.reshape(-1, 3))
        end_mm = s.get("final_disp_m", float("nan")) * 1e3
        b.set_title(f"{cd.path.name}\nfracture at {end_mm:.3f} mm: "
                    f"{n_failed} failed faces,\n{s.get('n_fragments', '?')} fragments"
                    + ("" if got is not None else " (damage rows do not match the mesh)"),
                    fontsize=7)
    fig.suptitle("Fig. 8: von Mises stress and fracture pattern per mesh", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)

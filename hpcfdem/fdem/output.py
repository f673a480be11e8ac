"""Files of a crush run: summary.json, curve.csv/.h5, energy.csv, fields.vtu, snapshots.

Snapshots (ParaView): ``snapshot_<step>.vtu`` each, and the same snapshots as one XDMF
time series ``snapshots.xdmf`` + ``snapshots.h5`` (meshio ``TimeSeriesWriter``: the
reference mesh once, then per snapshot at time t = step × dt the point field
``displacement`` [m] (use "Warp By Vector") and the cell field ``interface_damage_max``).
The XDMF file is rewritten after every snapshot, so a run that stops early leaves a
readable series.

Public
------
SnapshotHook(out_dir, n_snapshots, max_steps, xdmf=True)   VTU (+ XDMF) snapshots (a hook)
XdmfSeries(path, points, tets)                  the XDMF time series writer it uses
write_outputs(result, out_dir, scene, hdf5=True) -> dict of written paths
write_vtu(path, state, point_data=None, cell_data=None)
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..config import to_dict


def _interface_damage_per_tet(state) -> np.ndarray:
    """Largest damage of the interfaces around each tet (t,) (0 without interfaces)."""
    out = np.zeros(state.n_tets)
    if state.n_interfaces:
        d = state.dmg.max(axis=1)
        np.maximum.at(out, state.iface_tets[:, 0], d)
        np.maximum.at(out, state.iface_tets[:, 1], d)
    return out


def write_vtu(path: Path, state, x: np.ndarray | None = None, cell_data: dict | None = None):
    """Unstructured-grid VTU of the tets at positions x (default current) with cell data."""
    import meshio

    pts = state.x if x is None else x
    cd = {"interface_damage_max": [_interface_damage_per_tet(state)]}
    for k, v in (cell_data or {}).items():
        cd[k] = [np.asarray(v)]
    disp = pts - state.X
    meshio.write(path, meshio.Mesh(pts, [("tetra", state.tets)], point_data={
        "displacement": disp}, cell_data=cd))


class XdmfSeries:
    """An XDMF time series of one tet mesh (meshio ``TimeSeriesWriter``, HDF5 heavy data).

    ``path`` the ``.xdmf`` file; the heavy data go to the ``.h5`` next to it (meshio would
    put it in the working directory). ``points`` (n, 3) reference positions [m], ``tets``
    (t, 4). :meth:`write` adds one time; :meth:`close` closes the HDF5 file.
    """

    def __init__(self, path: Path, points: np.ndarray, tets: np.ndarray):
        import h5py
        from meshio.xdmf import TimeSeriesWriter

        self.path = Path(path)
        self._w = TimeSeriesWriter(self.path)
        self._w.h5_filename = str(self.path.with_suffix(".h5"))
        self._w.h5_file = h5py.File(self._w.h5_filename, "w")
        self._w.write_points_cells(np.asarray(points, np.float64), [("tetra", tets)])
        self.times: list[float] = []

    def write(self, t: float, point_data: dict, cell_data: dict) -> None:
        """Add the fields at time ``t`` [s]; flush the HDF5 file and rewrite the XML."""
        from meshio._common import write_xml

        self._w.write_data(t, point_data={k: np.asarray(v) for k, v in point_data.items()},
                           cell_data={k: [np.asarray(v)] for k, v in cell_data.items()})
        self.times.append(float(t))
        self._w.h5_file.flush()
        write_xml(self.path, self._w.xdmf_file)

    def close(self) -> None:
        """Close the HDF5 file (idempotent)."""
        if self._w.h5_file:
            self._w.h5_file.close()


class SnapshotHook:
    """Write ``n`` snapshots evenly over ``max_steps`` steps into ``out_dir``: a VTU each,
    and (``xdmf``) one XDMF time series ``snapshots.xdmf`` of them."""

    def __init__(self, out_dir: Path, n: int, max_steps: int, xdmf: bool = True):
        self.out_dir = Path(out_dir)
        self.every = max(1, max_steps // max(n, 1))
        self.n = n
        self.xdmf = xdmf
        self.series: XdmfSeries | None = None
        self.written: list[Path] = []
        self._next = self.every

    def on_record(self, stepper) -> None:
        if self.n <= 0 or stepper.step_index < self._next:
            return
        self._next += self.every
        st = stepper.state
        p = self.out_dir / f"snapshot_{stepper.step_index:07d}.vtu"
        write_vtu(p, st)
        self.written.append(p)
        if self.xdmf:
            if self.series is None:
                self.series = XdmfSeries(self.out_dir / "snapshots.xdmf", st.X, st.tets)
            self.series.write(stepper.step_index * stepper.dt,
                              {"displacement": st.x - st.X},
                              {"interface_damage_max": _interface_damage_per_tet(st)})

    def on_end(self, stepper, result) -> None:
        if self.series is not None:
            self.series.close()


def quasi_static_indicators(result, scene) -> dict:
    """How dynamic a run was (docs/physics.md, "Loading rate").

    ``kinetic_fraction_final``: kinetic energy / platen work at the end;
    ``kinetic_fraction_max``: the largest recorded ratio once the platen work passed 1 %
    of its final value (the first steps, where both vanish, are skipped);
    ``platen_speed_limit_m_per_s``: σ_min / (ρ c_p), the speed whose elastic-wave stress
    ρ c_p V equals the weakest interface strength (quasi-static runs stay well below it;
    None without interfaces). Measured: below ~1 % kinetic fraction the crush of
    sphere_320 is rate-independent within 3 %.
    """
    from .timestep import wave_speed

    e = result.energy
    w = np.asarray(e.get("platen_work", []), np.float64)
    k = np.asarray(e.get("kinetic", []), np.float64)
    out: dict = {"kinetic_fraction_final": None, "kinetic_fraction_max": None}
    if w.size and w[-1] > 0:
        sel = w > 0.01 * w[-1]
        out["kinetic_fraction_final"] = float(k[-1] / w[-1])
        out["kinetic_fraction_max"] = float(np.max(k[sel] / w[sel]))
    c = scene.cohesive
    out["platen_speed_limit_m_per_s"] = (
        float(min(c.sigma_n, c.tau_1, c.tau_2) / (scene.material.rho * wave_speed(scene.material)))
        if c.enabled else None)
    return out


def write_outputs(result, out_dir: str | Path, scene, hdf5: bool = True) -> dict:
    """Write every output of a run into ``out_dir`` (created). Returns name → path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = result.stepper.state
    paths: dict[str, Path] = {}
    summ = dict(result.summary)
    summ["scene"] = to_dict(scene)
    summ["fragment_volumes_m3"] = result.fragment_volumes.tolist()
    summ.update(quasi_static_indicators(result, scene))
    paths["summary"] = out / "summary.json"
    paths["summary"].write_text(json.dumps(summ, indent=1, default=float))
    c = result.curve
    paths["curve_csv"] = out / "curve.csv"
    with paths["curve_csv"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "disp_m", "force_top_N", "force_bot_N"])
        for row in zip(c["step"], c["disp_m"], c["force_top_N"], c["force_bot_N"], strict=True):
            w.writerow([int(row[0]), f"{row[1]:.9e}", f"{row[2]:.9e}", f"{row[3]:.9e}"])
    e = result.energy
    keys = list(e)
    paths["energy_csv"] = out / "energy.csv"
    with paths["energy_csv"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for i in range(len(e["step"])):
            w.writerow([f"{float(e[k][i]):.9e}" if k != "step" else int(e[k][i]) for k in keys])
    if hdf5:
        import h5py

        paths["curve_h5"] = out / "curve.h5"
        with h5py.File(paths["curve_h5"], "w") as h:
            g = h.create_group("curve")
            for k, v in c.items():
                g.create_dataset(k, data=np.asarray(v))
            g = h.create_group("energy")
            for k, v in e.items():
                g.create_dataset(k, data=np.asarray(v))
            h.create_dataset("von_mises_peak_Pa", data=result.von_mises_peak)
            h.create_dataset("damage", data=result.damage)
            h.create_dataset("fragments", data=result.fragments)
            h.create_dataset("fragment_volumes_m3", data=result.fragment_volumes)
            h.attrs["summary"] = json.dumps(result.summary, default=float)
            h.attrs["scene"] = json.dumps(to_dict(scene))
    paths["fields_vtu"] = out / "fields.vtu"
    write_vtu(paths["fields_vtu"], st, cell_data={
        "von_mises_peak_Pa": result.von_mises_peak,
        "fragment": result.fragments.astype(np.int64),
        "volume_m3": st.vol,
    })
    return paths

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
ProgressHook(max_steps, every_s=5.0, stream=sys.stderr)   a progress line on the root (a hook)
XdmfSeries(path, points, tets)                  the XDMF time series writer it uses
write_outputs(result, out_dir, scene, hdf5=True, state=None) -> dict of written paths
write_crush_outputs(result, stepper, out_dir, scene)   all of it, on any number of ranks
write_fields(path, stepper, result)             fields.h5 + fields.xdmf (each rank its rows)
write_xdmf_fields(path, h5name, n_nodes, n_tets, cells)   the XDMF view of fields.h5
write_vtu(path, state, point_data=None, cell_data=None)
"""

from __future__ import annotations

import csv
import json
import sys
import time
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


class ProgressHook:
    """One line on the root process every ``every_s`` seconds of wall time (at record
    steps): step, platen travel, mean platen force, fragments and the estimated time
    left, from the steps done against ``max_steps`` at the rate so far."""

    def __init__(self, max_steps: int, every_s: float = 5.0, stream=None):
        self.max_steps = max(int(max_steps), 1)
        self.every_s = float(every_s)
        self.stream = stream if stream is not None else sys.stderr
        self._t0 = 0.0
        self._last = 0.0

    def on_start(self, stepper) -> None:
        self._t0 = self._last = time.perf_counter()

    def on_record(self, stepper) -> None:
        now = time.perf_counter()
        if now - self._last < self.every_s:
            return
        n_frag = stepper.n_fragments_now()  # same on every process: no message
        if not stepper.decomposition.is_root:
            return
        self._last = now
        n = stepper.step_index
        eta = (now - self._t0) / max(n, 1) * (self.max_steps - n)
        f = 0.5 * (stepper.f_top + stepper.f_bot)
        print(f"crush: step {n}/{self.max_steps}  disp {stepper.disp * 1e6:.2f} µm  "
              f"F {f:.2f} N  fragments {n_frag}  ETA {_duration(eta)}",
              file=self.stream, flush=True)


def _duration(s: float) -> str:
    """``1h02m``, ``3m07s`` or ``12s``."""
    s = max(int(round(s)), 0)
    if s >= 3600:
        return f"{s // 3600}h{(s % 3600) // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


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
        """Collective in a decomposed run (the grain is gathered on the root, ~100 B per
        tet, at the snapshot steps only); the root writes."""
        if self.n <= 0 or stepper.step_index < self._next:
            return
        self._next += self.every
        st = stepper.decomposition.gather_state()
        if st is None:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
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
    from .cohesive_law import fast_path_bounds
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
        float(fast_path_bounds(c)[1] / (scene.material.rho * wave_speed(scene.material)))
        if c.enabled else None)
    return out


def write_outputs(result, out_dir: str | Path, scene, hdf5: bool = True, state=None) -> dict:
    """Write every output of a run into ``out_dir`` (created). Returns name → path.

    ``state``: the grain's arrays for the VTU (x, X, tets, vol, dmg, iface_tets; default
    ``result.stepper.state``, the whole grain of a serial run)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = result.stepper.state if state is None else state
    paths: dict[str, Path] = {}
    summ = result.summary.to_dict()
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
            h.attrs["summary"] = json.dumps(result.summary.to_dict(), default=float)
            h.attrs["scene"] = json.dumps(to_dict(scene))
    paths["fields_vtu"] = out / "fields.vtu"
    write_vtu(paths["fields_vtu"], st, cell_data={
        "von_mises_peak_Pa": result.von_mises_peak,
        "fragment": result.fragments.astype(np.int64),
        "volume_m3": st.vol,
    })
    return paths


def write_crush_outputs(result, stepper, out_dir: str | Path, scene) -> dict:
    """Every output of a crush, on any number of ranks (collective in a decomposed run).

    The root writes summary.json, curve.csv/.h5, energy.csv and fields.vtu of the whole
    grain (gathered once); every process writes its rows of ``fields.h5`` (final
    positions, connectivity, von Mises now and at the peak, damage, fragments) and the
    root its XDMF view ``fields.xdmf``. Returns name → path on the root ({} elsewhere).
    """
    d = stepper.decomposition
    out = Path(out_dir)
    g = d.gather_state()
    paths: dict = {}
    if d.is_root:
        paths = write_outputs(result, out, scene, hdf5=scene.output.hdf5, state=g)
    d.barrier()
    h5 = write_fields(out, stepper, result)
    if d.is_root:
        paths["fields_h5"] = h5
    return paths


# cell fields of fields.h5 shown in fields.xdmf: name, number type
_FIELD_CELLS = (("von_mises", "Float"), ("von_mises_peak", "Float"), ("fragment", "Int"))


def write_fields(path: Path, stepper, result) -> Path:
    """``path/fields.h5`` + ``path/fields.xdmf`` (collective in a decomposed run).

    Datasets: ``nodes`` (n, 3) final positions [m] and ``tets`` (t, 4) connectivity,
    ``von_mises`` (t,) [Pa] now, ``damage`` (i, 3), ``fragment`` (t,), ``von_mises_peak``
    (t,) [Pa]. Each process writes its own node and tet rows
    (``decomposition.write_field_rows``); the root writes the gathered interface and
    fragment rows of ``result`` and the XDMF.
    """
    d = stepper.decomposition
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    h5 = path / "fields.h5"
    with d.open_h5(h5, "w") as f:
        ds = {"nodes": f.create_dataset("nodes", (d.n_nodes, 3), "f8"),
              "tets": f.create_dataset("tets", (d.n_tets, 4), "i8"),
              "von_mises": f.create_dataset("von_mises", (d.n_tets,), "f8")}
        dmg = f.create_dataset("damage", (d.n_interfaces, 3), "f8")
        fr = f.create_dataset("fragment", (d.n_tets,), "i8")
        vp = f.create_dataset("von_mises_peak", (d.n_tets,), "f8")
        d.write_field_rows(ds, stepper.state.x, stepper.von_mises())
        if d.is_root and result is not None:
            dmg[:] = result.damage
            fr[:] = result.fragments
            vp[:] = result.von_mises_peak
    if d.is_root:
        write_xdmf_fields(path / "fields.xdmf", h5.name, d.n_nodes, d.n_tets, _FIELD_CELLS)
    d.barrier()
    return h5


def write_xdmf_fields(path: Path, h5name: str, n_nodes: int, n_tets: int, cells) -> Path:
    """An XDMF view ``path`` of one tet mesh stored in ``h5name`` (datasets /nodes (n, 3),
    /tets (t, 4) and one (t,) dataset per cell field ``cells``: (name, "Float" | "Int"))."""
    from ..xdmf import data_item, grid, write

    topo = data_item((n_tets, 4), "Int", 8, f"{h5name}:/tets")
    geo = data_item((n_nodes, 3), "Float", 8, f"{h5name}:/nodes")
    attrs = [(name, data_item((n_tets,), kind, 8, f"{h5name}:/{name}")) for name, kind in cells]
    return write(path, [grid("grain", "Tetrahedron", n_tets, topo, geo, attrs)])

"""Crush one grain domain-decomposed over the ranks of a communicator.

``crush_parallel(comm, scene, mesh)`` is the parallel twin of
:func:`hpcfdem.fdem.solver.crush`: every rank calls it; rank 0 gets the
:class:`~hpcfdem.fdem.solver.CrushResult` (the others get None), equal to the 1-rank run
(positions, damage, fragments bit for bit; curve and energies to the round-off of the final
per-rank sum, ≤ 1e-15 relative in the tests).

Set-up: rank 0 prepares the mesh (normalised, Morton-ordered) and partitions it
(:func:`~hpcfdem.parallel.partition.partition_tets`; by default sectors around the loading
axis up to 16 ranks, METIS above); the mesh and the partition are broadcast, every rank
builds the global State once and keeps its share (:func:`~hpcfdem.parallel.domain.build_domain`).

Outputs: the curve and the energies on rank 0; the fields (final positions, damage,
fragments, von Mises at the peak) written collectively with parallel HDF5 + an XDMF file
by :func:`write_fields` (each rank writes its own rows).

Public
------
build_parallel_stepper(comm, scene, mesh=None, method="auto") -> (ParallelStepper, stats)
run_parallel(stepper, max_steps=None, hooks=()) -> CrushResult on rank 0, None elsewhere
ParallelSnapshots(out_dir, n, max_steps)   VTU snapshots of the whole grain (collective)
crush_parallel(comm, scene, mesh=None, max_steps=None, fields=None) -> CrushResult | None
write_fields(comm, path, stepper, result)   fields.h5 + fields.xdmf (collective)
gather_state(stepper, root=0)              the grain's global arrays on root (for outputs)
write_parallel_outputs(comm, result, stepper, out, scene)   the serial outputs + fields.h5
crush_cli(args) -> int                     ``mpiexec -n N hpcfdem crush SCENE --out DIR``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..fdem.solver import crush_result, prepare_mesh, run_steps
from ..fdem.state import build_state, state_bytes
from ..meshing.cohesive import split_for_cohesion, split_tets
from .dd_stepper import ParallelStepper
from .domain import build_domain
from .partition import DEFAULT_PARTITION, partition_tets


def build_parallel_stepper(comm, scene, mesh=None, method: str = DEFAULT_PARTITION):
    """Mesh → partition → local domain → :class:`ParallelStepper` on every rank.

    A mesh error on rank 0 (which alone prepares the mesh) is raised on every rank.
    Returns (stepper, partition stats: edge_cut, imbalance, work per rank, method).
    """
    from ..errors import HpcfdemError

    rank = comm.Get_rank()
    tm, err = None, None
    if rank == 0:
        try:
            tm = prepare_mesh(scene, mesh)
        except HpcfdemError as exc:  # raised on every rank below, not left to hang them
            err = exc
    tm, err = comm.bcast((tm, err), root=0)
    if err is not None:
        raise err
    topo = split_for_cohesion(tm)
    gstate = build_state(topo, scene.material, scene.cohesive, scene.platens)
    if rank == 0:
        centroids = gstate.X[gstate.tets].mean(axis=1)
        part, stats = partition_tets(gstate.n_tets, gstate.iface_tets, comm.Get_size(),
                                     centroids=centroids, method=method)
    else:
        part, stats = None, None
    part, stats = comm.bcast((part, stats), root=0)
    dom = build_domain(gstate, topo, part, rank)
    del gstate
    return ParallelStepper(comm, dom, scene, tm), stats


class ParallelSnapshots:
    """VTU snapshots of the whole grain during a parallel run (the serial SnapshotHook's
    schedule: ``n`` snapshots evenly over ``max_steps``, checked at record steps).

    Collective: every rank gathers its rows at the same steps (:func:`gather_state`,
    ~100 B per tet, only at the ``n`` snapshot steps); rank 0 writes the VTU.
    """

    def __init__(self, out_dir: Path, n: int, max_steps: int):
        self.out_dir = Path(out_dir)
        self.n = n
        self.every = max(1, max_steps // max(n, 1))
        self._next = self.every
        self.written: list[Path] = []

    def on_record(self, stepper: ParallelStepper) -> None:
        if self.n <= 0 or stepper.step_index < self._next:
            return
        self._next += self.every
        g = gather_state(stepper)
        if g is not None:
            from ..fdem.output import write_vtu

            self.out_dir.mkdir(parents=True, exist_ok=True)
            p = self.out_dir / f"snapshot_{stepper.step_index:07d}.vtu"
            write_vtu(p, g)
            self.written.append(p)


def run_parallel(stepper: ParallelStepper, max_steps: int | None = None, hooks=()):
    """The time loop of :func:`hpcfdem.fdem.solver.run` over ranks (collective).

    ``hooks``: objects with ``on_record(stepper)``, called on every rank at the record
    steps (e.g. :class:`ParallelSnapshots`). Returns the CrushResult on rank 0
    (``result.stepper`` is rank 0's stepper, holding its local state), None elsewhere.
    """
    comm = stepper.comm
    rank = comm.Get_rank()
    hist = run_steps(stepper, max_steps, stepper.global_ledger, hooks, comm.Barrier)
    wall = comm.allreduce(hist.wall, op=_op("MAX"))
    phases = comm.gather(hist.phase_s, root=0)
    led = stepper.global_ledger()
    st = stepper.state
    dmg = stepper.gather_damage()
    vol = stepper.gather_tets(st.vol)
    vm = stepper.gather_tets(stepper.von_mises(hist.x_peak))
    halo = comm.gather(stepper.halo_bytes_per_step, root=0)
    sbytes = comm.gather(state_bytes(st), root=0)
    contact_bytes = comm.gather(stepper.contact_bytes, root=0)
    k_lo = comm.allreduce(float(st.stiff.min()) if st.stiff.size else np.inf, op=_op("MIN"))
    k_hi = comm.allreduce(float(st.stiff.max()) if st.stiff.size else -np.inf, op=_op("MAX"))
    if rank != 0:
        return None
    d = stepper.dom
    stiff = np.array([k_lo, k_hi]) if d.n_interfaces else np.zeros(0)
    return crush_result(
        stepper, hist.disp, hist.ftop, hist.fbot, hist.rec, hist.n_done, wall,
        counts=(d.n_tets, d.n_interfaces, d.n_nodes), iface_tets=d.iface_tets_global,
        dmg=dmg, vol=vol, von_mises_peak=vm, ledger=led, state_bytes_total=sum(sbytes),
        stiff=stiff,
        extra={"phase_s": {k: max(ph[k] for ph in phases) for k in phases[0]},
               "ranks": comm.Get_size(), "halo_bytes_per_step": int(sum(halo)),
               "contact_bytes_sent": int(sum(contact_bytes))},
    )


def _op(name: str):
    from mpi4py import MPI

    return getattr(MPI, name)


def crush_parallel(comm, scene, mesh=None, max_steps: int | None = None,
                   fields: str | Path | None = None, method: str = DEFAULT_PARTITION):
    """Crush one grain over the ranks of ``comm`` (collective; every rank calls it).

    Parameters
    ----------
    comm : mpi4py communicator (any size; 1 rank runs the same code path)
    scene : Scene;  mesh : None (``scene.grain.mesh``), a path, a Surface or a TetMesh
    max_steps : cap on the number of steps
    fields : if given, write ``fields.h5`` + ``fields.xdmf`` into this directory
    method : partitioner ("auto", "axial", "metis" or "rcb"; :mod:`hpcfdem.parallel.partition`)

    Returns
    -------
    CrushResult on rank 0 (``summary`` adds ranks, partition, halo_bytes_per_step), None
    on the other ranks.
    """
    stepper, stats = build_parallel_stepper(comm, scene, mesh, method)
    try:
        res = run_parallel(stepper, max_steps=max_steps)
        if fields is not None:
            write_fields(comm, Path(fields), stepper, res)
    finally:
        stepper.free()
    if res is not None:
        res.summary["partition"] = stats
    return res


def gather_state(stepper: ParallelStepper, root: int = 0):
    """The grain's global arrays on ``root`` (None elsewhere), collective.

    A namespace with x, X (n, 3) [m], tets (t, 4), vol (t,), dmg (i, 3), iface_tets
    (i, 2) and the n_* sizes: what :func:`hpcfdem.fdem.output.write_vtu` reads. Cost: one
    Gatherv of every owned node and computed interface (~100 bytes per tet), once.
    """
    from types import SimpleNamespace

    st = stepper.state
    x = stepper.gather_nodes(st.x, root)
    X = stepper.gather_nodes(st.X, root)
    vol = stepper.gather_tets(st.vol, root)
    dmg = stepper.gather_damage(root)
    if stepper.comm.Get_rank() != root:
        return None
    d = stepper.dom
    tets = split_tets(d.n_tets)
    return SimpleNamespace(x=x, X=X, tets=tets, vol=vol, dmg=dmg,
                           iface_tets=d.iface_tets_global, n_tets=d.n_tets,
                           n_nodes=d.n_nodes, n_interfaces=d.n_interfaces)


def write_parallel_outputs(comm, result, stepper: ParallelStepper, out: Path, scene) -> dict:
    """Collective: the serial outputs on rank 0 (summary, curve, energy, curve.h5, VTU
    through :func:`hpcfdem.fdem.output.write_outputs` on the gathered state) and the
    fields through parallel HDF5 + XDMF by every rank. Returns name → path on rank 0."""
    from dataclasses import replace
    from types import SimpleNamespace

    out = Path(out)
    g = gather_state(stepper)
    paths = {}
    if comm.Get_rank() == 0:
        from ..fdem.output import write_outputs

        out.mkdir(parents=True, exist_ok=True)
        paths = write_outputs(replace(result, stepper=SimpleNamespace(state=g)), out, scene,
                              hdf5=scene.output.hdf5)
    comm.Barrier()
    paths["fields_h5"] = write_fields(comm, out, stepper, result)
    return paths


def crush_cli(args) -> int:
    """``hpcfdem crush`` under mpiexec/srun with more than one rank (same arguments).

    Every rank runs; rank 0 writes the serial outputs and prints the one-line JSON. An
    error on any rank prints one line and aborts the job with exit code 2 (a rank that
    returned alone would leave the others waiting in a collective).
    """
    import sys

    from ..errors import HpcfdemError
    from .comm import abort, init_mpi

    comm = init_mpi()
    try:
        return _crush_cli(comm, args)
    except HpcfdemError as exc:
        if comm.Get_size() == 1:
            raise
        print(f"error: [rank {comm.Get_rank()}] {exc}", file=sys.stderr)
        abort(comm, 2)
        return 2


def _crush_cli(comm, args) -> int:
    import json

    from ..fdem.scene import load_scene

    scene = load_scene(args.scene, list(args.set))
    stepper, stats = build_parallel_stepper(comm, scene, args.mesh,
                                            getattr(args, "partition", DEFAULT_PARTITION))
    n_max = int(np.ceil(scene.platens.max_displacement / stepper.d_step)) + 1
    if args.max_steps:
        n_max = min(n_max, args.max_steps)
    snaps = scene.output.snapshots
    hooks = [ParallelSnapshots(Path(args.out), snaps, n_max)] if snaps else []
    try:
        result = run_parallel(stepper, max_steps=args.max_steps, hooks=hooks)
        if result is not None:
            result.summary["partition"] = stats
        write_parallel_outputs(comm, result, stepper, Path(args.out), scene)
    finally:
        stepper.free()
    if comm.Get_rank() == 0:
        s = result.summary
        print(json.dumps({k: s[k] for k in ("peak_force_N", "disp_at_peak_m",
                                             "initial_stiffness_N_per_m", "n_fragments",
                                             "energy_balance_error", "dt_s", "steps", "wall_s",
                                             "ranks", "halo_bytes_per_step")}))
    return 0


def write_fields(comm, path: Path, stepper: ParallelStepper, result) -> Path:
    """Write the fields collectively: ``path/fields.h5`` (parallel HDF5) + ``fields.xdmf``.

    Datasets: ``nodes`` (n, 3) final positions [m] and ``tets`` (t, 4) connectivity of the
    split mesh (node j·t + k), ``damage`` (i, 3), ``fragment`` (t,), ``von_mises_peak``
    (t,) [Pa]. Every rank writes its owned node rows and its tets; rank 0 writes the
    interface and fragment rows it holds from the gathers, and the XDMF.
    """
    from .h5 import open_parallel

    d = stepper.dom
    rank = comm.Get_rank()
    path.mkdir(parents=True, exist_ok=True)
    h5 = path / "fields.h5"
    vm_local = stepper.von_mises()
    with open_parallel(h5, "w", comm) as f:
        xs = f.create_dataset("nodes", (d.n_nodes, 3), "f8")
        ts = f.create_dataset("tets", (d.n_tets, 4), "i8")
        vs = f.create_dataset("von_mises", (d.n_tets,), "f8")
        ds = f.create_dataset("damage", (d.n_interfaces, 3), "f8")
        fr = f.create_dataset("fragment", (d.n_tets,), "i8")
        vp = f.create_dataset("von_mises_peak", (d.n_tets,), "f8")
        tets = d.plan.tets
        # contiguous runs of local tets → one hyperslab write each
        brk = np.flatnonzero(np.diff(tets) != 1) + 1
        starts = np.concatenate([[0], brk])
        ends = np.concatenate([brk, [tets.shape[0]]])
        x = stepper.state.x
        nt, t_l = d.n_tets, tets.shape[0]
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            t0, t1 = int(tets[a]), int(tets[b - 1]) + 1
            for j in range(4):  # vertex-major split numbering: node j·t + k
                xs[j * nt + t0: j * nt + t1] = x[j * t_l + a: j * t_l + b]
            ts[t0:t1] = np.arange(4)[None, :] * nt + np.arange(t0, t1)[:, None]
            vs[t0:t1] = vm_local[a:b]
        if rank == 0 and result is not None:
            ds[:] = result.damage
            fr[:] = result.fragments
            vp[:] = result.von_mises_peak
    if rank == 0:
        xdmf = path / "fields.xdmf"
        xdmf.write_text(f"""<?xml version="1.0"?>
<Xdmf Version="3.0"><Domain><Grid Name="grain" GridType="Uniform">
 <Topology TopologyType="Tetrahedron" NumberOfElements="{d.n_tets}">
  <DataItem Dimensions="{d.n_tets} 4" NumberType="Int" Precision="8" Format="HDF">fields.h5:/tets</DataItem>
 </Topology>
 <Geometry GeometryType="XYZ">
  <DataItem Dimensions="{d.n_nodes} 3" NumberType="Float" Precision="8" Format="HDF">fields.h5:/nodes</DataItem>
 </Geometry>
 <Attribute Name="von_mises" Center="Cell"><DataItem Dimensions="{d.n_tets}" NumberType="Float" Precision="8" Format="HDF">fields.h5:/von_mises</DataItem></Attribute>
 <Attribute Name="von_mises_peak" Center="Cell"><DataItem Dimensions="{d.n_tets}" NumberType="Float" Precision="8" Format="HDF">fields.h5:/von_mises_peak</DataItem></Attribute>
 <Attribute Name="fragment" Center="Cell"><DataItem Dimensions="{d.n_tets}" NumberType="Int" Precision="8" Format="HDF">fields.h5:/fragment</DataItem></Attribute>
</Grid></Domain></Xdmf>
""")  # noqa: E501
    comm.Barrier()
    return h5


def main(argv=None) -> int:
    """``python -m hpcfdem.parallel.crush_parallel SCENE --out DIR`` (the sbatch entry):
    the arguments of ``hpcfdem crush``, always on the parallel path."""
    import argparse

    from ..errors import HpcfdemError

    p = argparse.ArgumentParser(prog="python -m hpcfdem.parallel.crush_parallel")
    p.add_argument("scene")
    p.add_argument("--out", required=True)
    p.add_argument("--mesh", default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--max-steps", type=int, default=None)
    args = p.parse_args(argv)
    try:
        return crush_cli(args)
    except HpcfdemError as exc:  # one rank: the error as one line, exit 2
        import sys

        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

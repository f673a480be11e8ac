"""``hpcfdem bench kernels``: each step optimisation, before against after.

On one loaded state of the crushed grain (the scene's defaults, ``--advance`` steps in),
the kernels of a phase run in their earlier form and in the current one, interleaved
round by round so that both see the same machine; each figure is the fastest round
(``--rounds``) of ``--calls`` calls, wall time, in ms per call. Prints one JSON object.

* tets: the per-tet kernel on (n, 3) rows in 4k + j node numbering (the earlier layout)
  against the vertex-major, component-major kernel (``tet_forces_split``);
* interfaces: the full law with its per-interface fast path on every interface, scattering
  into (n, 3) rows in 4k + j numbering, against the split phase (linear kernel per
  interface + full law on the active ones, ``Stepper.interface_phase``);
* full_law: the full law on the *active* interfaces (those the split phase hands to it),
  the scalar per-interface kernel (:func:`.reference_kernels.interface_forces_slots`)
  against the block kernel
  (``interface_forces_blocks``: gather, branch-free vectorised law, scatter); it matters
  once the grain is loaded (``--advance 8000`` reaches D = 16 µm on sphere_5120 at the
  default 2 nm per step, 58 k active interfaces);
* integrate: the leapfrog on C-ordered (n, 3) rows against ``leapfrog_split`` on the
  component-major storage;
* prefetch_linear, prefetch_full_law: the serial linear kernel on every interface and the
  block law on the active ones without software prefetch (``ahead = 0``) against the
  step's distance (:data:`hpcfdem.fdem.prefetch.AHEAD`); the same arithmetic, so the
  figures differ only by the memory stalls the prefetch hides.
* unsigned_linear, unsigned_full_law: the same kernels with signed node and interface
  ids (int32 as the linear kernel had them, int64 as ``state.iface`` and the active list
  are) against the uint32 ids of ``PairTable``: numba wraps a negative index around, a
  test and a select per indexed access that the unsigned type does not need; the same
  doubles.

Each figure is reported as the fastest round (``ms_per_call``) and the median round
(``ms_per_call_median``): the prefetch mostly removes the slow rounds.
"""

from __future__ import annotations

import json
import os
import time


def register(sub) -> None:
    """Add ``hpcfdem bench kernels`` to the CLI."""
    p = sub.add_parser("kernels", help="each step optimisation, before against after (JSON)")
    p.add_argument("--mesh", default="data/bench/sphere_5120.msh", help="tet or surface mesh")
    p.add_argument("--advance", type=int, default=200, help="crushing steps before timing")
    p.add_argument("--calls", type=int, default=20, help="calls per timed round")
    p.add_argument("--rounds", type=int, default=15, help="rounds (the fastest is kept)")
    p.add_argument("--json", action="store_true", help="JSON output (the default)")
    p.set_defaults(func=run_bench)


def _rows_4kj(a, nt):
    """(n, 3) C-ordered copy of split-node rows in the old 4k + j numbering."""
    import numpy as np

    n = 4 * nt
    old = np.arange(n)
    return np.ascontiguousarray(a[(old % 4) * nt + old // 4])


def run_bench(args) -> int:
    """Time the kernel variants on one state; print JSON."""
    import numpy as np

    from ..fdem.kernels_integrate import leapfrog, leapfrog_split
    from ..fdem.kernels_interfaces import linear_pair_forces, merge_active, take_flagged
    from ..fdem.kernels_slots import interface_forces_blocks
    from ..fdem.kernels_tets import tet_forces, tet_forces_split
    from ..fdem.prefetch import AHEAD
    from ..fdem.scene import load_scene
    from ..fdem.solver import build_stepper
    from .machine import machine_info
    from .reference_kernels import interface_forces_slots

    scene = load_scene(None, [])
    st = build_stepper(scene, args.mesh)
    for _ in range(max(args.advance, 1)):
        st.step()
    s = st.state
    nt = s.n_tets
    # the same state in the earlier layout: rows, node 4k + j
    new_of_old = (np.arange(4 * nt) % 4) * nt + np.arange(4 * nt) // 4
    old_of_new = np.empty_like(new_of_old)
    old_of_new[new_of_old] = np.arange(4 * nt)
    xr, vr = _rows_4kj(s.x, nt), _rows_4kj(s.v, nt)
    fr = np.zeros_like(xr)
    tets_r = np.arange(4 * nt, dtype=np.int64).reshape(nt, 4)
    bmat_r = np.ascontiguousarray(s.bmat)
    iface_r = old_of_new[s.iface]
    dmg, slip = s.dmg.copy(), s.slip.copy()
    inv_r = _rows_4kj(s.inv_m[:, None], nt)[:, 0].copy()
    xs, vs, fs = s.x.copy(order="F"), s.v.copy(order="F"), s.f.copy(order="F")
    dt = 1e-30  # integration timed without moving anything measurable

    active = st._pairs.active if st._pairs is not None else np.zeros(0, np.int64)
    frow = np.full(s.n_interfaces, -1, np.int32)  # every slot plain: F is never touched
    no_f, no_d = np.zeros((1, 3, 4)), np.zeros((1, 6), bool)

    pt = st._pairs
    signed_active = active.astype(np.int64)

    def full_law(kernel, *ahead, signed=False):
        dm, sl, ff = s.dmg.copy(), s.slip.copy(), np.zeros(s.x.shape, order="F")
        nodes, ids = (s.iface, signed_active) if signed else (pt.nodes, active)
        return lambda: kernel(s.x, nodes, ids, s.area, s.stiff, s.frame_w, st.law, dm, sl,
                              frow, no_f, no_d, ff, 1.0, *ahead)

    def linear(ahead, nodes=pt.nodes):
        ff, viol = np.zeros(s.x.shape, order="F"), pt.viol.copy()
        return lambda: linear_pair_forces(s.x.T, nodes, pt.wk, pt.lim, pt.stiff,
                                          pt.sig_n, pt.tau_min2, ff.T, viol, ahead)

    def rows_leapfrog():
        leapfrog(xr, vr, fr, inv_r, dt, 0.0)  # the reference kernel on C-ordered rows

    # hand-over of 8 flagged interfaces (the early crush hands ~8 over in every step)
    lim = pt.lim.copy()
    viol = np.zeros_like(pt.viol)
    pick = np.sort(np.random.default_rng(0).choice(np.flatnonzero(lim >= 0.0), 8,
                                                   replace=False))
    keep = lim[pick].copy()

    def hand_over_numpy():  # the earlier PairTable.handed_over + activate
        viol[pick] = 3
        q = np.flatnonzero(viol)
        bits = viol[q]
        np.sort(np.concatenate([3 * q[(bits >> k) & 1 == 1] + k for k in range(3)]))
        viol[q] = 0
        lim[q] = -1.0
        np.flatnonzero(lim < 0.0)
        lim[q] = keep

    act_buf = np.empty(s.n_interfaces, np.uint32)  # as in PairTable
    q_buf, pairs_buf = np.empty(64, np.uint32), np.empty(192, np.uint32)

    def hand_over_numba():  # PairTable.handed_over + activate
        viol[pick] = 3
        nq, _ = take_flagged(viol, q_buf, pairs_buf)
        act_buf[: pt.active.size] = pt.active  # the merge works in place: restore its input
        merge_active(act_buf, pt.active.size, q_buf[:nq], lim)
        lim[q_buf[:nq]] = keep

    variants = {
        "tets": {
            "before_rows_4kj": lambda: tet_forces(xr, vr, tets_r, bmat_r, s.vol, st.lam, st.mu,
                                                  st.beta, False, fr),
            "after_split_soa": lambda: tet_forces_split(xs.T, vs.T, s.bmat.T, s.vol, st.lam,
                                                        st.mu, st.beta, fs.T),
        },
        "interfaces": {
            # the earlier step: the scalar law with its per-interface fast path on every
            # interface, on rows (interface_forces runs the block law, which computes
            # every branch: not the earlier code)
            "before_full_law_rows": lambda: interface_forces_slots(
                xr, iface_r, s.ids, s.area, s.stiff, s.frame_w, st.law, dmg, slip, frow, no_f,
                no_d, fr, 1.0),
            "after_split_phase": st.interface_phase,
        },
        "full_law": {
            "before_scalar": full_law(interface_forces_slots),
            "after_blocks": full_law(interface_forces_blocks),
        },
        "hand_over": {
            "before_numpy": hand_over_numpy,
            "after_numba": hand_over_numba,
        },
        "integrate": {
            "before_rows": rows_leapfrog,
            "after_split_soa": lambda: leapfrog_split(xs.T, vs.T, fs.T, s.inv_m, s.mass, dt,
                                                     0.0),
        },
        "prefetch_linear": {
            "before_ahead_0": linear(0),
            f"after_ahead_{AHEAD}": linear(AHEAD),
        },
        "prefetch_full_law": {
            "before_ahead_0": full_law(interface_forces_blocks, 0),
            f"after_ahead_{AHEAD}": full_law(interface_forces_blocks, AHEAD),
        },
        "unsigned_linear": {
            "before_int32_ids": linear(AHEAD, pt.nodes.astype(np.int32)),
            "after_uint32_ids": linear(AHEAD),
        },
        "unsigned_full_law": {
            "before_int64_ids": full_law(interface_forces_blocks, signed=True),
            "after_uint32_ids": full_law(interface_forces_blocks),
        },
    }
    rounds = {ph: {k: [] for k in v} for ph, v in variants.items()}
    for v in variants.values():
        for fn in v.values():
            fn()
    for _ in range(args.rounds):
        for ph, v in variants.items():
            for k, fn in v.items():
                t0 = time.perf_counter()
                for _ in range(args.calls):
                    fn()
                rounds[ph][k].append((time.perf_counter() - t0) / args.calls)
    best = {ph: {k: min(t) for k, t in v.items()} for ph, v in rounds.items()}
    median = {ph: {k: float(np.median(t)) for k, t in v.items()} for ph, v in rounds.items()}
    out = {
        "bench": "kernels",
        "mesh": str(args.mesh),
        "tets": nt,
        "interfaces": s.n_interfaces,
        "advance_steps": args.advance,
        "interfaces_active": int(st._pairs.active.size) if st._pairs is not None else 0,
        "ms_per_call": {ph: {k: 1e3 * t for k, t in v.items()} for ph, v in best.items()},
        "ms_per_call_median": {ph: {k: 1e3 * t for k, t in v.items()}
                               for ph, v in median.items()},
        "speedup_before_over_after": {ph: list(v.values())[0] / list(v.values())[1]
                                      for ph, v in best.items()},
        "speedup_before_over_after_median": {ph: list(v.values())[0] / list(v.values())[1]
                                             for ph, v in median.items()},
        "load_average_1min": os.getloadavg()[0],
        "machine": machine_info(),
    }
    print(json.dumps(out, indent=1))
    return 0

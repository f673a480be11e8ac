"""What a crush returns: the typed summary, the result, and how both are assembled.

:class:`CrushSummary` is the one list of the figures of a run: ``summary.json``, the line
``hpcfdem crush`` prints, the campaign's crush table and the benchmarks all read it, so
a new figure is added here and nowhere else. It reads like a mapping (``s["dt_s"]``) so
that a summary loaded back from ``summary.json`` and one fresh from a run are used alike.

Public
------
CrushSummary                    the figures of one run (frozen; Mapping access)
HEADLINE_FIELDS                 the figures ``hpcfdem crush`` prints on one line
CAMPAIGN_FIELDS                 the figures a campaign stores per task (crush/summary)
CrushResult                     curve, energies, fields and the summary of one run
initial_stiffness(disp, force) -> k₀ [N/m]
crush_result(stepper, ...) -> CrushResult   assembled from a finished time loop
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields

import numpy as np


@dataclass(frozen=True)
class CrushSummary(Mapping):
    """The figures of one crush (SI units).

    Sizes: tets, interfaces, nodes of the whole grain. Peak: ``peak_force_N`` and
    ``disp_at_peak_m`` of the mean of both platen forces (the top platen alone also
    carries the grain's inertia), ``peak_force_top_N`` and ``disp_at_peak_top_m`` of the
    top platen, ``initial_stiffness_N_per_m`` (:func:`initial_stiffness`); the von Mises
    field of the result is taken at step ``von_mises_step`` (mean force
    ``von_mises_force_N``, within 0.1 % of the peak).
    Fracture: n_fragments, fragment_volume_fractions (the ten largest, of the grain),
    failed_node_pairs, failed_interfaces, contact_on_step (−1: never). Energy:
    energy_balance_error (of the energy supplied), energy_J (the ledger's fields). Time
    step: dt_s, dt_stable_s, dt_constraint, dt_components. Loading: platen_step_m,
    platen_velocity_m_per_s, steps, final_disp_m. Cost: wall_s, s_per_step, phase_s
    (seconds per phase of the step), state_bytes. Run: ranks, halo_bytes_per_step,
    contact_bytes_sent, partition (the partitioner's statistics, None on one process),
    cohesive_law (law_summary), mesh_meta (scale, rotation, tet order, jitter). Outcome: status
    ("ok", or "aborted" by the run's alarm, with its ``reason``), max_platen_penetration_m
    (the deepest any node went into a platen), first_failure (the first fully failed
    interfaces, found at the first contact rebuild after a pair failed: step, travel,
    count, [min, median] distance from the loading axis and from the nearer platen in
    grain radii; None if none failed or fragment contact is off).
    """

    name: str
    tets: int
    interfaces: int
    nodes: int
    peak_force_N: float
    disp_at_peak_m: float
    initial_stiffness_N_per_m: float
    peak_force_top_N: float
    disp_at_peak_top_m: float
    n_fragments: int
    fragment_volume_fractions: list
    energy_balance_error: float
    energy_J: dict
    dt_s: float
    dt_stable_s: float
    dt_constraint: str
    dt_components: dict
    platen_step_m: float
    platen_velocity_m_per_s: float
    steps: int
    final_disp_m: float
    failed_node_pairs: int
    failed_interfaces: int
    contact_on_step: int
    wall_s: float
    s_per_step: float
    state_bytes: int
    cohesive_law: dict
    phase_s: dict
    ranks: int = 1
    halo_bytes_per_step: int = 0
    contact_bytes_sent: int = 0
    partition: dict | None = None
    mesh_meta: dict = field(default_factory=dict)
    status: str = "ok"
    reason: str = ""
    von_mises_step: int = 0
    von_mises_force_N: float = 0.0
    max_platen_penetration_m: float = 0.0
    first_failure: dict | None = None

    def __getitem__(self, key: str):
        if key not in _NAMES:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(_NAMES)

    def __len__(self) -> int:
        return len(_NAMES)

    def to_dict(self) -> dict:
        """A plain dict (JSON-ready but for numpy scalars: dump with default=float)."""
        return asdict(self)

    def headline(self) -> dict:
        """The figures of :data:`HEADLINE_FIELDS`."""
        return {k: getattr(self, k) for k in HEADLINE_FIELDS}


_NAMES = tuple(f.name for f in fields(CrushSummary))
HEADLINE_FIELDS = ("status", "peak_force_N", "disp_at_peak_m", "initial_stiffness_N_per_m",
                   "n_fragments", "energy_balance_error", "dt_s", "steps", "wall_s", "ranks",
                   "halo_bytes_per_step", "max_platen_penetration_m")
CAMPAIGN_FIELDS = ("peak_force_N", "disp_at_peak_m", "initial_stiffness_N_per_m",
                   "n_fragments", "energy_balance_error", "dt_s", "steps", "wall_s")


@dataclass
class CrushResult:
    """What a run returns (arrays per step / per record / per tet / per interface).

    curve : dict step, disp_m, force_top_N, force_bot_N (every step)
    energy : dict of arrays at the record steps (step, disp_m and every ledger field)
    summary : the figures of ``summary.json`` (:class:`CrushSummary`)
    von_mises_peak : (t,) [Pa] at the peak force;  damage : (i, 3) final damage
    fragments : (t,) labels;  fragment_volumes : (k,) [m³]
    stepper : the Stepper (final state, mesh, time step)
    """

    curve: dict
    energy: dict
    summary: CrushSummary
    von_mises_peak: np.ndarray
    damage: np.ndarray
    fragments: np.ndarray
    fragment_volumes: np.ndarray
    stepper: object = field(repr=False)


def initial_stiffness(disp: np.ndarray, force: np.ndarray, lo: float = 0.1,
                      hi: float = 0.5) -> float:
    """Initial stiffness k₀ [N/m]: least-squares slope of F(D) on the rising pre-peak curve.

    ``disp`` (n,) platen displacement [m] (increasing), ``force`` (n,) the mean platen force
    [N] (the solver passes ½ (F_top + F_bot)). The window is the part of the curve before
    the peak F_pk where the force has risen to between ``lo`` and ``hi`` × F_pk (10 %, 50 %)
    *for good*: it is taken on the lower monotone envelope g_i = min(F_i … F_pk), so the
    impact ringing of the first micrometre (spikes above 10 % followed by dips below it)
    is left out — the window starts after the last dip below lo × F_pk. The slope is
    fitted to F itself (``np.polyfit``, degree 1) over that contiguous window. Fewer than
    3 points in the window, or a slope ≤ 0 (ringing inside the window), give the secant
    F_pk / D_pk instead, so a curve that rises to its peak never gets k₀ < 0. Returns 0.0
    for a curve without a positive peak.
    """
    disp = np.asarray(disp, np.float64)
    force = np.asarray(force, np.float64)
    if force.size < 3 or force.max() <= 0:
        return 0.0
    ip = int(np.argmax(force))
    fpk = force[ip]
    secant = float(fpk / disp[ip]) if disp[ip] > 0 else 0.0
    env = np.minimum.accumulate(force[: ip + 1][::-1])[::-1]  # nondecreasing up to the peak
    sel = np.flatnonzero((env >= lo * fpk) & (env <= hi * fpk))
    if sel.size < 3 or np.ptp(disp[sel]) <= 0:
        return secant
    k = float(np.polyfit(disp[sel], force[sel], 1)[0])
    return k if k > 0 else secant



def crush_result(stepper, disp, ftop, fbot, rec, n_done, wall, *, counts, iface_tets, dmg,
                 vol, von_mises_peak, ledger, state_bytes_total, stiff,
                 extra: dict | None = None) -> CrushResult:
    """Assemble the CrushResult of a finished run (serial or gathered on rank 0).

    Parameters
    ----------
    stepper : the Stepper that ran: dt, platens, counters, mesh meta
    disp, ftop, fbot : (n_done,) platen travel [m] and platen forces [N] per step
    rec : recorded energy history (lists per key); n_done : steps run; wall : seconds
    counts : (tets, interfaces, nodes) of the whole grain
    iface_tets : (i, 2) global tets of each interface; dmg : (i, 3) damage; vol : (t,) [m³]
    von_mises_peak : (t,) von Mises stress at the peak [Pa]
    ledger : the (global) EnergyLedger; state_bytes_total : memory of the state [bytes]
    stiff : penalty stiffnesses [Pa/m] (or their [min, max]) for the cohesive-law summary
    extra : the decomposition's fields of :class:`CrushSummary`: ``phase_s``, the wall
        time of each phase of the step [s] (serial: tets, interfaces, platens, contact,
        integrate; decomposed: the slowest rank's time in each of its phases), ranks,
        halo_bytes_per_step, contact_bytes_sent, partition
    """
    from .cohesive_law import law_summary
    from .fragments import fragment_labels, fragment_volumes

    sc = stepper.scene
    n_tets, n_ifaces, n_nodes = counts
    labels = fragment_labels(n_tets, iface_tets, dmg, vol)
    fvol = fragment_volumes(labels, vol)
    ip = int(np.argmax(ftop))
    fmean = 0.5 * (ftop + fbot)
    im = int(np.argmax(fmean))
    summary = CrushSummary(**{
        "name": sc.name,
        "tets": n_tets,
        "interfaces": n_ifaces,
        "nodes": n_nodes,
        "peak_force_N": float(fmean[im]),
        "disp_at_peak_m": float(disp[im]),
        "initial_stiffness_N_per_m": initial_stiffness(disp, fmean),
        "peak_force_top_N": float(ftop[ip]),
        "disp_at_peak_top_m": float(disp[ip]),
        "n_fragments": int(fvol.size),
        "fragment_volume_fractions": (np.sort(fvol)[::-1][:10] / fvol.sum()).tolist(),
        "energy_balance_error": float(ledger.balance_error()),
        "energy_J": ledger.as_dict(),
        "dt_s": stepper.dt,
        "dt_stable_s": stepper.dt_info.dt_stable,
        "dt_constraint": stepper.dt_info.constraint,
        "dt_components": stepper.dt_info.components,
        "platen_step_m": stepper.d_step,
        "platen_velocity_m_per_s": stepper.d_step / stepper.dt,
        "steps": n_done,
        "final_disp_m": float(stepper.disp),
        "failed_node_pairs": int(stepper.failed_pairs),
        "failed_interfaces": int(np.all(dmg >= 1.0, axis=1).sum()) if n_ifaces else 0,
        "contact_on_step": stepper.contact_step,
        "wall_s": wall,
        "s_per_step": wall / max(n_done, 1),
        "state_bytes": int(state_bytes_total),
        "cohesive_law": law_summary(stiff, sc.cohesive),
        **(extra or {}),
        "mesh_meta": {k: v for k, v in (stepper.mesh.meta if stepper.mesh else {}).items()
                      if k in ("scale", "rotated", "tet_order", "jitter")},
    })
    return CrushResult(
        curve={"step": np.arange(n_done), "disp_m": disp, "force_top_N": ftop,
               "force_bot_N": fbot},
        energy={k: np.asarray(v) for k, v in rec.items()},
        summary=summary,
        von_mises_peak=von_mises_peak,
        damage=dmg,
        fragments=labels,
        fragment_volumes=fvol,
        stepper=stepper,
    )



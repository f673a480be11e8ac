"""The explicit step of Akantu on the hpcfdem grain: the reference ``bench fdem`` measures.

Akantu (``pip install akantu==5.0.7.post1``) is imported here only, inside the functions,
so that hpcfdem runs without it. One :class:`AkantuStep` holds one Akantu model of the
normalised grain (the :class:`~hpcfdem.meshing.tets.TetMesh` the hpcfdem stepper holds,
written to a gmsh 2.2 file Akantu reads), quartz as hpcfdem's scene states it, and one of
two cohesive set-ups:

``intrinsic``
    ``SolidMechanicsModelCohesive`` with ``_is_extrinsic=False``: the inserter puts a
    6-node cohesive element on every internal facet at the start (no cohesive surface or
    zone is given, so every facet with two tets qualifies), as hpcfdem does. Law
    ``cohesive_bilinear``: elastic up to δ₀ = σc/K, then linear softening to
    δc = 2 G_c/σc, with K the median of hpcfdem's K = α E / h_local (Akantu takes one
    δ₀ per material; hpcfdem one K per interface).
``extrinsic``
    ``_is_extrinsic=True`` with Camacho–Ortiz ``cohesive_linear``: no cohesive element at
    the start; every step first calls ``checkCohesiveStress`` (facet stresses
    interpolated, checked against σc, elements inserted where it is met), then
    ``solveStep``. Measured intact: the initial state below keeps every facet below σc,
    and the number of inserted elements is reported (it must stay 0).

Both start from a small uniform compression (v_z = −ε̇ (z − z_c)) whose strain after the
steps the bench will run stays at a tenth of σc/E: every element computes non-zero strains
and tractions, no facet can reach its strength.

Public
------
PIN                                      the pip requirement of the reference
akantu_version() -> str | None           None when akantu does not import
write_gmsh22(tm, path)                   the TetMesh as a gmsh 2.2 ASCII file [m]
intact_strain_rate(material, cohesive, dt, steps) -> float   ε̇ [1/s] of the start state
AkantuStep(tm, material, cohesive, mode, penalty, dt, strain_rate, workdir)
    .block(n) -> (wall s/step, cpu s/step)    .sizes() -> dict    .report() -> dict
compare(tm, material, cohesive, hpcfdem_block, hpcfdem_sizes, ...) -> dict   the JSON keys
quiet_stdout()                           with-block: file descriptor 1 sent to stderr
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

PIN = "akantu==5.0.7.post1"
MODES = ("intrinsic", "extrinsic")
BETA = 1.0  # Akantu's shear weight in the effective opening (Camacho–Ortiz with β = 1)


def akantu_version() -> str | None:
    """The version string of the importable akantu, or None if it does not import."""
    try:
        import akantu
    except ImportError:
        return None
    return str(akantu.getVersion())


def write_gmsh22(tm, path) -> None:
    """Write the tets of ``tm`` (points (n, 3) [m], tets (t, 4), positive volume) as a
    gmsh 2.2 ASCII file, node and element order kept (Akantu's tet 4 numbering is gmsh's,
    so Akantu's element k is hpcfdem's tet k)."""
    import meshio

    one = np.ones(tm.n_tets, dtype=np.int64)
    mesh = meshio.Mesh(np.asarray(tm.points, np.float64), [("tetra", np.asarray(tm.tets))],
                       cell_data={"gmsh:physical": [one], "gmsh:geometrical": [one]})
    meshio.write(str(path), mesh, file_format="gmsh22", binary=False)


def intact_strain_rate(material, cohesive, dt: float, steps: int) -> float:
    """Strain rate ε̇ [1/s] of the start state: after ``steps`` steps of ``dt`` [s] the
    uniform compression reaches σc/(10 E), far below any facet's strength."""
    return 0.1 * cohesive.sigma_n / material.E / (dt * max(int(steps), 1))


def _material_file(path: Path, material, cohesive, mode: str, penalty: float) -> None:
    """Akantu's input file: the elastic quartz first (the bulk elements take material 0)
    and one cohesive law (the cohesive elements take the first cohesive material)."""
    sig, gc = cohesive.sigma_n, cohesive.gc
    if mode == "intrinsic":
        law = (f"material cohesive_bilinear [\n  name = interfaces\n  sigma_c = {sig!r}\n"
               f"  G_c = {gc!r}\n  beta = {BETA!r}\n  delta_0 = {sig / penalty!r}\n"
               f"  penalty = {penalty!r}\n]\n")
    else:
        law = (f"material cohesive_linear [\n  name = interfaces\n  sigma_c = {sig!r}\n"
               f"  G_c = {gc!r}\n  beta = {BETA!r}\n  penalty = {penalty!r}\n]\n")
    path.write_text(f"material elastic [\n  name = quartz\n  rho = {material.rho!r}\n"
                    f"  E = {material.E!r}\n  nu = {material.nu!r}\n]\n\n{law}")


@contextmanager
def quiet_stdout():
    """Akantu's C++ messages go to file descriptor 1; the bench's JSON owns stdout."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


class AkantuStep:
    """One Akantu explicit model of the grain, ready to step.

    tm : TetMesh, the normalised grain [m]; material, cohesive : the scene's dataclasses
    (E [Pa], ν, ρ [kg/m³]; σc = cohesive.sigma_n [Pa], G_c = cohesive.gc [J/m²]);
    mode : "intrinsic" or "extrinsic"; penalty : K [Pa/m] (intrinsic: the elastic slope
    σc/δ₀; both: the compression penalty); dt : the step [s] (hpcfdem's, so that both
    codes advance the same time per step); strain_rate : ε̇ [1/s] of the start state;
    workdir : where the mesh and input files are written.
    """

    def __init__(self, tm, material, cohesive, mode: str, penalty: float, dt: float,
                 strain_rate: float, workdir):
        import akantu as aka

        if mode not in MODES:
            raise ValueError(f"mode {mode!r}: choose one of {MODES}")
        self.aka = aka
        self.mode = mode
        self.n_tets_in = int(tm.n_tets)
        work = Path(workdir)
        msh, dat = work / "grain.msh", work / f"{mode}.dat"
        write_gmsh22(tm, msh)
        _material_file(dat, material, cohesive, mode, float(penalty))
        t0 = time.perf_counter()
        with quiet_stdout():
            aka.parseInput(str(dat))  # the parser is global; the model reads it at initFull
            self.mesh = aka.Mesh(3)
            self.mesh.read(str(msh))
            self.model = aka.SolidMechanicsModelCohesive(self.mesh)
            self.model.initFull(_analysis_method=aka._explicit_lumped_mass,
                                _is_extrinsic=(mode == "extrinsic"))
        self.repaired_nodes = self._repair_split_nodes(np.asarray(tm.points), tm.tets)
        self.setup_s = time.perf_counter() - t0
        self.model.setTimeStep(float(dt))
        self.dt_s = float(dt)
        z = self.mesh.getNodes()[:, 2]
        self.model.getVelocity()[:, 2] = -float(strain_rate) * (z - 0.5 * (z.min() + z.max()))
        self.strain_rate = float(strain_rate)
        self.inserted = 0
        self.steps_done = 0
        self.check_s = 0.0

    def _repair_split_nodes(self, points: np.ndarray, tets: np.ndarray) -> int:
        """Give every tet vertex the position of the mesh vertex it copies; return how many
        node rows that changed. Akantu 5.0.7's intrinsic insertion leaves a few of the
        duplicated nodes with uninitialised coordinates (its stable time step then comes
        out negative); the tets' shape derivatives were computed before the insertion and
        stay right, the cohesive normals and the current positions need the fix. The
        element order is the file's, so Akantu's tet k is ``tets[k]``."""
        X = self.mesh.getNodes()
        conn = self.mesh.getConnectivity(self.aka._tetrahedron_4)
        want = points[tets]
        bad = np.abs(X[conn] - want).max(axis=2) > 1e-9 * np.abs(points).max()
        if bad.any():
            X[conn[bad]] = want[bad]
        return int(np.unique(conn[bad]).size)

    def stable_dt(self) -> float:
        """Akantu's own stable step [s]: min over tets of 2 r_in / c_p, no safety factor, no
        cohesive penalty. Computed on the current positions, which Akantu refreshes in a
        step: call it after one, or the repaired nodes are not seen yet."""
        return float(self.model.getStableTimeStep())

    def step(self) -> None:
        """One explicit step (extrinsic: the stress check and insertion first)."""
        if self.mode == "extrinsic":
            c0 = time.perf_counter()
            self.inserted += int(self.model.checkCohesiveStress())
            self.check_s += time.perf_counter() - c0
        self.model.solveStep()
        self.steps_done += 1

    def block(self, n: int) -> tuple[float, float]:
        """Run ``n`` steps; return (wall, process CPU) seconds per step."""
        n = max(int(n), 1)
        t0 = time.perf_counter()
        c0 = time.process_time()
        for _ in range(n):
            self.step()
        return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n

    def sizes(self) -> dict:
        """Akantu's model sizes: tets, cohesive elements, facets (all triangles of the facet
        mesh; extrinsic: those its inserter checks), nodes."""
        aka, mesh = self.aka, self.mesh
        facets = mesh.getMeshFacets()
        out = {
            "tets": int(mesh.getNbElement(type=aka._tetrahedron_4)),
            "cohesive_elements": int(mesh.getNbElement(type=aka._cohesive_3d_6)),
            "facets": int(facets.getNbElement(type=aka._triangle_3)),
            "nodes": int(mesh.getNbNodes()),
        }
        if self.mode == "extrinsic":
            check = self.model.getElementInserter().getCheckFacets(aka._triangle_3)
            out["facets_checked"] = int(np.count_nonzero(check))
        return out

    def report(self) -> dict:
        """What the bench stores of this model: sizes, dt, insertions, finiteness."""
        u = self.model.getDisplacement()
        out = {
            **self.sizes(),
            "stable_dt_s": self.stable_dt() if self.steps_done else None,
            "dt_s": self.dt_s,
            "setup_s": self.setup_s,
            "repaired_nodes": self.repaired_nodes,
            "initial_strain_rate_per_s": self.strain_rate,
            "steps": self.steps_done,
            "finite": bool(np.isfinite(u).all()),
        }
        if self.mode == "extrinsic":
            out["inserted"] = self.inserted
            out["check_s_per_step"] = self.check_s / max(self.steps_done, 1)
        return out


def _bracketed(seq: list[tuple[str, float, float]], mode: str) -> tuple[list, list]:
    """Ratios of each ``mode`` block of ``seq`` (label, wall, cpu in run order; every
    Akantu block between two "hpcfdem" blocks) over the mean of its two neighbours:
    (wall ratios, cpu ratios)."""
    rw, rc = [], []
    for i, (label, w, c) in enumerate(seq):
        if label == mode:
            (_, w0, c0), (_, w1, c1) = seq[i - 1], seq[i + 1]
            rw.append(w / (0.5 * (w0 + w1)))
            rc.append(c / (0.5 * (c0 + c1)))
    return rw, rc


def compare(tm, material, cohesive, hpcfdem_block, hpcfdem_sizes: dict, *, penalty: float,
            dt: float, rounds: int = 3, steps: int = 10, hpcfdem_steps: int = 200,
            warmup: int = 2) -> dict:
    """Akantu's explicit step, intrinsic and extrinsic, against hpcfdem's, in one run.

    hpcfdem_block(n) -> (wall, cpu) s/step runs n hpcfdem steps (the caller's stepper, warm);
    hpcfdem_sizes : its ``tets``, ``interfaces``, ``nodes`` (split), ``mesh_nodes`` and
    ``dt_tets_s`` (its tet bound, before safety). Both Akantu models are built from ``tm``
    (see :class:`AkantuStep`; penalty [Pa/m], dt [s]), warmed up by ``warmup`` steps, then
    the blocks alternate H AI H AE H … (``rounds`` Akantu blocks of ``steps`` steps per
    mode, ``hpcfdem_steps`` per hpcfdem block), so that the host's noise falls on both
    codes; each ratio is an Akantu block over the mean of the two hpcfdem blocks around it,
    and the figure is their median. Returns the keys the bench adds to its JSON; without
    akantu only ``{"akantu": "not installed: pip install …"}``.
    """
    import tempfile

    version = akantu_version()
    if version is None:
        return {"akantu": f"not installed: pip install {PIN}"}
    rounds, steps = max(int(rounds), 1), max(int(steps), 1)
    rate = intact_strain_rate(material, cohesive, dt, warmup + rounds * steps)
    models = {}
    with tempfile.TemporaryDirectory(prefix="hpcfdem-akantu-") as work:
        for mode in MODES:
            models[mode] = AkantuStep(tm, material, cohesive, mode, penalty, dt, rate, work)
    seq = []  # (label, wall, cpu) s/step in run order: H AI H AE H AI H …
    with quiet_stdout():
        for m in MODES:
            models[m].block(warmup)
        seq.append(("hpcfdem", *hpcfdem_block(hpcfdem_steps)))
        for _ in range(rounds):
            for m in MODES:
                seq.append((m, *models[m].block(steps)))
                seq.append(("hpcfdem", *hpcfdem_block(hpcfdem_steps)))
    out = {"akantu_version": version}
    for m in MODES:
        wall = [w for label, w, _ in seq if label == m]
        cpu = [c for label, _, c in seq if label == m]
        ratio, ratio_cpu = _bracketed(seq, m)
        out[f"akantu_{m}_s_per_step"] = float(np.median(wall))
        out[f"akantu_{m}_cpu_s_per_step"] = float(np.median(cpu))
        out[f"akantu_{m}_s_per_step_repeats"] = wall
        out[f"speedup_vs_akantu_{m}"] = float(np.median(ratio))
        out[f"speedup_vs_akantu_{m}_cpu"] = float(np.median(ratio_cpu))
        out[f"speedup_vs_akantu_{m}_repeats"] = ratio
    h_wall = [w for label, w, _ in seq if label == "hpcfdem"]
    out["hpcfdem_s_per_step_alternated"] = float(np.median(h_wall))
    out["hpcfdem_cpu_s_per_step_alternated"] = float(np.median(
        [c for label, _, c in seq if label == "hpcfdem"]))
    out["hpcfdem_s_per_step_alternated_repeats"] = h_wall
    rep = {m: models[m].report() for m in MODES}
    hs = hpcfdem_sizes
    same = (rep["intrinsic"]["tets"] == rep["extrinsic"]["tets"] == hs["tets"] == tm.n_tets
            and rep["intrinsic"]["cohesive_elements"] == hs["interfaces"]
            and rep["intrinsic"]["nodes"] == hs["nodes"]
            and rep["extrinsic"]["facets_checked"] == hs["interfaces"]
            and rep["extrinsic"]["nodes"] == hs["mesh_nodes"])
    dt_ak = rep["extrinsic"]["stable_dt_s"]
    out["akantu"] = {
        "requirement": PIN,
        "hpcfdem_mode": "intrinsic",  # the denominator of both ratios: hpcfdem's only mode
        "state": ("intact" if rep["extrinsic"]["inserted"] == 0
                  else f"{rep['extrinsic']['inserted']} cohesive elements inserted"),
        "same_mesh": bool(same),
        "penalty_Pa_per_m": float(penalty),
        "delta_0_m": cohesive.sigma_n / float(penalty),
        "beta": BETA,
        "steps_per_block": steps,
        "hpcfdem_steps_per_block": int(hpcfdem_steps),
        "rounds": rounds,
        "stable_dt_s": dt_ak,
        "stable_dt_over_hpcfdem_tet_dt": (dt_ak / hs["dt_tets_s"] if dt_ak and hs.get("dt_tets_s")
                                          else None),
        "intrinsic": rep["intrinsic"],
        "extrinsic": rep["extrinsic"],
    }
    return out

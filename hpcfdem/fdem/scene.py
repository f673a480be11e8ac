"""The crushing scene: a frozen dataclass tree loaded from TOML (unknown keys are errors).

Every field has its default and a one-line comment here, the single source of defaults.
SI units throughout. ``load_scene(path, overrides)`` reads ``jobs/*.toml`` and applies
``--set key=value`` overrides (e.g. ``material.E=90e9``).

Public
------
Scene (Grain, Material, Cohesive, Platens, Contact, Damping, TimeStep, Output)
load_scene(path, overrides=None) -> Scene
scene_from_dict(data, source="scene") -> Scene
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..config import apply_overrides, from_dict, load_toml
from ..errors import ConfigError


@dataclass(frozen=True)
class Grain:
    mesh: str = "data/bench/sphere_1280.msh"  # tet mesh or closed surface mesh (relative: cwd)
    equivalent_diameter: float = 1e-3  # scale to this equivalent-sphere diameter [m]; 0 = keep
    orient: bool = True  # smallest principal dimension along z (skipped for isotropic grains)
    size_factor: float = 1.0  # gmsh interior size factor (surface meshes only)
    morton: bool = True  # reorder tets along a Morton curve (memory locality)
    # interior nodes moved by up to this fraction of their shortest edge (meshing.perturb:
    # another mesh of the same solid, to sample the fracture path); 0 = the mesh as read
    jitter: float = 0.0
    seed: int = 0  # seed of the jitter's random generator


@dataclass(frozen=True)
class Material:
    E: float = 94.4e9  # Young's modulus [Pa] (quartz, the study)
    nu: float = 0.118  # Poisson's ratio
    rho: float = 2650.0  # density [kg/m³]


# the friction coefficient on damaged faces of each law when cohesive.friction < 0: the
# study's law has none; Mohr–Coulomb's residual friction of quartz-rich rock (Byerlee 1978)
LAW_FRICTION = {"study": 0.0, "mohr_coulomb": 0.6}


@dataclass(frozen=True)
class Cohesive:
    enabled: bool = True  # intrinsic interfaces on every internal face; false = elastic only
    law: str = "mohr_coulomb"  # initiation: "mohr_coulomb" or "study" (max nominal stress)
    sigma_n: float = 25.3e6  # normal (mode I) strength; Mohr–Coulomb: tension cut-off [Pa]
    tau_1: float = 12.6e6  # study: shear strength along t1 (convected global x) [Pa]
    tau_2: float = 8.7e6  # study: shear strength along t2 = n × t1 [Pa]
    cohesion: float = 70.6e6  # Mohr–Coulomb cohesion c [Pa] (quartzite); 0 = ½(τ1 + τ2)
    friction_angle: float = 48.0  # Mohr–Coulomb internal friction angle φ [°] (quartzite)
    gc: float = 100.0  # fracture energy G_I [J/m²] (the study: mode independent)
    gc_ii: float = 0.0  # Mohr–Coulomb mode II fracture energy [J/m²]; 0 = gc
    penalty_alpha: float = 50.0  # K = α E / h_local (h_local: mean height of the 2 tets)
    friction: float = -1.0  # Coulomb coefficient on damaged faces in compression (<0: LAW_FRICTION)

    @property
    def cohesion_Pa(self) -> float:
        """Mohr–Coulomb cohesion c [Pa]: ``cohesion``, or ½(τ1 + τ2) when it is 0."""
        return self.cohesion if self.cohesion > 0 else 0.5 * (self.tau_1 + self.tau_2)

    @property
    def mu(self) -> float:
        """Friction coefficient on damaged faces: ``friction``, or the law's default."""
        return self.friction if self.friction >= 0 else LAW_FRICTION[self.law]


@dataclass(frozen=True)
class Platens:
    step_displacement: float = 2e-9  # top platen travel per step [m] (the study: 2 nm)
    velocity: float = 0.0  # if > 0: constant platen velocity [m/s] instead of per step
    max_displacement: float = 6e-5  # stop at this travel [m] (the study: 0.06 mm)
    stop_force_fraction: float = 0.0  # stop when F < fraction × peak after the peak (0: off)
    friction: float = 0.3  # platen–grain Coulomb coefficient
    penalty_factor: float = 50.0  # k_node = factor × E × A_node / h_node (h: tet height)


@dataclass(frozen=True)
class Contact:
    enabled: bool = True  # fragment contact (switched on at the first failure only)
    penalty_factor: float = 1.0  # k = factor × E × h_median (per node-face contact)
    rebuild_every: int = 20  # broad-phase rebuild period [steps]
    friction: float = 0.3  # fragment–fragment Coulomb coefficient (as cohesive.friction)


@dataclass(frozen=True)
class Damping:
    element_ratio: float = 0.05  # stiffness-proportional ratio at the highest tet frequency
    mass_ratio: float = 0.0  # mass-proportional ratio at the grain's first axial mode
    relative_ratio: float = 0.0  # ratio at the first mode, on v minus the rigid motion


@dataclass(frozen=True)
class TimeStep:
    safety: float = 0.5  # fraction of the computed stable step
    dt: float = 0.0  # requested step [s]; may only lower the stable one (0: computed)
    # selective mass scaling of the vertex-copy modes (fdem.inertia): the share s of the
    # tets' ω² left to the cohesive node-pair modes, dt ≈ dt_tets/√(1 + s); 0: none
    pair_mass_scaling: float = 0.0


@dataclass(frozen=True)
class Output:
    record_every: int = 50  # curve + energy record period [steps]
    snapshots: int = 5  # VTU snapshots over the run (0: none)
    xdmf: bool = True  # the snapshots also as one XDMF time series (snapshots.xdmf + .h5)
    energy_tolerance: float = 0.05  # stop if |balance error| > tol × platen work
    energy_floor: float = 1e-9  # absolute alarm floor [J], used if energy_floor_fraction = 0
    energy_floor_fraction: float = 1e-3  # alarm once W > fraction × V σ_min²/(2E) (energy.py)
    hdf5: bool = True  # write curve.h5 next to curve.csv


@dataclass(frozen=True)
class Scene:
    name: str = "crush"
    grain: Grain = field(default_factory=Grain)
    material: Material = field(default_factory=Material)
    cohesive: Cohesive = field(default_factory=Cohesive)
    platens: Platens = field(default_factory=Platens)
    contact: Contact = field(default_factory=Contact)
    damping: Damping = field(default_factory=Damping)
    timestep: TimeStep = field(default_factory=TimeStep)
    output: Output = field(default_factory=Output)

    def __post_init__(self):
        m = self.material
        if m.E <= 0 or m.rho <= 0 or not (-1.0 < m.nu < 0.5):
            raise ValueError("material: need E > 0, rho > 0, -1 < nu < 0.5")
        if not (0.0 <= self.grain.jitter < 1.0):
            raise ValueError("grain.jitter must be in [0, 1) (a fraction of the shortest edge)")
        c = self.cohesive
        if c.enabled and min(c.sigma_n, c.tau_1, c.tau_2, c.gc, c.penalty_alpha) <= 0:
            raise ValueError("cohesive: strengths, gc and penalty_alpha must be > 0")
        if c.law not in LAW_FRICTION:
            raise ValueError(f"cohesive.law = {c.law!r}: choose one of {sorted(LAW_FRICTION)}")
        if not (0.0 <= c.friction_angle < 90.0) or c.cohesion < 0 or c.gc_ii < 0:
            raise ValueError("cohesive: need 0 ≤ friction_angle < 90, cohesion ≥ 0, gc_ii ≥ 0")
        p = self.platens
        if p.step_displacement <= 0 and p.velocity <= 0:
            raise ValueError("platens: step_displacement or velocity must be > 0")
        if p.max_displacement <= 0:
            raise ValueError("platens: max_displacement must be > 0")
        if min(p.friction, self.contact.friction) < 0:
            raise ValueError("friction coefficients (platens, contact) must be ≥ 0")
        d = self.damping
        if min(d.element_ratio, d.mass_ratio, d.relative_ratio) < 0:
            raise ValueError("damping ratios must be ≥ 0")
        if not (0 < self.timestep.safety <= 1):
            raise ValueError("timestep.safety must be in (0, 1]")
        if self.timestep.pair_mass_scaling < 0:
            raise ValueError("timestep.pair_mass_scaling must be ≥ 0 (0: no mass scaling)")
        if self.timestep.pair_mass_scaling > 0 and d.relative_ratio > 0:
            raise ValueError("damping.relative_ratio > 0 needs the lumped masses: set "
                             "timestep.pair_mass_scaling = 0, or relative_ratio = 0")
        if self.output.record_every < 1 or self.contact.rebuild_every < 1:
            raise ValueError("output.record_every and contact.rebuild_every must be ≥ 1")


def scene_from_dict(data: dict, source: str = "scene") -> Scene:
    """A :class:`Scene` from a nested dict (TOML tables); unknown keys raise ConfigError."""
    return from_dict(Scene, data, source)


def load_scene(path: str | Path | None, overrides: list[str] | None = None) -> Scene:
    """Read a scene TOML file (or the defaults if ``path`` is None) with overrides."""
    data = load_toml(path) if path is not None else {}
    data = apply_overrides(data, overrides)
    try:
        return scene_from_dict(data, str(path) if path else "scene")
    except ConfigError:
        raise

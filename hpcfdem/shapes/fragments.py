"""frag46: angular fragments with concave (conchoidal) fracture faces, seeded and CT-rendered.

The study's fragments are CT scans of crushed quartz grains. This project's own crushes do
not yet break grains into pieces, so frag46 is the documented fallback: a procedural
generator of fragments of real grains, cut by seeded fracture surfaces whose relief is
that of brittle fracture in quartz, then passed through the same virtual CT as ``lbs82``.

Quartz has no cleavage and breaks conchoidally: a fracture face is a smooth shell-shaped
surface, concave on the side that lost the flake, with concentric rib marks (Wallner
lines, arrest ribs) around the fracture origin and a self-affine roughness (Fréchette
1990, *Failure Analysis of Brittle Materials*, Adv. Ceramics 28, Am. Ceram. Soc.;
roughness exponent ζ ≈ 0.8 on brittle fracture surfaces: Bouchaud, Lapasset & Planès
1990, Europhys. Lett. 13, 73; Måløy et al. 1992, Phys. Rev. Lett. 68, 213). A concave face
seen from the piece's centroid is what makes a fragment non-star-shaped: from c at
distance d below the bottom of a spherical scar of radius R_c, the scar's points at polar
angle β > arccos(R_c / (R_c + d)) about its axis face away from c, and rays towards them
cross the surface three times.

Parents: the 18 Ottawa-sand grains not in ``lbs82`` (files 83–100 in sorted order), each
scaled to a 1 mm volume-equivalent diameter, D its largest extent. Parents 1–10 give 3
fragments and 11–18 give 2 (46 in all); fragment k of parent p draws from
``numpy.random.default_rng([seed, p, k, attempt])``. Each fragment is an independent cut
of its parent (not a partition of it). Implicit solids, φ > 0 inside, in metres:

1. *Parent*: φ_P(x) = R(θ, φ) − |x|, the SH grain's radial distance.
2. *Fracture cell*: a random frame (a, u, w) and a centre x0 = ρ·R(d)·d inside the parent,
   ρ ~ U(0, 0.4) (``centre``). Six fracture faces: ±a at L/2, L ~ U(0.5, 1.0)·D
   (``length``), ±u at W/2, W ~ U(0.35, 0.6)·D (``width``), and the back face −w at T_b
   below the scar bottom, T_b ~ U(0.4, 0.8)·W/2 (``bottom``); the front face +w cuts the
   scar's rim at its opening (step 3). Each normal is tilted by up to 15° (``tilt_deg``)
   and the face is gently curved, g(x) = n·(x − p) + κ/2·|(x − p)_⊥|²,
   |κ| ~ U(0.3, 1.2)/D (``curvature``); where a face lies outside the parent the original
   grain surface stays.
3. *Conchoidal scar* on the front face: the solid outside an ellipsoid centred on the
   scar axis (tilted up to 20° from w, ``scar_tilt_deg``, offset in the face by up to
   0.15·W/2), semi-axes R_c·(e_a, 1, 1) along (a, u, w), e_a ~ U(1, 1.5) (``scar_stretch``).
   The scar depth is η·R_c, η ~ U(0.4, 0.7) (``scar_depth``), and its opening radius
   R_c·√(2η − η²) is γ·W/2, γ ~ U(0.7, 0.85) (``scar_opening``), which fixes R_c; the
   front face passes through the opening. Relief on the scar: concentric ribs of
   amplitude ``rib_amplitude``·W/2 and wavelength ~ U(0.25, 0.45)·W/2 (``rib_wavelength``)
   in the distance from the scar axis.
4. *Roughness* on every fracture face: a self-affine random field h(x) = Σ_j A_j
   cos(k_j·x + ψ_j) of 24 plane waves with |k_j| log-uniform in 2π/(D, D/16), amplitude
   ∝ |k_j|^−(1+ζ) (the spectrum of a self-affine surface of Hurst exponent ζ = 0.8,
   ``hurst``), scaled to an rms of ``roughness``·W/2; it is added to each face's φ (the
   parent's own surface keeps its shape).
   φ_cell = min(φ_P, −g_1 − h, …, −g_5 − h, φ_scar + h).
5. *Flake scars at edges*: on a coarse 48³ sampling of φ_cell, surface points near edges
   and corners (two or more faces within 1.5 coarse voxels) whose outward normal is
   oblique to the direction from the centroid (cos < 0.45), in the outer half of the
   piece; 1–3 of them (``chips``, ≥ 2ρ apart) lose a ball of radius ρ ~ U(0.3, 0.55)·T
   (``chip_radius``, T the smallest extent of the piece), centred 0.2ρ outside the surface.
6. *Virtual CT*: rendered like the grains (:func:`hpcfdem.shapes.voxelise.render_implicit`,
   160 voxels across the piece, PSF, noise) and run through :func:`ct_pipeline` (largest
   label only) to a ~1500-triangle surface.
7. *Acceptance*: the piece's largest extent is 0.2–1 of D (``size_range``), the surface
   is a valid closed genus-0 manifold without self-intersection
   (:func:`hpcfdem.shapes.validate.surface_defects`) and its sphere map
   (:func:`hpcfdem.shapes.parameterise.parameterise`) is bijective, so every member can be
   fitted by Cartesian SH; else the next attempt is drawn (at most 20). Non-star-ness is
   not an acceptance criterion: it follows from the geometry and is measured
   (:mod:`hpcfdem.shapes.nonstar`).

Public
------
FRAG46_PARAMS                               every parameter of the procedure (hashed)
fragment_plan(parent, parent_pts, rng, params)  fracture cell, scar and chips of one piece
build_fragment(parent_file, parent_index, k, params) -> Surface
principal_extents(surface) -> (L, I, S)     extents along the principal axes [m]
fragments_per_parent(n_parents, count) -> list[int]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FitError, MeshError
from .surface import Surface

FRAG46_PARAMS = {
    "procedure": "frag46-v2",
    "seed": 46,
    "count": 46,
    "parent_d_eq_m": 1e-3,
    "centre": 0.4,
    "length": (0.5, 1.0),
    "width": (0.35, 0.6),
    "bottom": (0.4, 0.8),
    "tilt_deg": 15.0,
    "curvature": (0.3, 1.2),
    "scar_tilt_deg": 20.0,
    "scar_offset": 0.15,
    "scar_stretch": (1.0, 1.5),
    "scar_depth": (0.4, 0.7),
    "scar_opening": (0.7, 0.85),
    "rib_amplitude": 0.02,
    "rib_wavelength": (0.25, 0.45),
    "roughness": 0.01,
    "hurst": 0.8,
    "rough_waves": 24,
    "chips": (1, 3),
    "chip_radius": (0.30, 0.55),
    "chip_cos_max": 0.45,
    "size_range": (0.2, 1.0),
    "voxels_across": 160,
    "noise": 0.05,
    "psf_sigma": 0.6,
    "median_size": 3,
    "target_faces": 1500,
    "attempts": 20,
}


def fragments_per_parent(n_parents: int, count: int) -> list[int]:
    """How many fragments each parent gives (the first ones one more): 18, 46 → 10×3 + 8×2."""
    base, extra = divmod(count, n_parents)
    return [base + (1 if p < extra else 0) for p in range(n_parents)]


def _unit(v):
    return v / np.linalg.norm(v)


def _random_frame(rng):
    a = _unit(rng.normal(size=3))
    u = _unit(np.cross(a, _unit(rng.normal(size=3))))
    return a, u, np.cross(a, u)


def _tilt(n, rng, max_deg):
    axis = _unit(np.cross(n, _unit(rng.normal(size=3))))
    ang = np.deg2rad(rng.uniform(0, max_deg))
    return _unit(n * np.cos(ang) + np.cross(axis, n) * np.sin(ang))


class _Roughness:
    """Self-affine height field h(x) = Σ_j A_j cos(k_j·x + ψ_j) [m] (module doc, step 4).

    ``k`` (m, 3) wave vectors [1/m], ``amp`` (m,) [m], ``psi`` (m,) phases; no waves
    (the default) give h ≡ 0.
    """

    def __init__(self, k=None, amp=None, psi=None):
        self.k = np.zeros((0, 3)) if k is None else np.asarray(k, float)
        self.amp = np.zeros(0) if amp is None else np.asarray(amp, float)
        self.psi = np.zeros(0) if psi is None else np.asarray(psi, float)

    @classmethod
    def draw(cls, rng, size: float, rms: float, hurst: float, n_waves: int) -> _Roughness:
        """Waves with |k| log-uniform in 2π/(size, size/16), A ∝ |k|^−(1+hurst), rms ``rms``."""
        kmag = 2 * np.pi / size * np.exp(rng.uniform(0.0, np.log(16.0), n_waves))
        dirs = rng.normal(size=(n_waves, 3))
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        amp = kmag ** -(1.0 + hurst)
        amp *= rms / np.sqrt(0.5 * np.sum(amp**2))  # rms of Σ A cos(·) with random phases
        return cls(dirs * kmag[:, None], amp, rng.uniform(0, 2 * np.pi, n_waves))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros(len(x))
        for kj, aj, pj in zip(self.k, self.amp, self.psi, strict=True):
            out += aj * np.cos(x @ kj + pj)
        return out


class _Scar:
    """Conchoidal scar: φ_scar(x) > 0 outside the ellipsoid |S·Qᵀ(x − q)| = R_c, with
    concentric ribs of amplitude ``rib`` [m] and wavelength ``lam`` [m] in the distance
    from its axis. ``frame`` (3, 3) rows (a', u', w') with w' the scar axis, ``stretch``
    the semi-axis factor along a'."""

    def __init__(self, q, frame, rc, stretch, rib, lam, rib_phase):
        self.q, self.frame, self.rc = np.asarray(q, float), np.asarray(frame, float), rc
        self.stretch, self.rib, self.lam, self.rib_phase = stretch, rib, lam, rib_phase

    def __call__(self, x: np.ndarray) -> np.ndarray:
        y = (x - self.q) @ self.frame.T
        y[:, 0] /= self.stretch
        r = np.linalg.norm(y, axis=1)
        perp = np.hypot(y[:, 0], y[:, 1])
        return r - self.rc + self.rib * np.sin(2 * np.pi * perp / self.lam + self.rib_phase)


class _Fragment:
    """φ(x) of one fragment: parent ∩ rough fracture cell ∩ outside the scar, minus chips.

    ``planes``: list of (n, p, κ) curved fracture faces; ``scar``: a :class:`_Scar` or
    None; ``rough``: a :class:`_Roughness` added to every fracture face; ``chips``: list
    of (q, ρ) balls removed.
    """

    def __init__(self, parent, planes, chips=(), scar=None, rough=None):
        self.parent = parent
        self.planes = planes
        self.chips = list(chips)
        self.scar = scar
        self.rough = _Roughness() if rough is None else rough
        self.meta = {}

    def parts(self, x):
        """φ of the parent and of each fracture face at x (n, 3): list of (n,) arrays."""
        h = self.rough(x)
        out = [self.parent(x)]
        for n, p, kappa in self.planes:
            d = x - p
            dn = d @ n
            perp2 = np.einsum("ij,ij->i", d, d) - dn * dn
            out.append(-(dn + 0.5 * kappa * perp2) - h)
        if self.scar is not None:
            out.append(self.scar(x) + h)
        return out

    def __call__(self, x):
        x = np.asarray(x, float).reshape(-1, 3)
        phi = np.minimum.reduce(self.parts(x))
        for q, rho in self.chips:
            phi = np.minimum(phi, np.linalg.norm(x - q, axis=1) - rho)
        return phi


def _parent_implicit(parent_file: Path, d_eq: float):
    """Parent's inside function scaled to volume-equivalent diameter ``d_eq`` [m], and a
    dense sample (level-5 icosphere vertices) of its surface."""
    from .anm import anm_to_surface, read_anm
    from .surface import equivalent_diameter
    from .voxelise import anm_implicit

    _, coeffs = read_anm(parent_file)
    ref = anm_to_surface(coeffs, level=5, unit=1.0)
    scale = d_eq / equivalent_diameter(ref.volume)
    return anm_implicit(coeffs, scale), ref.vertices * scale


def _grid(lo, hi, h):
    g = [np.arange(lo[k] - h, hi[k] + 2 * h, h) for k in range(3)]
    return np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)


def _cell(parent, D, rng, params) -> _Fragment:
    """Steps 2–4 of the module doc: the rough fracture cell with its conchoidal scar."""
    a, u, w = _random_frame(rng)
    d = _unit(rng.normal(size=3))
    th = np.arccos(np.clip(d[2], -1, 1))
    r_d = parent.radius(np.array([th]), np.array([np.arctan2(d[1], d[0])]))[0]
    x0 = rng.uniform(0, params["centre"]) * r_d * d
    L = rng.uniform(*params["length"]) * D
    W = rng.uniform(*params["width"]) * D
    hw = 0.5 * W
    eta = rng.uniform(*params["scar_depth"])
    rc = rng.uniform(*params["scar_opening"]) * hw / np.sqrt(2 * eta - eta * eta)
    depth = eta * rc
    t_b = rng.uniform(*params["bottom"]) * hw
    # the scar bottom sits at x0; the back face T_b below it, the front face at its opening
    faces = ((a, x0 + a * L / 2), (-a, x0 - a * L / 2), (u, x0 + u * hw), (-u, x0 - u * hw),
             (-w, x0 - w * t_b), (w, x0 + w * depth))  # fmt: skip
    planes = []
    for n0, p in faces:
        n = _tilt(n0, rng, params["tilt_deg"])
        kappa = rng.choice([-1.0, 1.0]) * rng.uniform(*params["curvature"]) / D
        planes.append((n, p, kappa))
    axis = _tilt(w, rng, params["scar_tilt_deg"])
    a2 = _unit(a - (a @ axis) * axis)
    frame = np.stack([a2, np.cross(axis, a2), axis])
    off = params["scar_offset"] * hw * rng.uniform(-1, 1, 2)
    q = x0 + axis * rc + off[0] * a2 + off[1] * frame[1]
    lam = rng.uniform(*params["rib_wavelength"]) * hw
    scar = _Scar(q, frame, rc, rng.uniform(*params["scar_stretch"]),
                 params["rib_amplitude"] * hw, lam, rng.uniform(0, 2 * np.pi))  # fmt: skip
    rough = _Roughness.draw(rng, D, params["roughness"] * hw, params["hurst"],
                            params["rough_waves"])  # fmt: skip
    frag = _Fragment(parent, planes, scar=scar, rough=rough)
    frag.meta = {"length_m": L, "width_m": W, "bottom_m": t_b, "scar_radius_m": rc,
                 "scar_depth_m": depth, "scar_stretch": scar.stretch,
                 "rib_wavelength_m": lam, "parent_extent_m": D}  # fmt: skip
    return frag


def fragment_plan(parent, parent_pts: np.ndarray, rng, params: dict) -> _Fragment:
    """Draw the fracture cell, conchoidal scar and edge chips of one fragment (steps 2–5).

    ``parent`` the parent's inside function [m], ``parent_pts`` (n, 3) [m] a dense sample
    of its surface. An empty cell (fewer than 50 inside points on the coarse grid) comes
    back with ``meta == {}``.
    """
    lo, hi = parent_pts.min(axis=0), parent_pts.max(axis=0)
    D = float((hi - lo).max())
    frag = _cell(parent, D, rng, params)
    h = D / 48
    X = _grid(lo, hi, h)
    parts = np.stack(frag.parts(X), 0)
    phi = parts.min(axis=0)
    inside = phi > 0
    if inside.sum() < 50:
        frag.meta = {}
        return frag
    pin = X[inside]
    c = pin.mean(axis=0)
    _, evecs = np.linalg.eigh(np.cov((pin - c).T))
    proj = (pin - c) @ evecs
    T = float((proj.max(axis=0) - proj.min(axis=0)).min())
    band = np.abs(phi) < 0.75 * h
    active = (parts - phi[None] < 1.5 * h).sum(axis=0)
    pb = X[band]
    grad = np.zeros((len(pb), 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = 0.5 * h
        grad[:, k] = (frag(pb + e) - frag(pb - e)) / h
    n_out = -grad / np.maximum(np.linalg.norm(grad, axis=1), 1e-30)[:, None]
    rad = pb - c
    dist = np.linalg.norm(rad, axis=1)
    cosang = np.einsum("ij,ij->i", n_out, rad) / np.maximum(dist, 1e-30)
    cand = np.nonzero((active[band] >= 2) & (cosang < params["chip_cos_max"])
                      & (dist > 0.5 * dist.max()))[0]  # fmt: skip
    n_chips = int(rng.integers(params["chips"][0], params["chips"][1] + 1))
    rng.shuffle(cand)
    chips = []
    for i in cand:
        if len(chips) >= n_chips:
            break
        rho = rng.uniform(*params["chip_radius"]) * T
        q = pb[i] + 0.2 * rho * n_out[i]
        if all(np.linalg.norm(q - q2) > 2 * max(rho, r2) for q2, r2 in chips):
            chips.append((q, rho))
    frag.chips = chips
    frag.meta.update({"n_chips": len(chips), "thickness_m": T})
    return frag


def principal_extents(surface: Surface) -> tuple[float, float, float]:
    """Extents (L ≥ I ≥ S) of the vertices along the principal axes of their covariance [m]."""
    v = surface.vertices - surface.vertices.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov(v.T))
    p = v @ vecs
    e = np.sort(p.max(axis=0) - p.min(axis=0))[::-1]
    return float(e[0]), float(e[1]), float(e[2])


def _accept(s: Surface) -> str | None:
    """Why the CT surface ``s`` is not a usable member (step 7), or None if it is."""
    from .parameterise import parameterise
    from .validate import surface_defects

    rep = surface_defects(s.vertices, s.faces)
    if not rep["valid"]:
        return "invalid surface: " + "; ".join(rep["defects"])
    try:
        st = parameterise(s.vertices, s.faces).stats
    except FitError as exc:
        return f"no sphere map: {exc}"
    if not st["bijective"]:
        return f"sphere map not bijective ({st['flipped_faces']} flipped faces)"
    return None


def build_fragment(
    parent_file: str | Path, parent_index: int, k: int, params: dict = FRAG46_PARAMS
) -> Surface:
    """Fragment ``k`` of parent number ``parent_index`` (0-based among the 18), as a CT surface.

    Deterministic in (params["seed"], parent_index, k). Up to ``params["attempts"]``
    attempts are drawn until the piece passes step 7 of the module doc; the attempt used
    and the cell's parameters are in ``meta``. Raises MeshError if none does.
    """
    from .ct import ct_pipeline
    from .voxelise import render_implicit

    parent_file = Path(parent_file)
    parent, parent_pts = _parent_implicit(parent_file, params["parent_d_eq_m"])
    lo, hi = parent_pts.min(axis=0), parent_pts.max(axis=0)
    D = float((hi - lo).max())
    lo_r, hi_r = params["size_range"]
    X = _grid(lo, hi, D / 64)  # coarse sampling for the piece's bounding box
    last = "no attempt"
    for attempt in range(params["attempts"]):
        rng = np.random.default_rng([params["seed"], parent_index, k, attempt])
        frag = fragment_plan(parent, parent_pts, rng, params)
        if not frag.meta:
            last = "empty cell"
            continue
        pin = X[frag(X) > 0]
        if len(pin) < 100:
            last = "piece too small"
            continue
        blo, bhi = pin.min(axis=0) - D / 64, pin.max(axis=0) + D / 64
        vox = float((bhi - blo).max()) / params["voxels_across"]
        vol, origin = render_implicit(
            frag,
            blo,
            bhi,
            vox,
            psf_sigma=params["psf_sigma"],
            noise=params["noise"],
            seed=params["seed"] * 100003 + parent_index * 101 + k,
        )
        try:
            (s,) = ct_pipeline(
                vol,
                vox,
                origin=origin,
                median_size=params["median_size"],
                target_faces=params["target_faces"],
                max_grains=1,
                name=f"frag46-{parent_index:02d}-{k}",
                source=str(parent_file),
            )
        except MeshError as exc:
            last = str(exc)
            continue
        L, _, _ = principal_extents(s)
        ratio = L / D
        if not lo_r <= ratio <= hi_r:
            last = f"size ratio {ratio:.2f} outside {lo_r}-{hi_r}"
            continue
        why = _accept(s)
        if why is not None:
            last = why
            continue
        meta = dict(s.meta)
        meta.update(frag.meta)
        meta.update({"parent_file": parent_file.name, "parent_index": parent_index,
                     "fragment": k, "attempt": attempt, "size_ratio": ratio})  # fmt: skip
        return Surface(s.vertices, s.faces, s.name, s.source, meta)
    raise MeshError(
        f"{parent_file}: fragment {k} failed after {params['attempts']} attempts ({last})"
    )

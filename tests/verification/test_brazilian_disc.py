"""A Brazilian disc (D = 1 mm, t = 0.4 mm, ~2000 tets) between the platens with the
default (Mohr–Coulomb) interfaces: the first interface fails inside the disc on the loaded
diameter, more than half a radius from the platens (the closed form's tension zone, not a
contact), and the peak lies
above the line-load closed form σ_t = 2F/(πDt), which flat platens raise (they load an
arc, not a line) and a facet-bound crack raises further.

Measured (this scene, 16 µm of travel): first full failure 0.03 R off the loaded
diameter, 0.66 R from the platens (the disc's radius is 1.19 R); peak 27.6 N against
15.9 N for σ_t = 25.3 MPa (1.74×); the disc then cracks but is still one piece of 97 % at
16 µm (docs/physics.md).
"""

from __future__ import annotations

import numpy as np

D, T = 1e-3, 0.4e-3


def _disc():
    """A closed disc surface, axis along x (the platens load along z)."""
    import trimesh

    from hpcfdem.meshing.tets import mesh_surface
    from hpcfdem.shapes.surface import Surface

    cyl = trimesh.creation.cylinder(radius=D / 2, height=T, sections=32)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    v, f = trimesh.remesh.subdivide_to_size(cyl.vertices, cyl.faces, max_edge=0.18 * D)
    disc = trimesh.Trimesh(v, f)
    disc.merge_vertices()
    return mesh_surface(Surface(disc.vertices, disc.faces, name="disc"))


def test_brazilian_disc_cracks_inside_on_the_loaded_diameter():
    from hpcfdem.fdem.scene import load_scene
    from hpcfdem.fdem.solver import crush

    sc = load_scene(None, ["grain.orient=false", "grain.equivalent_diameter=0",
                           "platens.velocity=1.0", "platens.max_displacement=8e-6",
                           "timestep.pair_mass_scaling=0.25", "output.snapshots=0"])
    res = crush(sc, _disc())
    s = res.summary
    assert s["status"] == "ok"
    assert abs(s["energy_balance_error"]) < 0.01
    ff = s["first_failure"]
    assert ff is not None
    # the disc's radius in grain radii R = (3V/4π)^⅓ of the disc
    r_disc = (D / 2) / (3 * np.pi * (D / 2) ** 2 * T / (4 * np.pi)) ** (1 / 3)
    assert ff["axis_distance_R"][0] < 0.15 * r_disc  # on the loaded diameter
    assert ff["platen_distance_R"][0] > 0.5 * r_disc  # inside, not at a contact
    f_line = 25.3e6 * np.pi * D * T / 2
    assert 1.0 < s["peak_force_N"] / f_line < 2.5

"""hpcfdem.shapes: grain surfaces, spherical harmonics, shape indices, mesh quality.

Sources and validation
  surface     Surface (vertices [m], faces), exact volume, area, centroid
  io          read_surface / write_surface: STL, OBJ, PLY, OFF, VTK/VTU, anm
  anm         Garboczi anm files: read_anm, write_anm, evaluate_anm
  validate    validate_surface: open/non-manifold/orientation/shells/genus/intersections/size;
              surface_defects: valid / defects of an output surface as it is (no repair)
  repair      repair_output: untangle a folded output locally, kept only if every index
              moves < 1 % (the record says what moved)
  star        is_star_shaped: ray test about the centroid, multi-hit fraction
  nonstar     strict census (every fold counts, trimesh ray-triangle test) of a data set
  ct          voxel stacks (npy, TIFF, slices, HDF5) → median, Otsu, labels, marching cubes,
              decimation to ~1500 triangles (fast-simplification), validated
  voxelise    virtual CT of an anm grain (render, blur, noise)
  fragments   the seeded frag46 procedure (rough cuts, conchoidal scar, chips, virtual CT)
  synthetic   random SH grains with a fractal degree spectrum (Wei et al. 2018)
  datasets    lbs82, frag46 by name, built once and cached
Spherical harmonics
  sh_basis    real orthonormal SH (stable recurrence), real ↔ complex anm coefficients
  sh_fit      fit_spherical r(θ,φ) (ray-cast radii on 4000 directions), fit_cartesian
              x,y,z(θ,φ), by least squares; condition number and sample-direction gap
  raycast     rays from one centre: outermost crossing, crossing count, located face
  parameterise  bijective map of a genus-0 surface onto the unit sphere (no flipped faces)
  geodesic    icosphere(k): 20·4^k faces; evaluate_on_geodesic(model, k) → Surface
  sh_model    SHModel, HDF5 and anm I/O
  reconstruct reconstruct(surface, variant, nmax, level) → (SHModel, Surface, stats);
              resample_on_geodesic: an input on the geodesic grid through its sphere map
  convergence error against run time over nmax (point-to-mesh distances, volume)
  geometry    point-surface distance (trimesh), within-distance test, one- and two-sided
              (Hausdorff) errors
Measures
  indices     shape_indices: L, I, S, elongation, flatness, Ar, sphericity, convexity, roundness
              (compared on 1280-triangle surfaces: ROUNDNESS_FACES)
  inscribed   largest inscribed sphere (distance field, 1 % of radius)
  curvature, roundness   discrete curvature (Meyer et al. 2003; angle deficit by trimesh),
              3-D roundness (Zhao & Wang)
  quality     n_A, n_H, valence of surface meshes
warn        the commands' warnings, one line each
The commands `hpcfdem shapes` and `hpcfdem grains`: hpcfdem.cli.shapes, hpcfdem.cli.grains
"""

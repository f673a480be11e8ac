"""hpcfdem.meshing: tetrahedral meshes of one grain and their cohesive topology.

tets.read_tet_mesh(path)            a gmsh .msh / meshio tet mesh → TetMesh
tets.mesh_surface(surface)          gmsh volume mesh of a closed Surface (boundary kept)
tets.normalise_grain(mesh, d)       centre, scale to equivalent diameter d, smallest axis → z
tets.load_grain_mesh(path, d)       surface or tet mesh file → normalised TetMesh
cohesive.split_for_cohesion(mesh)   split nodes, 6-node interface table, surface, adjacency
perturb.jitter_interior(mesh, f, seed)  interior nodes moved by f × shortest edge, tets positive
ordering.morton_order(mesh)         tet permutation along a Morton curve (locality)
"""

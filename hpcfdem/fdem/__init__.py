"""hpcfdem.fdem: cohesive FDEM crushing of one grain between rigid platens (serial, numba).

scene.load_scene(path, overrides) -> Scene    the frozen config (TOML, unknown keys rejected)
solver.crush(scene, mesh=None) -> CrushResult  the one-call API (mesh: path/Surface/TetMesh)
solver.build_stepper(scene, mesh) -> Stepper   the step in phases, for drivers and benches
state.build_state(topo, ...) -> State          flat arrays of a run
kernels_split                                  vectorised tet and leapfrog kernels (the step)
kernels / kernels_cohesive / kernels_gather    reference tet kernels; interface kernels
                                               (serial, per slot); cohesive_pair: the law
contact / damping                              platen and fragment contact; relative damping
timestep.stable_time_step(...)                 computed dt and the constraint that set it
fragments.fragment_labels(...)                 connected components through unfailed faces
energy.EnergyLedger                            energies, dissipations, balance error
output.write_outputs(result, dir, scene)       summary.json, curve.csv/.h5, VTU fields
static_reference.platen_forces_static(...)     implicit linear T4/T10 platen solve (the
                                               independent reference of the Hertz runs)
"""

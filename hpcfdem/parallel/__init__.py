"""All MPI of hpcfdem: communicators, partitioning, halo exchange, parallel runs.

comm           init_mpi() (abort-on-exception hook), split_groups(), is_parallel_run()
exchange       non-blocking swap of numpy buffers with neighbours
h5             open_parallel(): h5py files with the mpio driver
partition      partition_tets(): sectors about the loading axis or METIS, balanced by
               tet + interface work, edge cut
halo_plan      build_plan(): interior / halo-compute / halo-receive interfaces, ghosts,
               per-interface force gather in global order (2 ranks = 1 rank bitwise)
domain         build_domain(): one rank's local State (owned nodes, then ghosts)
dd_stepper     ParallelStepper: the step in phases overlapping halo messages
crush_parallel crush_parallel(comm, scene, mesh), the `mpiexec hpcfdem crush` path
smoke          `hpcfdem smoke`: the launch check (MPI, halo, parallel HDF5)
"""

"""hpcfdem.campaign: every grain × SH variant × mesh level over MPI, one parallel HDF5 file.

Modules (one idea each)
-----------------------
tasks    CampaignConfig (TOML), build_tasks, predicted_cost, shard_tasks
stages   run_task: shape stage (SH fit once per grain × variant, geodesic surface,
         indices, mesh quality, tets) and crush stage (FDEM, domain-decomposed on groups)
store    the campaign file layout; create_store, open_store, write_task, read_campaign
driver   run_campaign: coordinator on rank 0 + workers (over hpcfdem.parallel.taskfarm),
         resume, failures, imbalance
worker   TaskWorker: a rank's tasks in a child process (no MPI), restarted after a crash,
         so a segfault or an OOM kill fails one task with its signal
compare  compare_campaigns: two files dataset by dataset, timings and placement left out
merge    merge_shards: SLURM array shards into one file (copy or virtual datasets)
weibull  weibull_fit and Weibull plot points (shape indices, crushing strength)
The command ``hpcfdem campaign JOB.toml --out FILE.h5 [--resume] [--shard i/n]``,
``campaign merge`` and ``campaign compare``: hpcfdem.cli.campaign.
"""

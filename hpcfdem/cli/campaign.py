"""``hpcfdem campaign``: run a campaign over MPI, merge SLURM shard files, compare files.

    mpiexec -n N hpcfdem campaign JOB.toml --out FILE.h5 [--resume] [--shard i/n]
    hpcfdem campaign merge SHARD.h5... --out FILE.h5 [--virtual]
    hpcfdem campaign compare A.h5 B.h5     (exit 1 when a dataset differs)

Only argument parsing lives here; the work is in :mod:`hpcfdem.campaign.driver`,
:mod:`hpcfdem.campaign.merge` and :mod:`hpcfdem.campaign.compare` (imported when the
command runs).
"""

from __future__ import annotations

import json
import sys


def _run(args) -> int:
    from ..errors import ConfigError

    if args.job == "compare":
        return _compare(args.shards)
    if not args.out:
        raise ConfigError(f"campaign {args.job}: give the output file with --out FILE.h5")
    if args.job == "merge":
        from ..campaign.merge import merge_shards

        if not args.shards:
            raise ConfigError("campaign merge: give the shard files to merge")
        summary = merge_shards(args.shards, args.out, virtual=args.virtual)
        print(json.dumps(summary))
        return 0 if summary["missing"] == 0 else 1
    if args.shards:
        raise ConfigError(f"campaign: unexpected arguments {args.shards}")
    from ..campaign.driver import check_comm, run_campaign
    from ..campaign.tasks import load_campaign, parse_shard
    from ..parallel.comm import init_mpi

    cfg = load_campaign(args.job, args.set)
    shard = parse_shard(args.shard) if args.shard else (0, 1)
    comm = init_mpi()
    check_comm(comm)
    summary = run_campaign(cfg, args.out, comm, resume=args.resume, shard=shard,
                           retry_failed=args.retry_failed,
                           progress=None if args.quiet else sys.stderr)
    if comm.Get_rank() == 0:
        print(json.dumps(summary))
    return 0


def _compare(files: list[str]) -> int:
    """Print one line per dataset (equal / differs and how), then a JSON summary."""
    from ..campaign.compare import compare_campaigns
    from ..campaign.store import read_campaign
    from ..errors import ConfigError

    if len(files) != 2:
        raise ConfigError("campaign compare: give exactly two campaign files, "
                          "e.g. `hpcfdem campaign compare a.h5 b.h5`")
    rows = compare_campaigns(read_campaign(files[0]), read_campaign(files[1]))
    width = max(len(name) for name, _, _ in rows)
    for name, ok, why in rows:
        print(f"{name:<{width}}  {'equal ' if ok else 'DIFFERS'}  {why}")
    differ = [name for name, ok, _ in rows if not ok]
    print(json.dumps({"datasets": len(rows), "equal": len(rows) - len(differ),
                      "differ": differ}))
    return 1 if differ else 0


def register(sub, help_: str) -> None:
    """Add ``hpcfdem campaign`` to the CLI."""
    p = sub.add_parser(
        "campaign",
        help=help_,
        description="Run JOB.toml over the MPI ranks of this job into one parallel HDF5 "
        "file, or `hpcfdem campaign merge SHARD.h5... --out FILE.h5`, or "
        "`hpcfdem campaign compare A.h5 B.h5` (every dataset but timings and placement).",
    )
    p.add_argument("job", help="campaign TOML file (or the word `merge` or `compare`)")
    p.add_argument("shards", nargs="*", help="with `merge`: the shard files; with "
                   "`compare`: the two campaign files")
    p.add_argument("--out", help="output HDF5 file (run and merge)")
    p.add_argument("--resume", action="store_true",
                   help="continue an existing file, skipping finished tasks")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume, run the tasks recorded as failed again")
    p.add_argument("--shard", help="run shard i of n of the task list (i/n, 0-based)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a campaign key (e.g. shape.levels=[80])")
    p.add_argument("--virtual", action="store_true",
                   help="merge: HDF5 virtual datasets instead of a copy")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_run)

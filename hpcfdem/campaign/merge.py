"""Combine the shard files of a SLURM array campaign into one campaign file.

Each array task runs ``hpcfdem campaign JOB.toml --shard i/n --out shard_i.h5``; shard
i holds the rows of its own tasks (``/meta/task_index`` gives their global index) and
every grain row. :func:`merge_shards` checks that the shards belong to one campaign
(same layout, configuration, task list and shard count) and writes a file with the
layout of an unsharded run (rows in global task order), either

* as a **copy** (default): every per-task row copied into place, a self-contained file;
* as **HDF5 virtual datasets** (``virtual=True``): the per-task datasets map, in runs of
  consecutive rows, onto the shard files (kept beside the merged file; paths relative
  when they share its folder); nothing is copied.

/grains is combined from the shards (the rows each shard filled), /weibull is
recomputed over all finished rows, and the run records of every shard are kept in
/meta/runs with their shard label. A task no shard finished stays pending (``done``
0) and is counted in the returned ``missing``.

Public
------
merge_shards(shards, out, virtual=False) -> dict    summary (tasks, done, failed, missing)
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import StoreError
from .store import LAYOUT, _column_attrs, _schema, _write_task_table, weibull_tables
from .tasks import build_tasks, campaign_from_dict, shard_tasks, task_list_digest


def _runs(idx: np.ndarray) -> list[tuple[int, int, int]]:
    """Consecutive runs of a sorted index array as (shard row start, global start, length)."""
    out = []
    start = 0
    for k in range(1, len(idx) + 1):
        if k == len(idx) or idx[k] != idx[k - 1] + 1:
            out.append((start, int(idx[start]), k - start))
            start = k
    return out


def merge_shards(shards, out, virtual: bool = False) -> dict:
    """Merge shard files into ``out`` (see the module docstring); returns a summary dict.

    Raises :class:`StoreError` when a file is not a shard of the same campaign, or when
    two files are the same shard.
    """
    import h5py

    from ..provenance import provenance

    paths = [Path(p) for p in shards]
    if not paths:
        raise StoreError("merge: no shard files given")
    infos = []
    for p in paths:
        try:
            with h5py.File(p, "r") as f:
                a = dict(f.attrs)
                names = np.char.decode(f["grains/name"][...])
                datasets = np.char.decode(f["grains/dataset"][...])
                tidx = f["meta/task_index"][...]
        except (OSError, KeyError) as exc:
            raise StoreError(f"{p}: not a readable campaign shard ({exc})") from None
        if a.get("layout") != LAYOUT:
            raise StoreError(f"{p}: not an hpcfdem campaign file")
        infos.append((p, a, list(zip(datasets, names, strict=True)), tidx))
    p0, a0, grains, _ = infos[0]
    cfg = campaign_from_dict(json.loads(a0["config_json"]), f"{p0}:config_json")
    all_tasks = build_tasks(cfg, grains)
    seen: dict[int, Path] = {}
    n_shards = None
    for p, a, g, tidx in infos:
        i, n = (int(x) for x in str(a["shard"]).split("/"))
        if a["config_json"] != a0["config_json"] or g != grains:
            raise StoreError(f"{p}: another campaign than {p0} (configuration or grains differ)")
        if n_shards not in (None, n):
            raise StoreError(f"{p}: shard {i}/{n}, but {p0} is one of {n_shards}")
        n_shards = n
        if i in seen:
            raise StoreError(f"{p}: shard {i}/{n} given twice (also {seen[i]})")
        seen[i] = p
        mine = shard_tasks(all_tasks, i, n) if n > 1 else all_tasks
        if a["task_digest"] != task_list_digest(mine) or not np.array_equal(
                tidx, [t.index for t in mine]):
            raise StoreError(f"{p}: its task list is not shard {i}/{n} of the campaign")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    T, G = len(all_tasks), len(grains)
    schema = _schema(cfg, T, G)
    per_task = [k for k, (shape, _, _) in schema.items()
                if k.split("/")[0] in ("meta", "shapes", "meshes", "crush")
                and k not in ("crush/disp_grid", "meta/task_index", "meta/runs")
                and shape[0] == T]
    table = {"meta/dataset", "meta/grain", "meta/variant", "meta/grain_index",
             "meta/level", "meta/nmax", "meta/predicted_cost_s", "meta/size_m"}
    runs = []
    with h5py.File(out, "w") as f:
        for name, (shape, dtype, fill) in schema.items():
            if virtual and name in per_task and name not in table:
                continue
            f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=fill)
        _write_task_table(f, all_tasks)
        for p, a, _g, tidx in infos:
            with h5py.File(p, "r") as s:
                if not virtual:
                    for name in per_task:
                        if name not in table:
                            f[name][tidx] = s[name][...]
                src_grains = s["grains"]
                filled = np.isfinite(src_grains["d_eq_m"][...]) | (
                    src_grains["source"][...] != b"")
                for name in ("source", "volume_m3", "d_eq_m", "star_shaped",
                             "multi_hit_fraction"):
                    col = src_grains[name][...]
                    dst = f[f"grains/{name}"]
                    for gi in np.flatnonzero(filled):
                        dst[gi] = col[gi]
                # the source-surface rows are written by the shard that ran the grain
                have = np.isfinite(src_grains["indices"][...]).any(axis=1)
                for name in ("indices", "area_pdf", "height_pdf", "valence_hist"):
                    col = src_grains[name][...]
                    for gi in np.flatnonzero(have):
                        f[f"grains/{name}"][gi] = col[gi]
                f["grains/name"][...] = s["grains/name"][...]
                f["grains/dataset"][...] = s["grains/dataset"][...]
                if "crush/disp_grid" in s:
                    f["crush/disp_grid"][...] = s["crush/disp_grid"][...]
                for r in s["meta/runs"][...]:
                    if r:
                        runs.append(dict(json.loads(r), shard=str(a["shard"]),
                                         shard_file=str(p)))
        if virtual:
            for name in per_task:
                if name in table:
                    continue
                shape, dtype, fill = schema[name]
                layout = h5py.VirtualLayout(shape=shape, dtype=dtype)
                for p, _a, _g, tidx in infos:
                    src_path = (os.path.relpath(p.resolve(), out.resolve().parent)
                                if p.resolve().parent == out.resolve().parent
                                else str(p.resolve()))
                    vs = h5py.VirtualSource(src_path, name, shape=(len(tidx), *shape[1:]))
                    for s0, g0, n in _runs(tidx):
                        layout[g0:g0 + n] = vs[s0:s0 + n]
                f.create_virtual_dataset(name, layout, fillvalue=fill)
        _column_attrs(f, cfg)
        for k, v in a0.items():
            if k not in ("shard", "task_digest"):
                f.attrs[k] = v
        f.attrs["task_digest"] = task_list_digest(all_tasks)
        f.attrs["shard"] = "0/1"
        if len(runs) > f["meta/runs"].shape[0]:
            raise StoreError(f"{out}: {len(runs)} run records exceed /meta/runs")
        for i, r in enumerate(runs):
            f["meta/runs"][i] = json.dumps(r).encode()[:16384]
        f.attrs["merged_from"] = json.dumps([str(p) for p, *_ in infos])
        f.attrs["merge_virtual"] = int(bool(virtual))
        for k, v in provenance().items():
            f.attrs[f"merge_{k}"] = v
        f.flush()
        weibull = True
        try:
            for name, arr in weibull_tables(f).items():
                f[f"weibull/{name}"][...] = arr
            f["weibull/done"][0] = 1
        except Exception:
            weibull = False
        done = f["meta/done"][...].astype(bool)
        status = f["meta/status"][...]
    return {"out": str(out), "shards": len(infos), "of": n_shards, "tasks": T,
            "done": int(done.sum()), "failed": int(np.sum(done & (status == 2))),
            "missing": int(T - done.sum()), "virtual": bool(virtual), "weibull": weibull}

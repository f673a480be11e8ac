"""Compare two campaign files dataset by dataset, leaving out timings and placement.

A campaign's results must not depend on how it was scheduled: which rank ran a task,
whether its SH fit came from that rank's cache, whether the run was interrupted and
resumed, how often a task was tried. Two files of the same campaign must therefore be
equal in every dataset but these, which say *when*, *where* and *how long*:

    /meta         rank, attempt, t_start_unix, wall_s, shape_s, mesh_s, crush_s,
                  fit_reused, runs
    /shapes/fit   columns fit_time_s, param_time_s, eval_time_s
    /crush/summary column wall_s
    /shapes/stats_json  keys traceback (its frames name the process that ran the task)
                  and crush.s_per_step

Everything else is compared exactly (NaN equals NaN; the run is deterministic, so no
tolerance is needed).

Public
------
TIMING_DATASETS, TIMING_COLUMNS, TIMING_STATS    what is left out
comparable(data)             a read_campaign dict without the timing and placement parts
compare_campaigns(a, b)      [(dataset, equal, detail)] for every dataset of either file
"""

from __future__ import annotations

import json

import numpy as np

TIMING_DATASETS = frozenset({
    "meta/rank", "meta/attempt", "meta/t_start_unix", "meta/wall_s", "meta/shape_s",
    "meta/mesh_s", "meta/crush_s", "meta/fit_reused", "meta/runs",
})
TIMING_COLUMNS = {"shapes/fit": ("fit_time_s", "param_time_s", "eval_time_s"),
                  "crush/summary": ("wall_s",)}
TIMING_STATS = {"traceback": None, "crush": ("s_per_step",)}


def _strip_stats(text: str) -> str:
    """One stats_json row without its timing keys, re-encoded with sorted keys."""
    if not text:
        return text
    st = json.loads(text)
    for key, sub in TIMING_STATS.items():
        if sub is None:
            st.pop(key, None)
        elif isinstance(st.get(key), dict):
            for k in sub:
                st[key].pop(k, None)
    return json.dumps(st, sort_keys=True)


def comparable(data: dict) -> dict[str, np.ndarray]:
    """The datasets of a :func:`hpcfdem.campaign.store.read_campaign` dict that must not
    depend on scheduling: the timing datasets dropped, the timing columns of the tables
    cut out (the remaining column names travel in ``<name>@columns``), the timing keys
    of every stats_json row removed."""
    out: dict[str, np.ndarray] = {}
    for name, arr in data.items():
        if name == "attrs" or "@" in name or name in TIMING_DATASETS:
            continue
        if name in TIMING_COLUMNS:
            cols = list(data[f"{name}@columns"])
            keep = [i for i, c in enumerate(cols) if c not in TIMING_COLUMNS[name]]
            arr = arr[:, keep]
        elif name == "shapes/stats_json":
            arr = np.array([_strip_stats(str(s)) for s in arr], dtype=object)
        out[name] = arr
    return out


def _equal(x: np.ndarray, y: np.ndarray) -> tuple[bool, str]:
    if x.shape != y.shape:
        return False, f"shape {x.shape} vs {y.shape}"
    if x.dtype.kind == "f":
        same = (x == y) | (np.isnan(x) & np.isnan(y))
    else:
        same = x == y
    same = np.asarray(same)
    if same.all():
        return True, f"{x.size} values equal"
    rows = np.flatnonzero(~same.reshape(len(same), -1).all(axis=1)) if same.ndim else [0]
    return False, f"{int((~same).sum())} of {x.size} values differ, rows {list(rows[:8])}"


def compare_campaigns(a: dict, b: dict) -> list[tuple[str, bool, str]]:
    """Dataset-by-dataset comparison of two read_campaign dicts (timing left out).

    Returns one ``(dataset, equal, detail)`` per dataset of either file, sorted by name;
    a dataset in only one file is unequal.
    """
    ca, cb = comparable(a), comparable(b)
    out = []
    for name in sorted(set(ca) | set(cb)):
        if name not in ca or name not in cb:
            out.append((name, False, "only in " + ("the first" if name in ca else "the second")))
            continue
        out.append((name, *_equal(ca[name], cb[name])))
    return out

"""``hpcfdem bench NAME``: benchmarks, one JSON object per run on stdout.

Each benchmark is a module ``hpcfdem.bench.<name>`` with ``register(subparsers)``; the
ones not built yet are not listed.
"""

from __future__ import annotations

BENCHES = ("shapes", "fdem", "kernels", "campaign", "accuracy", "stability", "scene_cost",
           "partition")


def register(sub) -> None:
    """Add ``hpcfdem bench`` and the available benchmarks to the CLI."""
    from ..cli import register_group

    register_group(sub, "bench", "benchmarks (JSON output)",
                   tuple(f"hpcfdem.bench.{b}" for b in BENCHES), "bench_command", "BENCHMARK")

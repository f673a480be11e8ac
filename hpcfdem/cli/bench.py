"""``hpcfdem bench NAME``: benchmarks, one JSON object per run on stdout.

Each benchmark is a module ``hpcfdem.bench.<name>`` with ``register(subparsers)``.
"""

from __future__ import annotations

BENCHES = ("shapes", "fdem", "crush", "kernels", "campaign", "accuracy", "stability", "scene_cost",
           "partition")


def register(sub, help_: str) -> None:
    """Add ``hpcfdem bench`` and every benchmark to the CLI."""
    from . import module_registrars, register_group

    register_group(sub, "bench", help_, module_registrars(f"hpcfdem.bench.{b}" for b in BENCHES),
                   "bench_command", "BENCHMARK")

"""Shared helpers of the benchmark scripts: machine facts, repeated timing, result rows.

Every benchmark prints time and error together and a ratio to a baseline
measured in the same run; with ``--json PATH`` it also writes its rows so that
``tomocompare bench`` can assemble BENCHMARKS.md and the Pareto plots.
A row is a dict with at least ``stage, case, setting, time_s, error, error_metric``
and, where a baseline exists, ``baseline_time_s`` and ``ratio`` (baseline / this).
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

from tomocompare.commands.bench import machine as _machine


def machine() -> dict:
    """Cores, CPU model, Python and the git commit, for the results header (``tomocompare bench``'s own)."""
    return _machine(Path(__file__).parent)


def median_time(fn, *, repeats: int = 3, warmup: int = 1):
    """Median wall-clock seconds of ``fn()`` over ``repeats`` runs after ``warmup`` runs; returns (median, last result)."""
    result = None
    for _ in range(warmup):
        result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def write_rows(rows: list[dict], path) -> None:
    """Write result rows as JSON (atomically)."""
    if path is None:
        return
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"machine": machine(), "rows": rows}, indent=1, default=float))
    os.replace(tmp, path)

"""Timing helpers: medians of repeats, and ratios of two workloads measured side by side.

The machine is shared, so absolute times drift from run to run; a ratio of two workloads timed in
alternation within one process (A, B, A, B, ...) is what the benchmark reports as its figure, with
the median over the repeats.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass


def per_call(fn: Callable[[], object], number: int) -> float:
    """Wall time of one call of ``fn`` [s], from ``number`` calls in a row (GC paused)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        return (time.perf_counter() - t0) / number
    finally:
        if enabled:
            gc.enable()


def calibrate(fn: Callable[[], object], target: float = 0.02) -> int:
    """A call count making one timing of ``fn`` last about ``target`` [s]."""
    n = 1
    while True:
        dt = per_call(fn, n) * n
        if dt >= target or n >= 1 << 22:
            return max(1, int(n * target / max(dt, 1e-9)))
        n *= 4


@dataclass(frozen=True)
class Comparison:
    """Median per-call times [s] of workloads timed in alternation, and their median ratios."""

    times: dict[str, float]
    ratios: dict[str, float]
    repeats: int

    def to_dict(self) -> dict[str, object]:
        return {"seconds_per_call": self.times, "ratios": self.ratios, "repeats": self.repeats}


def side_by_side(
    cases: dict[str, Callable[[], object]],
    *,
    baseline: str,
    repeats: int = 7,
    number: dict[str, int] | int | None = None,
    target: float = 0.02,
) -> Comparison:
    """Time every case ``repeats`` times in alternation; ratios are case / ``baseline`` per repeat.

    ``number`` fixes the calls per timing (per case or for all); by default each case is
    calibrated to last about ``target`` [s] per timing.
    """
    for fn in cases.values():  # warm up (first-call caches, lazy imports, JIT compiles)
        for _ in range(3):
            fn()
    if number is None:
        counts = {k: calibrate(fn, target) for k, fn in cases.items()}
    elif isinstance(number, int):
        counts = dict.fromkeys(cases, number)
    else:
        counts = dict(number)
    samples: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeats):
        for k, fn in cases.items():
            samples[k].append(per_call(fn, counts[k]))
    ratios = {
        k: statistics.median(a / b for a, b in zip(samples[k], samples[baseline]))
        for k in cases
        if k != baseline
    }
    times = {k: statistics.median(v) for k, v in samples.items()}
    return Comparison(times=times, ratios=ratios, repeats=repeats)


def wall(fn: Callable[[], object], repeats: int = 3) -> tuple[float, object]:
    """Median wall time [s] of ``fn()`` over ``repeats`` calls, and the last result."""
    out: object = None
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out

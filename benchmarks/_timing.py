"""Timing shared by the benchmark scripts: the best of several rounds, in seconds per call."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeats: int, number: int | None = None, *,
            budget_s: float = 0.05) -> float:
    """The best mean seconds per call of ``fn`` over ``repeats`` rounds.

    Each round makes ``number`` calls, or, without ``number``, as many as fill about
    ``budget_s`` (measured from one warm-up call).
    """
    start = time.perf_counter()
    fn()  # warm up: caches, lazy imports
    if number is None:
        number = max(1, int(budget_s / max(time.perf_counter() - start, 1e-7)))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - start) / number)
    return min(times)

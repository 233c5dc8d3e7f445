"""How fast this host runs Python: a fixed pure-Python micro-benchmark (calls, integer
arithmetic, a dict, a list, attribute access - what a Python loop around a simulator does), so
that the ratios of benchmarks taken on different hosts can be read side by side
(docs/performance.md). The work never changes; a larger time is a slower host (or a busier one
at that moment: benchmarks print it before and after their runs)."""

from __future__ import annotations

import statistics
import time

ROUNDS = 1000  # iterations of the loop per measurement


class _Point:
    __slots__ = ("x", "y")

    def __init__(self, x: int, y: int):
        self.x, self.y = x, y


def _mix(a: int, b: int) -> int:
    return (a * 31 + b) % 1009


def _loop(rounds: int) -> int:
    counts: dict[int, int] = {}
    recent: list[int] = []
    point = _Point(1, 2)
    total = 0
    for i in range(rounds):
        x = _mix(i, point.x)
        counts[x % 97] = counts.get(x % 97, 0) + 1
        recent.append(x)
        if len(recent) > 32:
            recent.pop(0)
        point.x, point.y = point.y, x
        total += x if x & 1 else -x
    return total + len(counts) + sum(recent)


def python_speed_us(repeats: int = 15) -> float:
    """Median wall time of one ``ROUNDS``-iteration loop in microseconds (warmed up once)."""
    _loop(ROUNDS)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        _loop(ROUNDS)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6

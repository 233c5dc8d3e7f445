"""Real-time pacing: an observer that holds the stepping loop to the wall clock.

Each sample (a step of the slowest unit, ``sample_ns``) has a deadline on the wall clock,
``origin + t / speed``, and is late by how much the wall clock is past it when its outputs
exist. The loop works in windows of about ``WINDOW_S`` of wall time (a whole number of samples;
``run(progress_every_ns=window_ns)`` ends a batch at every window), because a batch per sample
costs more than a sample of the twin. After each window the pacer takes the lateness of each of
its samples, then sleeps (``time.sleep``, no busy wait) until one window before the deadline of
the window's end: the next window is computed ahead, so its samples exist before their
deadlines and reach a live viewer at most two windows early (the loop's start time is due one
window after the loop starts, so the first window is computed ahead as well). Late: no sleep, the run goes on at
once (no step is skipped; it catches up when the units are fast enough again). The first sample
later than ``WARN_LATE_S`` prints one warning. At the end of a run that did not fail the pacer
waits for the stop time's deadline, and the statistics go into ``sim.notes["realtime"]`` (the
recording's metadata) and :meth:`Pacer.statistics`; they take bounded memory
(:class:`master.distribution.Distribution`), so a run may go on until it is stopped.

``window_ns`` overrides the window: a run with an external unit paces every step of it (its
client gets one datagram per step on the wall clock, not a window's worth at once).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from master.distribution import Distribution
from master.observer import Observer

NS = 1_000_000_000


class Pacer(Observer):
    """Observer pacing a run to ``speed`` times real time, one check per ``sample_ns``."""

    WARN_LATE_S = 0.1  # later than this at a sample: the machine does not keep up, say so once
    WINDOW_S = 0.01  # wall time of one window of samples

    def __init__(
        self,
        speed: float,
        sample_ns: int,
        warn=None,
        clock=time.perf_counter,
        sleep=time.sleep,
        window_ns: int | None = None,
    ):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed, self.sample_ns = float(speed), int(sample_ns)
        samples = max(1, math.ceil(self.WINDOW_S * self.speed * NS / self.sample_ns))
        self.window_ns = int(window_ns) if window_ns else samples * self.sample_ns
        self._last_ns = 0
        self.warn = warn or (lambda text: print(text, file=sys.stderr))
        self.clock, self.sleep = clock, sleep
        self.origin: float | None = None
        self.lateness = Distribution()  # per sample: the wall clock past its deadline, >= 0
        self.warned = False
        self.wall_s = 0.0  # from the loop's start to the last sample

    def reads(self, sim) -> dict[str, list[str]]:
        return {}

    def on_start(self, sim) -> None:
        pass

    def on_loop_start(self, sim) -> None:
        # t = sim.t_ns is due one window after now: the first window is computed ahead too
        self.origin = self.clock() + (self.window_ns - sim.t_ns) / NS / self.speed
        self._last_ns = sim.t_ns

    def _deadline(self, t_ns: int) -> float:
        return self.origin + t_ns / NS / self.speed

    def on_output(self, unit, t_ns, outputs) -> None:
        pass

    def on_progress(self, t_ns: int) -> None:
        if self.origin is None:
            return
        now = self.clock()
        first = self._last_ns // self.sample_ns + 1  # the samples completed since last time
        times = np.arange(first, t_ns // self.sample_ns + 1) * self.sample_ns
        self._last_ns = t_ns
        late = np.maximum(now - (self.origin + times / NS / self.speed), 0.0)
        self.lateness.add(late)
        if len(late) and late.max() > self.WARN_LATE_S and not self.warned:
            self.warned = True
            self.warn(
                f"realtime: {late.max() * 1e3:.0f} ms behind the wall clock at t = "
                f"{t_ns / NS:.3f} s: this machine does not keep up with "
                f"{self.speed:g}x real time; the run goes on"
            )
        ahead = self._deadline(t_ns) - self.window_ns / NS / self.speed - now
        if ahead > 0:
            self.sleep(ahead)
        self.wall_s = self.clock() - self.origin

    @property
    def lateness_s(self) -> list[float]:
        """The lateness of each sample (s), of the first Distribution.EXACT samples."""
        return self.lateness.kept

    def statistics(self) -> dict[str, float]:
        """Samples, late samples, max and 99th percentile of the lateness (s)."""
        late = self.lateness
        return {
            "speed": self.speed,
            "sample_s": self.sample_ns / NS,
            "samples": late.count,
            "late_samples": late.positive,
            "lateness_max_s": late.max,
            "lateness_p99_s": late.percentile(99),
            "wall_s": self.wall_s,
        }

    def on_finish(self, sim, error) -> None:
        if self.origin is not None and error is None:
            rest = self._deadline(sim.t_ns) - self.clock()
            if rest > 0:
                self.sleep(rest)
            self.wall_s = self.clock() - self.origin
        sim.notes["realtime"] = {k: repr(v) for k, v in self.statistics().items()}

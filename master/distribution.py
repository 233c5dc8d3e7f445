"""Statistics of a stream of non-negative durations in bounded memory, for runs that go on until
they are stopped: the pacing's lateness per sample, an external unit's round trips.

The first EXACT samples are kept as they are, so a run of up to that many has exact
percentiles; beyond them the samples go into a histogram of log-spaced bins (bounded memory
whatever the length of the run), whose percentiles are the upper edge of the bin the rank falls
in: within RATIO - 1 (1 %) above the exact value. Zeros (a sample on time) are counted exactly.
The count, the number above zero, the sum and the maximum are always exact.
"""

from __future__ import annotations

import bisect
import math

import numpy as np


class Distribution:
    EXACT = 100_000  # samples kept as they are
    LOW_S, HIGH_S, RATIO = 1e-9, 1e5, 1.01  # the histogram's range and bin ratio

    def __init__(self):
        self._kept: list[float] = []
        self._edges = self.LOW_S * self.RATIO ** np.arange(
            math.ceil(math.log(self.HIGH_S / self.LOW_S) / math.log(self.RATIO)) + 1
        )
        self._edge_list = self._edges.tolist()
        self._bins = np.zeros(len(self._edges) + 1, dtype=np.int64)  # [0] below LOW_S
        self._zeros_binned = 0
        self.count = 0
        self.positive = 0  # samples above zero
        self.total = 0.0
        self.max = 0.0

    def add(self, values) -> None:
        values = np.asarray(values, dtype=float).ravel()
        if not len(values):
            return
        self.count += len(values)
        self.positive += int((values > 0).sum())
        self.total += float(values.sum())
        self.max = max(self.max, float(values.max()))
        room = self.EXACT - len(self._kept)
        if room > 0:
            self._kept.extend(values[:room].tolist())
            values = values[room:]
        if len(values):
            self._zeros_binned += int((values <= 0).sum())
            np.add.at(self._bins, np.searchsorted(self._edges, values[values > 0]), 1)

    def add_one(self, value: float) -> None:
        """One sample (the hot path: no numpy)."""
        self.count += 1
        self.total += value
        if value > 0:
            self.positive += 1
            if value > self.max:
                self.max = value
        if len(self._kept) < self.EXACT:
            self._kept.append(value)
        elif value <= 0:
            self._zeros_binned += 1
        else:
            self._bins[bisect.bisect_left(self._edge_list, value)] += 1

    @property
    def kept(self) -> list[float]:
        """The samples kept as they are (all of them while there are at most EXACT)."""
        return self._kept

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100): exact up to EXACT samples, then within 1 % above."""
        if not self.count:
            return 0.0
        if self.count <= self.EXACT:
            return float(np.percentile(self._kept, q))
        kept = np.sort(np.asarray(self._kept))
        rank = q / 100.0 * (self.count - 1)
        zeros = int((kept <= 0).sum()) + self._zeros_binned
        if rank < zeros:
            return 0.0
        counts = self._bins.copy()
        counts += np.bincount(np.searchsorted(self._edges, kept[kept > 0]), minlength=len(counts))
        at = int(np.searchsorted(np.cumsum(counts), rank - zeros, side="right"))
        edge = self._edges[min(at, len(self._edges) - 1)]
        return float(min(edge, self.max))

    def median(self) -> float:
        return self.percentile(50.0)

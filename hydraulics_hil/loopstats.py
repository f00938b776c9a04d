"""Loop timing and message-loss bookkeeping shared by the nodes (pure Python)."""
from __future__ import annotations

import math

import numpy as np


class Distribution:
    """Run-long distribution of a positive quantity [s] in log-spaced bins: O(1) per
    sample, bounded memory, and a summary that costs the same after an hour as after a
    second. (Percentiles over the raw samples took 22 ms per summary at 60,000 samples and
    45 ms at 300,000, blocking the node's executor once a second: a latency spike of its
    own making.) Resolution: PER_DECADE bins per decade, a percentile is within 0.6 % of
    the exact one; values below LO count as 0; the maximum is exact."""

    LO = 1.0e-7      # s
    DECADES = 8      # up to 10 s
    PER_DECADE = 200

    def __init__(self) -> None:
        self.counts = [0] * (self.DECADES * self.PER_DECADE + 2)
        self.n = 0
        self.max = 0.0
        self._log_lo = math.log10(self.LO)

    def append(self, value: float) -> None:
        if not value > self.LO:  # also NaN
            index = 0
        else:
            index = min(int((math.log10(value) - self._log_lo) * self.PER_DECADE) + 1, len(self.counts) - 1)
        self.counts[index] += 1
        self.n += 1
        if value > self.max:
            self.max = value

    def __len__(self) -> int:
        return self.n

    def percentile(self, q: float) -> float:
        """The q-th percentile [s] (q in 0..100): the geometric middle of its bin."""
        if self.n == 0:
            return math.nan
        rank = q / 100.0 * self.n
        total = 0
        for index, count in enumerate(self.counts):
            total += count
            if total >= rank and count:
                if index == 0:
                    return 0.0
                return min(10.0 ** (self._log_lo + (index - 0.5) / self.PER_DECADE), self.max)
        return self.max


class LoopStats:
    """Periods, compute times and latencies of a fixed-rate loop [s], over the whole run
    (as :class:`Distribution`); overruns counted. ``compute`` and ``latency`` take
    ``append(seconds)``."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.jitter = Distribution()   # |T - T0| of each period
        self.compute = Distribution()
        self.latency = Distribution()
        self.overruns = 0
        self._last: float | None = None

    def tick(self, now: float) -> None:
        if self._last is not None:
            gap = now - self._last
            self.jitter.append(abs(gap - self.period_s))
            if gap > 1.5 * self.period_s:
                self.overruns += 1
        self._last = now

    def summary(self) -> dict[str, float]:
        """Run-long figures in ms: period jitter |T - T0| median/p99/max, compute and latency."""
        out: dict[str, float] = {"overruns": self.overruns}
        if self.jitter:
            out.update(jitter_median_ms=self.jitter.percentile(50) * 1e3, jitter_p99_ms=self.jitter.percentile(99) * 1e3,
                       jitter_max_ms=self.jitter.max * 1e3)
        if self.compute:
            out.update(compute_median_ms=self.compute.percentile(50) * 1e3, compute_max_ms=self.compute.max * 1e3)
        if self.latency:
            out.update(latency_median_ms=self.latency.percentile(50) * 1e3,
                       latency_p99_ms=self.latency.percentile(99) * 1e3, latency_max_ms=self.latency.max * 1e3)
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}


def sample_indices(stamps_ns, period_s: float = 1e-3):
    """Step index of each sample stamp of a real-time sim node, counted from the first:
    its stamps are on a grid of ``period_s`` that the node's phase lock shifts by less
    than a quarter period, so the index is the rounded distance to the first stamp."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    return np.rint((stamps - stamps[0]) / (period_s * 1e9)).astype(np.int64)


class SequenceCounter:
    """Counts messages lost between one publisher and us from a number that rises by
    one per message (rclpy's ``publication_sequence_number``, or a sample index).

    ``outage_after``: a hole of more than this many messages is an outage of the
    publisher (stopped, stalled or restarted: it sent nothing), counted apart in
    ``outages`` and ``outage_messages``, not as messages lost on the way (None: every
    hole is loss)."""

    def __init__(self, outage_after: int | None = None) -> None:
        self.received = 0
        self.lost = 0
        self.outages = 0
        self.outage_messages = 0
        self.outage_after = outage_after
        self._last: int | None = None

    def update(self, sequence: int) -> None:
        self.received += 1
        if self._last is not None and sequence > self._last + 1:
            hole = sequence - self._last - 1
            if self.outage_after is not None and hole > self.outage_after:
                self.outages += 1
                self.outage_messages += hole
            else:
                self.lost += hole
        if self._last is None or sequence > self._last:
            self._last = sequence

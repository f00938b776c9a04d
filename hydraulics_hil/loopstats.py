"""Loop timing and message-loss bookkeeping shared by the nodes (pure Python)."""
from __future__ import annotations

from collections import deque

import numpy as np

WINDOW = 300_000  # samples kept for the percentiles: 5 min at 1 kHz, bounded memory on long runs


class LoopStats:
    """Periods, compute times and latencies of a fixed-rate loop [s], over the last
    ``WINDOW`` samples; overruns are counted over the whole run."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.periods: deque[float] = deque(maxlen=WINDOW)
        self.compute: deque[float] = deque(maxlen=WINDOW)
        self.latency: deque[float] = deque(maxlen=WINDOW)
        self.overruns = 0
        self._last: float | None = None

    def tick(self, now: float) -> None:
        if self._last is not None:
            gap = now - self._last
            self.periods.append(gap)
            if gap > 1.5 * self.period_s:
                self.overruns += 1
        self._last = now

    def summary(self) -> dict[str, float]:
        """Run-long figures in ms: period jitter |T - T0| median/p99/max, compute and latency."""
        out: dict[str, float] = {"overruns": self.overruns}
        if self.periods:
            jitter = np.abs(np.array(self.periods) - self.period_s) * 1e3
            out.update(jitter_median_ms=float(np.median(jitter)), jitter_p99_ms=float(np.percentile(jitter, 99)),
                       jitter_max_ms=float(jitter.max()))
        if self.compute:
            c = np.array(self.compute) * 1e3
            out.update(compute_median_ms=float(np.median(c)), compute_max_ms=float(c.max()))
        if self.latency:
            lat = np.array(self.latency) * 1e3
            out.update(latency_median_ms=float(np.median(lat)), latency_p99_ms=float(np.percentile(lat, 99)))
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}


def sample_indices(stamps_ns, period_s: float = 1e-3):
    """Step index of each sample stamp of a real-time sim node, counted from the first:
    its stamps are on a grid of ``period_s`` that the node's phase lock shifts by less
    than a quarter period, so the index is the rounded distance to the first stamp."""
    import numpy as np

    stamps = np.asarray(stamps_ns, dtype=np.int64)
    return np.rint((stamps - stamps[0]) / (period_s * 1e9)).astype(np.int64)


class SequenceCounter:
    """Counts messages lost between one publisher and us from a number that rises by
    one per message (rclpy's ``publication_sequence_number``, or a sample index)."""

    def __init__(self) -> None:
        self.received = 0
        self.lost = 0
        self._last: int | None = None

    def update(self, sequence: int) -> None:
        self.received += 1
        if self._last is not None and sequence > self._last + 1:
            self.lost += sequence - self._last - 1
        if self._last is None or sequence > self._last:
            self._last = sequence

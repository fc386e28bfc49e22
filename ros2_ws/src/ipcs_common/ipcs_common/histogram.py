"""Durations in fixed bins, for the nodes' since-start latency figures in /diagnostics."""

from __future__ import annotations


class Histogram:
    """Durations in 10 us bins up to 20 ms (and one overflow bin): O(1) to add, cheap percentiles."""

    BIN_S = 10e-6
    BINS = 2000

    def __init__(self) -> None:
        self.counts = [0] * (self.BINS + 1)
        self.total = 0
        self.max = 0.0

    def add(self, seconds: float) -> None:
        self.counts[min(self.BINS, max(0, int(seconds / self.BIN_S)))] += 1
        self.total += 1
        if seconds > self.max:
            self.max = seconds

    def copy(self) -> Histogram:
        """A copy (cheap: one list), e.g. to compute quantiles outside a lock."""
        other = Histogram()
        other.counts, other.total, other.max = list(self.counts), self.total, self.max
        return other

    def quantile(self, q: float) -> float:
        """Upper edge of the bin holding the q-quantile (the overflow bin reports the maximum)."""
        rank = q * self.total
        seen = 0
        for i, n in enumerate(self.counts):
            seen += n
            if seen >= rank and n:
                return self.max if i == self.BINS else min(self.max, (i + 1) * self.BIN_S)
        return self.max

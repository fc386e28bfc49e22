"""Quantiles of durations: exact ones of a list, and binned ones for the nodes' since-start figures.

The one quantile definition of the suite (the nodes' diagnostics, the benchmarks): the nearest rank,
the smallest value with at least q of all values at or below it.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence


def quantile(sorted_values: Sequence[float], q: float) -> float:
    """The nearest-rank q-quantile of values sorted ascending.

    Parameters
    ----------
    sorted_values : Sequence[float]
        At least one value, in ascending order.
    q : float
        The quantile, 0..1.

    Returns
    -------
    float
        The smallest value with at least a share q of all values at or below it.
    """
    rank = max(1, math.ceil(q * len(sorted_values)))
    return sorted_values[min(len(sorted_values) - 1, rank - 1)]


def percentiles(values: Sequence[float], scale: float = 1e6, digits: int = 1) -> dict[str, float]:
    """n, p50, p99, p99.9, max and mean of `values` times `scale` (1e6: seconds to us), rounded.

    Parameters
    ----------
    values : Sequence[float]
        The values, in any order.
    scale : float
        Factor applied to each figure (not to n).
    digits : int
        Decimal places kept.

    Returns
    -------
    dict[str, float]
        {"n": 0} for no values, else the keys n, p50, p99, p999, max, mean.
    """
    if not values:
        return {"n": 0}
    ordered = sorted(values)
    return {"n": len(ordered), **{label: round(quantile(ordered, q) * scale, digits)
                                  for label, q in (("p50", 0.50), ("p99", 0.99), ("p999", 0.999))},
            "max": round(ordered[-1] * scale, digits), "mean": round(statistics.fmean(ordered) * scale, digits)}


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

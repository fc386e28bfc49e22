"""The one quantile definition (nearest rank) of the nodes' diagnostics and the benchmarks."""

import numpy as np
import pytest

from ipcs_common.histogram import Histogram, percentiles, quantile


@pytest.mark.parametrize("q", [0.0, 0.01, 0.5, 0.9, 0.99, 0.999, 1.0])
def test_the_quantile_of_a_list_is_numpys_inverted_cdf(q):
    values = sorted(np.random.default_rng(3).exponential(1e-4, size=1013).tolist())
    assert quantile(values, q) == float(np.quantile(values, q, method="inverted_cdf"))


def test_the_median_of_four_values_is_the_second():
    assert quantile([1.0, 2.0, 3.0, 4.0], 0.5) == 2.0
    assert quantile([1.0, 2.0, 3.0, 4.0], 0.51) == 3.0


def test_percentiles_scale_and_round_every_figure_but_the_count():
    summary = percentiles([3e-6, 1e-6, 2e-6, 10e-6])
    assert summary == {"n": 4, "p50": 2.0, "p99": 10.0, "p999": 10.0, "max": 10.0, "mean": 4.0}
    assert percentiles([]) == {"n": 0}


def test_the_histograms_quantile_is_the_exact_one_within_a_bin():
    values = np.random.default_rng(5).uniform(0.0, 5e-3, size=5000)
    histogram = Histogram()
    for v in values:
        histogram.add(float(v))
    ordered = sorted(values.tolist())
    for q in (0.5, 0.99, 0.999):
        exact = quantile(ordered, q)
        assert exact <= histogram.quantile(q) <= exact + Histogram.BIN_S

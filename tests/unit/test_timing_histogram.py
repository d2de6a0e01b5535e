"""The loop's timing statistics in constant memory: percentiles from the histogram against the
exact ones computed here by sorting the same samples."""
import random

import pytest

from drivers.timing import Histogram, TimingStats


def _exact(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_percentiles_within_one_bin_of_the_exact_ones(seed):
    rng = random.Random(seed)
    # a loop's latencies: mostly tens of microseconds, a tail into milliseconds, a few stalls
    v = [rng.lognormvariate(4.0, 0.6) for _ in range(20000)] + [rng.uniform(1e3, 4e4) for _ in range(60)]
    h = Histogram()
    for x in v:
        h.add(x)
    assert h.count == len(v) and h.max == max(v) and h.min == min(v)
    for q in (0.5, 0.9, 0.99, 0.999):
        exact = _exact(v, q)
        got = h.pct(q)
        assert exact <= got <= max(exact + 1.0, exact * 1.01) + 1e-9, (q, exact, got)


def test_memory_is_constant_whatever_the_run_length():
    st = TimingStats(10_000_000)
    size = len(st.latency.bins)
    t = 0
    for k in range(50000):
        st.record(1, t + 50_000, t, t + 200_000)
        t += 10_000_000
    s = st.summary()
    assert len(st.latency.bins) == size and s["cycles"] == 50000 and s["overruns"] == 0
    assert s["wake_latency_us"]["p50"] == pytest.approx(50.0, abs=1.0) and s["period_us"]["p50"] == pytest.approx(10000, rel=0.01)


def test_an_empty_histogram_says_nan():
    s = TimingStats(1).summary()
    assert s["cycles"] == 0 and s["wake_latency_us"]["p99"] != s["wake_latency_us"]["p99"]

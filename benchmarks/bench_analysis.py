"""Speed of compare_angle: one 30 s, 120 Hz cell must cost ≲ 10 ms.

Run with ``.venv/bin/pytest benchmarks/bench_analysis.py --benchmark-only``.

The target is a ratio to a baseline timed in the same run, so that it holds on a
loaded or slower machine: the baseline is the least a per-signal apex analysis must
do anyway, one global cubic spline and one peak search per kind for each of the two
signals (about 0.5 ms on the 2-core development machine, where 10 ms is 20 times it).
"""

from __future__ import annotations

import timeit

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import find_peaks

from segpose.analysis import compare_angle

RATE = 120.0
T = np.arange(int(30 * RATE)) / RATE
TRUE = 25 * np.exp(-T / 40) * np.sin(2 * np.pi * 0.71 * T) + 4 * np.sin(2 * np.pi * 1.43 * T)
EST = np.interp(T - 0.02, T, TRUE) + np.random.default_rng(0).normal(0, 0.5, T.size)
#: compare_angle may cost at most this many baselines (10 ms / 0.5 ms).
MAX_RATIO = 20.0


def _baseline() -> None:
    for s in (TRUE, EST):
        CubicSpline(T, s)
        find_peaks(s)
        find_peaks(-s)


def test_compare_angle_speed(benchmark) -> None:  # type: ignore[no-untyped-def]
    base = min(timeit.repeat(_baseline, number=20, repeat=7)) / 20
    result = benchmark(compare_angle, T, TRUE, EST)
    assert result.summary["n_max"] > 10
    median = benchmark.stats.stats.median
    ratio = median / base
    benchmark.extra_info.update(baseline_ms=1e3 * base, median_ms=1e3 * median, ratio=ratio)
    print(f"\ncompare_angle {1e3 * median:.2f} ms, baseline {1e3 * base:.3f} ms, ratio {ratio:.1f}")
    assert ratio <= MAX_RATIO, f"compare_angle costs {ratio:.1f} baselines (> {MAX_RATIO})"

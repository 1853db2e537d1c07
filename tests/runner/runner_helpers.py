"""Constants shared by the runner tests (a uniquely named module, importable from workers)."""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
PLUGIN = "runner_test_plugins"
SMALL = """
[experiment]
name = "small"
seed = 7

[[dataset]]
plugin = "rt_swing"
params = { n_trials = 2, noise_mm = [0.1, 0.3] }

[[prefilter]]
plugin = "none"
[[prefilter]]
plugin = "rt_smooth"
params = { window = 5 }

[[estimator]]
plugin = "rt_fit"

[compare]
baseline = "none/rt_fit"
tests = ["f_dispersion", "paired_t", "wilcoxon"]
correction = "holm"
"""

"""The small output directories the report-page tests read, each built once per session.

``sta_output()``: a tiny run on two ISB STA files (two labs' knee trials, thigh and shank
against the pins, a leaderboard with two segment types, the knee joint); ``demo_output()``:
the pendulum (angles, apexes, E%, backbone). Both are real ``segpose run`` outputs.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import pytest

from segpose.plan import parse_experiment
from segpose.runner import run_experiment

STA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real" / "sta"
#: two labs, two tasks, thigh and shank in each: the smallest run with every part of the page
STA_FILES = ("dataSample_NTU_kneeFlex.mat", "dataSample_OTTAWA_walking.mat")

STA_EXPERIMENT = """
[experiment]
name = "sta-tiny"
seed = 3

[[dataset]]
plugin = "sta"
params = {{ path = "{folder}" }}

[[prefilter]]
plugin = "none"
[[prefilter]]
plugin = "butterworth"
params = {{ cutoff_hz = 6.0, order = 2 }}

[[estimator]]
plugin = "svd"
[[estimator]]
plugin = "pct"

[[joint]]
name = "knee"
proximal = "*_thigh"
distal = "*_shank"
sequence = "ZXY"

[compare]
baseline = "none/svd"
tests = ["paired_t"]
unit_measures = ["orientation_rms_deg"]
correction = "holm"

[report]
leaderboard = {{ baseline = "svd" }}
"""

DEMO_EXPERIMENT = """
[experiment]
name = "pendulum-tiny"
seed = 5

[[dataset]]
plugin = "pendulum"
params = { duration_s = 8.0, noise_mm = 0.15, seed = [1, 2] }
clusters = ["static", "appendage"]

[[prefilter]]
plugin = "none"
[[prefilter]]
plugin = "butterworth"
params = { cutoff_hz = 6.0, order = 2 }

[[estimator]]
plugin = "pct"
[[estimator]]
plugin = "svd"

[compare]
baseline = "none/pct"
tests = ["f_dispersion", "paired_t"]
correction = "holm"
"""


@functools.cache
def _folder() -> Path:
    return Path(tempfile.mkdtemp(prefix="segpose-html-"))


@functools.cache
def sta_output() -> Path:
    """The tiny STA run's output directory (skips when the STA data are absent)."""
    if not all((STA / f).is_file() for f in STA_FILES):
        pytest.skip(f"the ISB STA files {STA_FILES} are not in {STA}")
    data = _folder() / "sta-data"
    data.mkdir()
    for f in STA_FILES:
        (data / f).symlink_to((STA / f).resolve())
    toml = _folder() / "sta-tiny.toml"
    exp = parse_experiment(STA_EXPERIMENT.format(folder=data), toml)
    run_experiment(exp, _folder() / "sta-out", executor="serial")
    return _folder() / "sta-out"


@functools.cache
def demo_output() -> Path:
    """The tiny pendulum run's output directory."""
    exp = parse_experiment(DEMO_EXPERIMENT, _folder() / "pendulum-tiny.toml")
    run_experiment(exp, _folder() / "pendulum-out", executor="serial")
    return _folder() / "pendulum-out"


def test_both_outputs_have_a_page() -> None:
    for out in (sta_output(), demo_output()):
        assert (out / "report.html").stat().st_size > 1_000_000, out


def test_every_figure_asked_for_is_embedded_in_report_md() -> None:
    """Figures asked for from the tables sections too (the leaderboard's, Bland–Altman's)
    are drawn with the others and embedded: no placeholder is left in report.md."""
    for out in (sta_output(), demo_output()):
        report = (out / "report.md").read_text(encoding="utf-8")
        assert "\x00" not in report, out
        pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
        for name in pngs:
            assert f"(figures/{name})" in report, name
            assert f"(figures/{name[:-4]}.pdf)" in report, name
        if out == sta_output():
            assert any(n.startswith("leaderboard__") for n in pngs)
            assert any(n.startswith("bland_altman__") for n in pngs)

"""The example third-party plugin (plugins/example-median), installed on its own."""

from __future__ import annotations

import numpy as np
import pytest

import segpose
from segpose.testing import check_plugin, plugin_checks


def test_registered_without_core_change() -> None:
    info = segpose.get_registry().info("prefilter", "median")
    assert info.distribution == "segpose-median"
    assert info.cls.__module__ == "segpose_median"


@pytest.mark.parametrize("window_s", [0.05, 0.2])
def test_conformance(window_s: float) -> None:
    check_plugin(segpose.prefilter("median", window_s=window_s))


def test_removes_a_spike_and_keeps_gaps() -> None:
    x = np.zeros((50, 1, 3))
    x[20, 0, 1] = 100.0
    x[30:33, 0] = np.nan
    m = segpose.MarkerTrajectories(x, ["a"], 100)
    out = segpose.prefilter("median", window_s=0.05).apply(m).positions
    assert np.nanmax(np.abs(out)) == 0.0
    assert np.isnan(out[30:33]).all() and np.isfinite(out[:30]).all()


def test_bad_parameter() -> None:
    with pytest.raises(segpose.ParameterError, match="window_s"):
        segpose.prefilter("median", window_s=-1)


def test_checks_listed_for_prefilter() -> None:
    names = [c.__name__ for c in plugin_checks(segpose.prefilter("median"))]
    assert "check_prefilter_gaps" in names and "check_estimator_rigid_recovery" not in names

"""Conformance suite for segpose plugins, like scikit-learn's ``check_estimator``.

Plugin authors run it on their own classes::

    from segpose.testing import check_plugin
    check_plugin(MyEstimator())

or, with pytest, one test per check::

    import pytest
    from segpose.testing import plugin_checks

    @pytest.mark.parametrize("check", plugin_checks(MyEstimator()), ids=lambda c: c.__name__)
    def test_conformance(check):
        check(MyEstimator())

Notes
-----
What is checked:

Estimators: output shapes, rate and units; proper rotations; exact recovery of a
noise-free rigid motion (≤ 1e-9 rad) with 3, 4 and 9 markers; invariance to a
global rotation and translation of the input, to the order of the markers and
to a change of units (≤ 1e-6 rad on noisy, deforming data); NaN pose where
fewer than 3 markers are usable and a pose where at least 3 are (if the class
declares ``uses_partial_frames``); ``DataError`` for fewer than 3 markers,
all-NaN input and collinear markers; input not mutated; determinism.

Prefilters: same shape, names, rate, units; constants pass unchanged;
translation (and rotation, unless ``rotation_equivariant = False``)
equivariance; NaN gaps never poison a channel or another marker and stay NaN
unless ``fills_gaps``; unit invariance (when ``unit_invariant``); input not
mutated; determinism.

Datasets: trials are Trials with unique names and clusters, identical on each call.
"""

from .checks import (
    ConformanceError,
    check_dataset_trials,
    check_estimator_bad_input,
    check_estimator_deterministic,
    check_estimator_gaps,
    check_estimator_global_invariance,
    check_estimator_marker_order,
    check_estimator_output,
    check_estimator_rigid_recovery,
    check_estimator_units,
    check_params,
    check_plugin,
    check_prefilter_deterministic,
    check_prefilter_equivariance,
    check_prefilter_gaps,
    check_prefilter_output,
    check_prefilter_units,
    plugin_checks,
)
from .synthetic import SyntheticMotion, make_cluster, make_motion

__all__ = [
    "ConformanceError",
    "SyntheticMotion",
    "check_dataset_trials",
    "check_estimator_bad_input",
    "check_estimator_deterministic",
    "check_estimator_gaps",
    "check_estimator_global_invariance",
    "check_estimator_marker_order",
    "check_estimator_output",
    "check_estimator_rigid_recovery",
    "check_estimator_units",
    "check_params",
    "check_plugin",
    "check_prefilter_deterministic",
    "check_prefilter_equivariance",
    "check_prefilter_gaps",
    "check_prefilter_output",
    "check_prefilter_units",
    "make_cluster",
    "make_motion",
    "plugin_checks",
]

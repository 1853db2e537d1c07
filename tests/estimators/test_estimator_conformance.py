"""Every estimator passes the segpose conformance suite, with default and non-default parameters."""

from __future__ import annotations

import pytest
from segpose_plugins.estimators.pct import PCTEstimator
from segpose_plugins.estimators.solidification import SolidificationEstimator
from segpose_plugins.estimators.svd import SVDEstimator

from segpose.testing import make_motion, plugin_checks

_BODY = make_motion(5, 9, seed=0).body_points
#: Static positions for every marker name the suite uses (M01..M09); any rigid layout will do.
STATIC = {f"M{i + 1:02d}": [float(v) for v in _BODY[i]] for i in range(9)}

INSTANCES = [
    SVDEstimator(),
    SVDEstimator(reference="mean"),
    SVDEstimator(reference="frame", reference_frame=7),
    SVDEstimator(weights={"M01": 2.0, "M03": 0.5}),
    PCTEstimator(),
    PCTEstimator(tracking="previous"),
    PCTEstimator(reference="mean", alpha_max=2.0, grid_points=16),
    PCTEstimator(tie_break="conditioning"),
    PCTEstimator(noise_mm=0.0, tie_break="smallest_alpha"),
    PCTEstimator(noise_mm=1.0, tie_break="conditioning", tracking="previous"),
    SolidificationEstimator(),
    SolidificationEstimator(min_quality=0.0, reference="mean"),
]


@pytest.mark.parametrize(
    ("estimator", "check"),
    [(e, c) for e in INSTANCES for c in plugin_checks(e)],
    ids=lambda v: getattr(v, "label", None) or getattr(v, "__name__", str(v)),
)
def test_conformance(estimator, check):
    check(estimator)


def test_static_reference_rejects_collinear_frames():
    """With a static reference the collinear check must look at the measured markers too."""
    from segpose.testing import check_estimator_bad_input, check_params

    for est in (
        SVDEstimator(reference="static", static_positions=STATIC),
        PCTEstimator(reference="static", static_positions=STATIC),
        SolidificationEstimator(reference="static", static_positions=STATIC),
    ):
        check_params(est)
        check_estimator_bad_input(est)

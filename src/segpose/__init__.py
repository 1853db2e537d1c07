"""segpose: compare ways of estimating a bone's pose from skin-marker motion capture.

The public API::

    import segpose
    markers = segpose.MarkerTrajectories(positions=xyz, names=names, rate=120, units="mm")
    kf = segpose.prefilter("kalman", order=2, equivalent_cutoff_hz=6)
    pct = segpose.estimator("pct")
    pose = pct.estimate(kf.apply(markers))
    for trial in segpose.dataset("pendulum", seed=1).trials(): ...
    trial = segpose.read_trial("walk.c3d")
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version
from pathlib import Path
from typing import Any

from .base import Component, Dataset, PoseEstimator, Prefilter
from .data import MarkerTrajectories, PoseSeries, Trial, Truth
from .errors import DataError, ExperimentError, ParameterError, PluginError, SegposeError
from .hookspecs import hookimpl
from .registry import get_registry

try:
    __version__ = _version("segpose")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"


def prefilter(name: str, **params: Any) -> Prefilter:
    """A configured, validated prefilter from the registry (e.g. ``prefilter("butterworth", cutoff_hz=6)``)."""
    obj = get_registry().create("prefilter", name, **params)
    assert isinstance(obj, Prefilter)
    return obj


def estimator(name: str, **params: Any) -> PoseEstimator:
    """A configured, validated pose estimator from the registry (e.g. ``estimator("svd")``)."""
    obj = get_registry().create("estimator", name, **params)
    assert isinstance(obj, PoseEstimator)
    return obj


def dataset(name: str, **params: Any) -> Dataset:
    """A configured, validated dataset from the registry (e.g. ``dataset("pendulum", seed=1)``)."""
    obj = get_registry().create("dataset", name, **params)
    assert isinstance(obj, Dataset)
    return obj


def read_trial(path: str | Path, **options: Any) -> Trial:
    """Read a C3D, TRC or CSV recording (or an ISB STA MAT file) into a :class:`Trial`.

    See :func:`segpose.io.read_trial` for the options.
    """
    from .io import read_trial as _read_trial

    return _read_trial(path, **options)


__all__ = [
    "Component",
    "DataError",
    "Dataset",
    "ExperimentError",
    "MarkerTrajectories",
    "ParameterError",
    "PluginError",
    "PoseEstimator",
    "PoseSeries",
    "Prefilter",
    "SegposeError",
    "Trial",
    "Truth",
    "__version__",
    "dataset",
    "estimator",
    "get_registry",
    "hookimpl",
    "prefilter",
    "read_trial",
]

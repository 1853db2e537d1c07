"""Every registered plugin (built-in or third-party) passes the conformance suite.

Plugins with required parameters get them from ``REQUIRED``; those that need the
real data are skipped cleanly where ``../shared/data`` is absent.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import pytest

import segpose
from segpose.testing import plugin_checks

#: ../shared/data/real beside the project (see conftest.py).
REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
#: Parameters for plugins that cannot be built with their defaults.
REQUIRED: dict[tuple[str, str], dict[str, Any]] = {
    ("dataset", "file"): {"path": str(REAL / "opensim" / "subject01_walk1.trc")},
    ("dataset", "sta"): {"path": str(REAL / "sta" / "dataSample_OTTAWA_walking.mat")},
}
#: Light settings for plugins whose defaults are slow to check.
LIGHT: dict[tuple[str, str], dict[str, Any]] = {
    ("dataset", "pendulum"): {"duration_s": 5.0},
}


def _cases() -> list[Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reg = segpose.get_registry()
    cases = []
    for info in reg.all():
        key = (info.kind, info.name)
        params = {**REQUIRED.get(key, {}), **LIGHT.get(key, {})}
        needs_data = any(isinstance(v, str) and v.startswith(str(REAL)) for v in params.values())
        try:
            instance = reg.create(info.kind, info.name, **params)
        except Exception as exc:  # reported by the test below, not at collection
            cases.append(
                pytest.param(key, None, None, repr(exc), id=f"{info.kind}-{info.name}-build")
            )
            continue
        for check in plugin_checks(instance):
            marks = []
            if needs_data and not Path(REAL).is_dir():
                marks.append(pytest.mark.skip(reason=f"needs real data at {REAL}"))
            cases.append(
                pytest.param(
                    key,
                    instance,
                    check,
                    None,
                    id=f"{info.kind}-{info.name}-{check.__name__}",
                    marks=marks,
                )
            )
    return cases


@pytest.mark.parametrize(("key", "instance", "check", "build_error"), _cases())
def test_plugin_conforms(key, instance, check, build_error) -> None:
    assert build_error is None, f"{key} could not be built for the conformance suite: {build_error}"
    check(instance)

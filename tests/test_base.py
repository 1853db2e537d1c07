"""Plugin base classes: parameters, labels, equality."""

from __future__ import annotations

import pytest

from segpose import MarkerTrajectories, Prefilter
from segpose.base import format_value


class Demo(Prefilter):
    name = "demo"

    def __init__(
        self, cutoff_hz: float = 6.0, order: int = 2, mode: str = "a", axes=(0, 1)
    ) -> None:
        self.cutoff_hz = cutoff_hz
        self.order = order
        self.mode = mode
        self.axes = axes

    def apply(self, markers: MarkerTrajectories) -> MarkerTrajectories:
        return markers


def test_get_params_round_trip_and_equality() -> None:
    d = Demo(cutoff_hz=10, mode="b")
    assert d.get_params() == {"cutoff_hz": 10, "order": 2, "mode": "b", "axes": (0, 1)}
    assert type(d)(**d.get_params()) == d
    assert d != Demo()
    assert d.with_params(order=4).order == 4 and d.order == 2
    with pytest.raises(TypeError, match="unknown parameter"):
        d.with_params(nope=1)


def test_label_shows_non_default_params_sorted() -> None:
    assert Demo().label == "demo"
    assert Demo(order=4, cutoff_hz=6.0).label == "demo[order=4]"
    assert Demo(order=4, cutoff_hz=12.5).label == "demo[cutoff_hz=12.5,order=4]"
    assert Demo(axes=[0, 2]).label == "demo[axes=[0,2]]"


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (6.0, "6"),
        (6, "6"),
        (0.1, "0.1"),
        (True, "true"),
        (None, "none"),
        ([1, 2.5], "[1,2.5]"),
        ({"b": 1, "a": 2}, "{a:2,b:1}"),
        ("x", "x"),
        (1e-7, "1e-07"),
    ],
)
def test_format_value(value, text) -> None:
    assert format_value(value) == text


def test_varargs_are_rejected() -> None:
    class Bad(Demo):
        def __init__(self, **kw) -> None:
            pass

    with pytest.raises(TypeError, match="explicitly"):
        Bad().get_params()


def test_label_for_names_an_instance_without_building_it() -> None:
    assert Demo.label_for({}) == "demo"
    assert Demo.label_for({"order": 4, "cutoff_hz": 6}) == Demo(order=4).label == "demo[order=4]"
    assert Demo.label_for(Demo(cutoff_hz=3.5).get_params()) == "demo[cutoff_hz=3.5]"

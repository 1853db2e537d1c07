"""Helpers shared by the readers: unit names, path checks, cluster patterns."""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DataError


def as_axis(axis: ArrayLike | None, source: str) -> NDArray[np.float64] | None:
    """``axis`` as a float 3-vector (None stays None); :class:`DataError` if it is not one."""
    if axis is None:
        return None
    try:
        a = np.asarray(axis, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise DataError(f"angle_axis must be a 3-vector, got {axis!r}", source=source) from None
    return a


#: Spellings of length units found in motion-capture files, mapped to segpose units.
UNIT_ALIASES: dict[str, str] = {
    "mm": "mm",
    "millimeter": "mm",
    "millimeters": "mm",
    "millimetre": "mm",
    "millimetres": "mm",
    "cm": "cm",
    "centimeter": "cm",
    "centimeters": "cm",
    "m": "m",
    "meter": "m",
    "meters": "m",
    "metre": "m",
    "metres": "m",
}


def normalise_units(text: object, source: str) -> str:
    """The segpose unit (``"mm"``, ``"cm"``, ``"m"``) for a unit string from a file.

    Raises
    ------
    DataError
        If the unit is not a known length unit.
    """
    key = str(text).strip().lower()
    if key not in UNIT_ALIASES:
        raise DataError(
            f"unknown length unit {text!r} (known: mm, cm, m); pass units=... to override",
            source=source,
        )
    return UNIT_ALIASES[key]


def existing_file(path: str | Path) -> Path:
    """``path`` as a Path; :class:`DataError` if it is not an existing file."""
    p = Path(path)
    if not p.exists():
        raise DataError("file not found", source=str(p))
    if not p.is_file():
        raise DataError("not a file", source=str(p))
    return p


def resolve_clusters(
    clusters: Mapping[str, Sequence[str] | str] | None, names: Sequence[str], source: str
) -> dict[str, tuple[str, ...]]:
    """Expand cluster definitions (marker names or glob patterns) against the trial's markers.

    Parameters
    ----------
    clusters : mapping or None
        Cluster name → marker names and/or ``fnmatch`` patterns (``"RF0*"``).
        A single string is one pattern. None: one cluster ``"all"``.
    names : sequence of str
        The trial's marker names (the order of a pattern's matches).
    source : str
        File name for error messages.

    Raises
    ------
    DataError
        If a plain name is not a marker of the trial, or a pattern matches nothing.
    """
    if clusters is None:
        return {"all": tuple(names)}
    if not isinstance(clusters, Mapping):
        raise DataError(
            f"clusters must map a cluster name to marker names or patterns, got {clusters!r}",
            source=source,
        )
    out: dict[str, tuple[str, ...]] = {}
    for cname, members in clusters.items():
        items = [members] if isinstance(members, str) else list(members)
        chosen: list[str] = []
        for item in items:
            item = str(item)
            if any(ch in item for ch in "*?["):
                hits = [n for n in names if fnmatch.fnmatchcase(n, item)]
                if not hits:
                    raise DataError(
                        f"cluster {cname!r}: pattern {item!r} matches no marker "
                        f"(markers: {list(names)})",
                        source=source,
                    )
            elif item in names:
                hits = [item]
            else:
                raise DataError(
                    f"cluster {cname!r} names a marker the file does not have "
                    f"(markers: {list(names)})",
                    source=source,
                    marker=item,
                )
            chosen.extend(h for h in hits if h not in chosen)
        out[str(cname)] = tuple(chosen)
    return out

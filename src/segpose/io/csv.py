"""Marker CSV files (segpose's documented layout): reader.

Layout::

    # units: mm            ← optional "# key: value" lines before the header
    # rate_hz: 120           (keys: units, rate_hz)
    time,RTH1_x,RTH1_y,RTH1_z,RTH2_x,...
    0.0000,512.3,88.1,940.2,,,...

* A ``time`` column (also ``time_s`` or ``t``; seconds) is optional; a ``frame``
  column is ignored. Every other column is ``<marker><sep><axis>`` with ``sep``
  one of ``_ . : space`` and ``axis`` x/y/z (any case); each marker needs all three.
* The rate is the ``rate`` option, else the ``rate_hz`` comment, else 1 / the
  median step of ``time``. Units: the ``units`` option, else the comment, else mm.
* A blank cell (or ``nan``) is a missing coordinate; every row must have as many
  cells as the header (otherwise: ragged row, :class:`~segpose.errors.DataError`).
"""

from __future__ import annotations

import csv as _csv
import re
from pathlib import Path

import numpy as np

from ..data import MarkerTrajectories
from ..errors import DataError
from ._common import existing_file, normalise_units

_TIME = ("time", "time_s", "t")
_AXIS = re.compile(r"^(?P<name>.+?)[_.: ](?P<axis>[xyzXYZ])$")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_table(path: str | Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Read the comment keys, header and float data (NaN for blanks) of a CSV file.

    Parameters
    ----------
    path : str or Path
        The CSV file (UTF-8, a byte-order mark is allowed).

    Returns
    -------
    meta : dict of str to str
        The ``# key: value`` lines before the header, keys stripped and lower-cased,
        values stripped.
    header : list of str
        The header row's cells, stripped.
    data : ndarray, shape (N, len(header))
        The ``N`` non-blank data rows as floats, NaN for a blank or ``nan`` cell.

    Raises
    ------
    DataError
        Missing file, no header, ragged row, or a non-numeric cell (naming the line).
    """
    p = existing_file(path)
    src = str(p)
    meta: dict[str, str] = {}
    with p.open(newline="", encoding="utf-8-sig") as fh:
        lines = fh.read().splitlines()
    body_start = 0
    for line in lines:
        if not line.startswith("#"):
            break
        key, _, value = line[1:].partition(":")
        if value:
            meta[key.strip().lower()] = value.strip()
        body_start += 1
    numbered = [
        (body_start + 1 + k, r)
        for k, r in enumerate(_csv.reader(lines[body_start:]))
        if any(c.strip() for c in r)
    ]
    linenos = [n for n, _ in numbered]
    rows = [r for _, r in numbered]
    if not rows:
        raise DataError("empty CSV file (no header row)", source=src)
    header = [h.strip() for h in rows[0]]
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise DataError(
                f"ragged row at line {linenos[i + 1]}: {len(row)} cells, "
                f"the header has {len(header)}",
                source=src,
            )
    cells = np.char.strip(np.array(rows[1:], dtype=str).reshape(len(rows) - 1, len(header)))
    cells[cells == ""] = "nan"
    try:
        data = cells.astype(np.float64)
    except ValueError:
        bad = next(i for i, r in enumerate(cells) if not all(_is_number(c) for c in r))
        raise DataError(
            f"non-numeric cell at line {linenos[bad + 1]}: {list(cells[bad])}", source=src
        ) from None
    return meta, header, data


def read_csv(
    path: str | Path, *, units: str | None = None, rate: float | None = None
) -> MarkerTrajectories:
    """Read a marker CSV file (layout in the module docstring).

    Parameters
    ----------
    path : str or Path
        The ``.csv`` file.
    units : str, optional
        Length unit of the coordinates (overrides the ``# units:`` comment).
    rate : float, optional
        Sampling rate in Hz (overrides the comment and the time column).

    Returns
    -------
    MarkerTrajectories
        The markers in column order, shape (T, n, 3), in ``units`` (else the
        comment's unit, else mm), starting at the first ``time`` value in seconds
        (0 without a time column); NaN where a coordinate is blank.

    Raises
    ------
    DataError
        Any error of :func:`read_table`; a column that is not ``<marker>_x/_y/_z``
        (nor time or frame); a marker without all three axes; no marker column;
        no data row; no way to tell the rate; a time column that does not increase;
        an unknown unit.
    """
    meta, header, data = read_table(path)
    src = str(path)
    lower = [h.lower() for h in header]
    time_col = next((lower.index(t) for t in _TIME if t in lower), None)
    columns: dict[str, dict[str, int]] = {}
    for j, h in enumerate(header):
        if j == time_col or h.lower() == "frame":
            continue
        m = _AXIS.match(h)
        if m is None:
            raise DataError(f"column {h!r} is not <marker>_x/_y/_z (nor time or frame)", source=src)
        columns.setdefault(m["name"], {})[m["axis"].lower()] = j
    names = list(columns)
    for n in names:
        if set(columns[n]) != {"x", "y", "z"}:
            raise DataError(
                f"marker has columns {sorted(columns[n])}, needs x, y and z", source=src, marker=n
            )
    if not names:
        raise DataError("no marker columns", source=src)
    if len(data) == 0:
        raise DataError("no data rows", source=src)
    idx = np.array([[columns[n][a] for a in "xyz"] for n in names])
    positions = data[:, idx]
    start = 0.0
    if time_col is not None:
        t = data[:, time_col]
        start = float(t[0])
    if rate is None and "rate_hz" in meta:
        rate = float(meta["rate_hz"])
    if rate is None:
        if time_col is None or len(data) < 2:
            raise DataError(
                "no rate: give rate=..., a '# rate_hz:' line or a time column", source=src
            )
        step = float(np.nanmedian(np.diff(data[:, time_col])))
        if not step > 0:
            raise DataError("the time column does not increase", source=src)
        rate = 1.0 / step
    unit = normalise_units(units if units is not None else meta.get("units", "mm"), src)
    return MarkerTrajectories(positions, names, rate, unit, start, source=src)

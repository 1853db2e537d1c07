"""OpenSim TRC marker files (``PathFileType 4``, tab-separated): reader and writer.

Layout read and written::

    PathFileType  4  (X/Y/Z)  <file name>
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    <values of the line above>
    Frame#  Time  <marker 1>  ""  ""  <marker 2>  ...
    ""  ""  X1  Y1  Z1  X2  Y2  Z2 ...
    (optional blank line)
    <frame>  <time s>  x y z of each marker ...

A blank cell is a missing coordinate (NaN). Every data row must have
``2 + 3 × NumMarkers`` cells (trailing empty cells beyond that are ignored);
any other count is a ragged row and a :class:`~segpose.errors.DataError`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..data import MarkerTrajectories
from ..errors import DataError
from ._common import existing_file, normalise_units


def _cells(line: str, tabs: bool = True) -> list[str]:
    # PathFileType 4 is tab-separated (blank cell = missing); some writers use
    # spaces instead, where a missing value cannot be blank.
    return line.rstrip("\r\n").split("\t") if tabs else line.split()


def read_trc(path: str | Path, *, units: str | None = None) -> MarkerTrajectories:
    """Read a TRC file into :class:`~segpose.data.MarkerTrajectories`.

    Parameters
    ----------
    path : str or Path
        The ``.trc`` file.
    units : str, optional
        Override the header's ``Units`` (the positions are taken to be in these units);
        default None keeps the header's unit.

    Returns
    -------
    MarkerTrajectories
        The ``NumMarkers`` markers, shape (T, n, 3), in the header's ``Units`` (or
        ``units``), at ``DataRate`` Hz, starting at the first row's ``Time`` in
        seconds (0 if blank); NaN where a cell is blank.

    Raises
    ------
    DataError
        Missing file, malformed header, unknown unit, ragged row or non-numeric cell
        (naming the file and the line).

    Warns
    -----
    UserWarning
        If the header's ``NumFrames`` differs from the number of data rows.
    """
    p = existing_file(path)
    src = str(p)
    lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise DataError("not a TRC file (first line must start with 'PathFileType')", source=src)
    tabs = "\t" in lines[1]
    keys = [c.strip() for c in _cells(lines[1], tabs)]
    vals = [c.strip() for c in _cells(lines[2], tabs)]
    header = dict(zip(keys, vals))
    try:
        rate = float(header["DataRate"])
        n_markers = int(header["NumMarkers"])
        n_frames_header = int(header.get("NumFrames", "-1"))
    except (KeyError, ValueError) as exc:
        raise DataError(f"bad TRC header (DataRate, NumMarkers): {exc}", source=src) from None
    file_units = units if units is not None else header.get("Units", "")
    unit = normalise_units(file_units, src)
    name_cells = _cells(lines[3], tabs)[2:]
    if tabs:
        names = [c.strip() for c in name_cells[0::3]][:n_markers]
        names = [n for n in names if n]
    else:
        names = name_cells[:n_markers]
    if len(names) != n_markers:
        raise DataError(
            f"header says NumMarkers={n_markers} but line 4 names {len(names)} markers", source=src
        )
    width = 2 + 3 * n_markers
    rows: list[list[str]] = []
    first = 5
    for lineno, line in enumerate(lines[first:], start=first + 1):
        if not line.strip():
            continue
        cells = _cells(line, tabs)
        if len(cells) > width and not any(c.strip() for c in cells[width:]):
            cells = cells[:width]
        if len(cells) != width:
            raise DataError(
                f"ragged row at line {lineno}: {len(cells)} cells, expected {width} "
                f"(frame, time and 3 × {n_markers} coordinates)",
                source=src,
            )
        rows.append(cells)
    if not rows:
        raise DataError("no data rows", source=src)
    if n_frames_header >= 0 and n_frames_header != len(rows):
        warnings.warn(
            f"{src}: header says NumFrames={n_frames_header}, the file has {len(rows)} rows",
            stacklevel=2,
        )
    table = np.array(rows, dtype=object)
    table[table == ""] = "nan"
    try:
        data = np.char.strip(table.astype(str)).astype(np.float64)
    except ValueError as exc:
        raise DataError(f"non-numeric cell in the data rows: {exc}", source=src) from None
    positions = data[:, 2:].reshape(len(rows), n_markers, 3)
    start = float(data[0, 1]) if np.isfinite(data[0, 1]) else 0.0
    return MarkerTrajectories(positions, names, rate, unit, start, source=src)


def write_trc(path: str | Path, markers: MarkerTrajectories, *, precision: int = 6) -> Path:
    """Write markers to a TRC file (PathFileType 4) that OpenSim and :func:`read_trc` read.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    markers : MarkerTrajectories
        What to write; NaN samples become blank cells.
    precision : int, default 6
        Decimals of the coordinates (6 → 1e-6 of the unit).

    Returns
    -------
    Path
        The file written.
    """
    p = Path(path)
    T, n = markers.n_frames, markers.n_markers
    rate = f"{markers.rate:.10g}"
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{p.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate}\t{rate}\t{T}\t{n}\t{markers.units}\t{rate}\t1\t{T}",
        "Frame#\tTime\t" + "\t".join(f"{m}\t\t" for m in markers.names),
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(n)),
        "",
    ]
    flat = markers.positions.reshape(T, 3 * n)
    text = np.char.mod(f"%.{precision}f", flat)
    text[~np.isfinite(flat)] = ""
    times = markers.time
    for i in range(T):  # string assembly, one line per frame
        out.append(f"{i + 1}\t{times[i]:.6f}\t" + "\t".join(text[i]))
    p.write_text("\n".join(out) + "\n", encoding="utf-8")
    return p

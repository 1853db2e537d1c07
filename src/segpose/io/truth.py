"""Ground truth for file trials: an angle CSV, a pose CSV, or a C3D analog channel.

Truth CSV layout (comma-separated, optional ``# units: mm`` line first)::

    time,theta_deg                               ← angle truth: any "<name>_deg" columns
    time,rod_r11,rod_r12,...,rod_r33,rod_x,rod_y,rod_z   ← pose truth of segment "rod"

* A time column on the markers' clock is required: ``time`` (or ``time_s``/``t``) in
  seconds, or ``time_ms`` / ``time (ms)`` in milliseconds; it must increase (no blank cell).
* ``<name>_deg`` columns become ``truth.angles[name]``; the one chosen by
  ``channel`` (default ``theta_deg``, else the first ``_deg`` column) is also
  ``truth.angle_deg``.
* ``<seg>_r11 … <seg>_r33`` (bone-to-lab rotation, row-major) with ``<seg>_x/_y/_z``
  (bone origin in the lab, in the unit of those columns — ``rod_x (m)`` or a units
  row — else the ``# units`` of the file, else the markers')
  become ``truth.poses[seg]``. Both kinds may be in one file.
* Values are taken as they are where the truth clock equals the marker clock;
  otherwise they are interpolated linearly to the marker times (rotations
  element-wise, then projected back onto SO(3) by SVD) and NaN outside the truth's span.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..data import MarkerTrajectories, PoseSeries, Truth, unit_scale
from ..errors import DataError
from ._common import as_axis, check_increasing, normalise_units
from .csv import _TIME, _read_table, time_column

_ROT = [f"r{i}{j}" for i in range(1, 4) for j in range(1, 4)]
_POSE_COL = re.compile(r"^(?P<seg>.+)_(?P<part>r[123][123]|x|y|z)$")


def _resample(t_src: NDArray, values: NDArray, t_dst: NDArray, tol: float) -> NDArray:
    """``values`` (N, k) at times ``t_src`` → (T, k) at ``t_dst``."""
    if t_src.shape == t_dst.shape and np.allclose(t_src, t_dst, rtol=0, atol=tol):
        return values
    out = np.empty((t_dst.size, values.shape[1]))
    for j in range(values.shape[1]):  # a handful of channels
        ok = np.isfinite(values[:, j])
        out[:, j] = (
            np.interp(t_dst, t_src[ok], values[ok, j], left=np.nan, right=np.nan)
            if ok.any()
            else np.nan
        )
    return out


def _project_rotations(R: NDArray) -> NDArray:
    """Nearest proper rotations (SVD), NaN kept."""
    ok = np.isfinite(R).all(axis=(1, 2))
    out = np.full_like(R, np.nan)
    if ok.any():
        U, _, Vt = np.linalg.svd(R[ok])
        d = np.sign(np.linalg.det(U @ Vt))
        U[:, :, 2] *= d[:, None]
        out[ok] = U @ Vt
    return out


def read_truth_csv(
    path: str | Path,
    markers: MarkerTrajectories,
    *,
    channel: str | None = None,
    angle_axis: ArrayLike | None = None,
) -> Truth:
    """Read a truth CSV (angle and/or pose columns) aligned to ``markers``.

    Parameters
    ----------
    path : str or Path
        The truth ``.csv`` file (layout in the module docstring).
    markers : MarkerTrajectories
        The trial's markers: the truth is resampled to their frame times
        (``markers.time``, s) and its pose translations converted to their units.
    channel : str, optional
        The angle column to use as ``angle_deg``, with or without its ``_deg``
        suffix; default None: ``theta_deg`` if present, else the first ``_deg``
        column.
    angle_axis : array_like, shape (3,), optional
        Lab axis of the angle (right-hand rule); default None leaves it unknown.

    Returns
    -------
    Truth
        ``angles`` (degrees, every ``<name>_deg`` column), ``angle_deg`` (the chosen
        one), ``angle_axis``, and ``poses`` (one :class:`~segpose.data.PoseSeries`
        per segment with all 12 pose columns, rotations projected onto SO(3),
        translations in the markers' units), all of length T, NaN outside the
        truth's time span.

    Raises
    ------
    DataError
        No time column, a blank or non-increasing time, no truth column,
        ``channel`` absent, unknown unit.
    """
    table = _read_table(path)
    meta, header, data = table.meta, table.header, table.data
    src = str(path)
    found = time_column(header, table.units, src)
    if found is None:
        raise DataError(f"a truth CSV needs a time column ({'/'.join(_TIME)})", source=src)
    tcol = found[0]
    t = data[:, tcol] * found[1]
    check_increasing(t, source=src, lines=table.lines)  # need not be uniform: resampled
    tol = 0.25 / markers.rate
    angles: dict[str, NDArray] = {}
    for j, h in enumerate(header):
        if h.lower().endswith("_deg"):
            angles[h[: -len("_deg")]] = _resample(t, data[:, [j]], markers.time, tol)[:, 0]
    angle_deg = None
    if channel is not None:
        key = channel[: -len("_deg")] if channel.lower().endswith("_deg") else channel
        if key not in angles:
            raise DataError(
                f"no truth column {channel!r}; angle columns: {[a + '_deg' for a in angles]}",
                source=src,
            )
        angle_deg = angles[key]
    elif angles:
        angle_deg = angles.get("theta", next(iter(angles.values())))
    segs: dict[str, dict[str, int]] = {}
    for j, h in enumerate(header):
        m = _POSE_COL.match(h)
        if m and j != tcol:
            segs.setdefault(m["seg"], {})[m["part"]] = j
    poses: dict[str, PoseSeries] = {}
    file_units = normalise_units(meta["units"], src) if "units" in meta else markers.units
    for seg, cols in segs.items():
        if set(cols) != {*_ROT, "x", "y", "z"}:
            continue  # e.g. a marker-like "foo_x" column without rotation: not a pose
        declared = {u for u in (table.units[cols[c]] for c in "xyz") if u is not None}
        if len(declared) > 1:
            raise DataError(f"pose {seg!r}: x, y, z columns in {sorted(declared)}", source=src)
        units = normalise_units(next(iter(declared)), src) if declared else file_units
        if declared and "units" in meta and units != file_units:
            raise DataError(
                f"pose {seg!r}: columns in {units} but the '# units:' line says {meta['units']!r}",
                source=src,
            )
        scale = unit_scale(units, markers.units)
        vals = _resample(t, data[:, [cols[c] for c in (*_ROT, "x", "y", "z")]], markers.time, tol)
        R = _project_rotations(vals[:, :9].reshape(-1, 3, 3))
        poses[seg] = PoseSeries(
            R, vals[:, 9:] * scale, markers.rate, markers.units, start_s=markers.start_s
        )
    if angle_deg is None and not poses:
        raise DataError(
            "no truth found: expected '<name>_deg' angle columns or '<seg>_r11..r33,_x,_y,_z' pose columns",
            source=src,
        )
    return Truth(
        angle_deg=angle_deg, angle_axis=as_axis(angle_axis, src), poses=poses, angles=angles
    )


def read_truth(
    path: str | Path,
    markers: MarkerTrajectories,
    *,
    channel: str | None = None,
    scale: float = 1.0,
    angle_axis: ArrayLike | None = None,
) -> Truth:
    """Read the truth for ``markers`` from a truth CSV or a C3D analog channel.

    Parameters
    ----------
    path : str or Path
        A ``.csv`` truth file, or a ``.c3d`` file whose analog ``channel`` holds
        the angle (e.g. an encoder).
    markers : MarkerTrajectories
        The trial's markers (their clock and units).
    channel : str, optional
        CSV: the angle column to use as ``angle_deg``; C3D: the analog channel (required).
    scale : float, default 1.0
        Analog channel only: degrees per analog unit.
    angle_axis : array_like (3,), optional
        Lab axis of the angle.

    Returns
    -------
    Truth
        CSV: as :func:`read_truth_csv` returns it. C3D: ``angle_deg`` (the channel
        at the marker frames times ``scale``, degrees, shape (T,)), the same series
        as ``angles[channel]``, and ``angle_axis``.

    Raises
    ------
    DataError
        A C3D file without ``channel``, an absent analog channel, or any error of
        :func:`read_truth_csv`.
    """
    p = Path(path)
    if p.suffix.lower() == ".c3d":
        from .c3d import analog_at_point_rate

        if channel is None:
            raise DataError(
                "truth from a C3D file needs truth_channel=<analog channel>", source=str(p)
            )
        values = analog_at_point_rate(p, channel, markers) * float(scale)
        return Truth(
            angle_deg=values, angle_axis=as_axis(angle_axis, str(p)), angles={channel: values}
        )
    return read_truth_csv(p, markers, channel=channel, angle_axis=angle_axis)


def write_truth_csv(
    path: str | Path, truth: Truth, time_s: ArrayLike, *, units: str = "mm"
) -> Path:
    """Write a truth in the truth-CSV layout that :func:`read_truth_csv` reads.

    Columns: ``time``, ``theta_deg`` (``truth.angle_deg``), ``<name>_deg`` for each
    other angle, and ``<seg>_r11 … <seg>_r33, <seg>_x, <seg>_y, <seg>_z`` for each
    pose (translations converted to ``units``). NaN → blank cell.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    truth : Truth
        What to write.
    time_s : array_like (T,)
        Time of each row, s (the markers' clock).
    units : str, default "mm"
        Length unit of the pose translations in the file.

    Returns
    -------
    Path
        The file written.
    """
    t = np.asarray(time_s, dtype=np.float64)
    header, cols = ["time"], [t[:, None]]
    if truth.angle_deg is not None:
        header.append("theta_deg")
        cols.append(truth.angle_deg[:, None])
    for name, values in truth.angles.items():
        if truth.angle_deg is not None and np.array_equal(values, truth.angle_deg, equal_nan=True):
            continue  # already written as theta_deg
        header.append(f"{name}_deg")
        cols.append(np.asarray(values)[:, None])
    for seg, pose in truth.poses.items():
        header += [f"{seg}_{c}" for c in (*_ROT, "x", "y", "z")]
        scale = unit_scale(pose.units, units)
        cols += [pose.rotations.reshape(-1, 9), pose.translations * scale]
    table = np.concatenate(cols, axis=1)
    text = np.char.mod("%.12g", table)
    text[~np.isfinite(table)] = ""
    p = Path(path)
    lines = [f"# units: {units}", ",".join(header)] + [",".join(row) for row in text]
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p

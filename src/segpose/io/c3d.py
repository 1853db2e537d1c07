"""C3D files through ezc3d: points (markers), analog channels, and a writer.

* Labels: the first ``POINT:USED`` entries of ``POINT:LABELS`` (then ``LABELS2``…),
  stripped; an empty label becomes ``point<i>``; a repeated label gets ``#2``, ``#3``….
* Units: ``POINT:UNITS`` (``mm`` or ``m`` in real files); rate: ``POINT:RATE``;
  start time: header first frame / rate.
* Missing samples: a negative residual (ezc3d returns NaN), and — unless
  ``zero_is_missing=False`` — a marker at exactly (0, 0, 0), which some systems
  write for "not seen" without a negative residual (e.g. BTK's FunctionalStatic.c3d).
* Truncation: ezc3d silently reads what is there, so the file size is checked
  against the frame count of the raw header.
"""

from __future__ import annotations

import struct
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..data import MarkerTrajectories
from ..errors import DataError
from ._common import existing_file, normalise_units


def _load(path: str | Path) -> tuple[Any, str]:
    p = existing_file(path)
    src = str(p)
    import ezc3d

    try:
        c = ezc3d.c3d(src)
    except Exception as exc:  # ezc3d raises OSError/RuntimeError on bad bytes
        raise DataError(
            f"not a readable C3D file (corrupt or truncated): {exc}", source=src
        ) from None
    _check_size(p, c)
    return c, src


def _check_size(p: Path, c: Any) -> None:
    """Raise if the file is shorter than its header's frame count requires."""
    with p.open("rb") as fh:
        raw = fh.read(512)
        fh.seek((raw[0] - 1) * 512)
        blk = fh.read(4)
    processor = blk[3] - 83 if len(blk) == 4 else 1  # 1 Intel, 2 DEC, 3 MIPS (big-endian)
    endian = ">" if processor == 3 else "<"
    first, last = struct.unpack(endian + "HH", raw[6:10])
    n_frames = last - first + 1
    if last == 65535 or n_frames <= 0:  # frame count overflowed the 16-bit header field
        return
    pars = c["parameters"]
    n_points = int(np.asarray(pars["POINT"]["USED"]["value"]).ravel()[0])
    scale = float(np.asarray(pars["POINT"]["SCALE"]["value"]).ravel()[0])
    n_analog = int(c["header"]["analogs"]["size"])
    point_rate = float(c["header"]["points"]["frame_rate"])
    analog_rate = float(c["header"]["analogs"]["frame_rate"])
    per_frame = round(analog_rate / point_rate) if n_analog and point_rate > 0 else 0
    word = 4 if scale < 0 else 2
    data_start = int(np.asarray(pars["POINT"]["DATA_START"]["value"]).ravel()[0])
    frame_bytes = (4 * n_points + n_analog * per_frame) * word
    available = p.stat().st_size - (data_start - 1) * 512
    if frame_bytes <= 0 or available >= n_frames * frame_bytes:
        return
    whole, rest = divmod(max(available, 0), frame_bytes)
    if rest:
        raise DataError(
            f"truncated C3D file: the header announces {n_frames} frames of {frame_bytes} bytes, "
            f"the data section holds {whole} frames and a partial one",
            source=str(p),
        )
    # Cut at a frame boundary (e.g. ezc3d's Optotrak.c3d sample): readable, but say so.
    warnings.warn(
        f"{p}: the header announces {n_frames} frames, the file holds {whole}", stacklevel=3
    )


def _labels(pars: dict[str, Any], group: str, n: int, stem: str) -> list[str]:
    labels: list[str] = []
    for key in ["LABELS"] + [f"LABELS{i}" for i in range(2, 100)]:
        if key not in pars[group]:
            break
        labels.extend(str(v) for v in pars[group][key]["value"])
    labels = [s.strip() for s in labels[:n]]
    labels += [""] * (n - len(labels))
    out: list[str] = []
    for i, lab in enumerate(labels):
        lab = lab or f"{stem}{i + 1}"
        base, k = lab, 2
        while lab in out:
            lab = f"{base}#{k}"
            k += 1
        out.append(lab)
    return out


def read_c3d(
    path: str | Path, *, units: str | None = None, zero_is_missing: bool = True
) -> MarkerTrajectories:
    """Read the points of a C3D file as marker trajectories.

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file.
    units : str, optional
        Override ``POINT:UNITS`` (default None: the file's unit, ``"mm"`` if it
        declares none).
    zero_is_missing : bool, default True
        Treat a point at exactly (0, 0, 0) as missing (NaN).

    Returns
    -------
    MarkerTrajectories
        The ``POINT:USED`` points, shape (T, n, 3), in the file's length unit (or
        ``units``), at ``POINT:RATE`` Hz, starting at header first frame / rate
        seconds; NaN where a sample is missing.

    Raises
    ------
    DataError
        Missing, corrupt or truncated file; unknown unit; no point.
    """
    c, src = _load(path)
    pars = c["parameters"]
    pts = np.asarray(c["data"]["points"], dtype=np.float64)[:3]  # (3, n, T)
    n = pts.shape[1]
    if n == 0:
        raise DataError("the C3D file has no points (markers)", source=src)
    names = _labels(pars, "POINT", n, "point")
    if units is None:
        raw_units = [str(u).strip() for u in pars["POINT"].get("UNITS", {}).get("value", ["mm"])]
        raw_units = [u for u in raw_units if u] or ["mm"]
        units = raw_units[0]
    unit = normalise_units(units, src)
    rate = float(np.asarray(pars["POINT"]["RATE"]["value"]).ravel()[0])
    positions = np.transpose(pts, (2, 1, 0)).copy()  # (T, n, 3)
    resid = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)[0].T  # (T, n)
    missing = resid < 0
    if zero_is_missing:
        missing |= (positions == 0).all(axis=2)
    positions[missing] = np.nan
    first = int(c["header"]["points"]["first_frame"])
    return MarkerTrajectories(positions, names, rate, unit, first / rate, source=src)


def read_c3d_analogs(path: str | Path) -> tuple[list[str], NDArray[np.float64], float]:
    """Read the analog channels of a C3D file.

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file.

    Returns
    -------
    names : list of str
        Channel labels (``ANALOG:LABELS``).
    data : ndarray, shape (n_channels, N)
        Scaled values as ezc3d returns them.
    rate : float
        Analog sampling rate, Hz.
    """
    c, _ = _load(path)
    data = np.asarray(c["data"]["analogs"], dtype=np.float64)[0]
    names = _labels(c["parameters"], "ANALOG", data.shape[0], "analog") if data.shape[0] else []
    return names, data, float(c["header"]["analogs"]["frame_rate"])


def analog_at_point_rate(
    path: str | Path, channel: str, markers: MarkerTrajectories
) -> NDArray[np.float64]:
    """Sample one analog channel at the frames of ``markers`` (linear interpolation).

    Analog sample ``j`` is taken at ``start_s + j / analog_rate`` (the C3D
    convention that a frame's first analog sample is simultaneous with its points).

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file holding the analog channel.
    channel : str
        Label of the analog channel (as in ``ANALOG:LABELS``, stripped).
    markers : MarkerTrajectories
        The markers whose frame times (``markers.time``, seconds) the channel is
        sampled at; its ``start_s`` is also the time of the first analog sample.

    Returns
    -------
    ndarray, shape (T,)
        The channel's scaled values at the ``T`` marker frames, in the channel's
        own unit; NaN at frames outside the analog recording.

    Raises
    ------
    DataError
        If the file has no analog channel named ``channel``.
    """
    names, data, rate = read_c3d_analogs(path)
    if channel not in names:
        raise DataError(f"no analog channel {channel!r}; the file has {names}", source=str(path))
    values = data[names.index(channel)]
    t_analog = markers.start_s + np.arange(values.size) / rate
    return np.interp(markers.time, t_analog, values, left=np.nan, right=np.nan)


def write_c3d(path: str | Path, markers: MarkerTrajectories) -> Path:
    """Write markers to a C3D file (float storage; NaN → residual −1, i.e. missing).

    Coordinates are stored as 32-bit floats: about 7 significant digits
    (≤ 1e-4 mm at metre-scale positions in mm). ``start_s`` is written as the
    header's first frame, rounded to a whole frame.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    markers : MarkerTrajectories
        What to write (names, rate and units are kept).

    Returns
    -------
    Path
        The file written.
    """
    import ezc3d

    p = Path(path)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(markers.rate)]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(markers.names)
    c.add_parameter("POINT", "UNITS", [markers.units])
    x = markers.positions
    T, n = markers.n_frames, markers.n_markers
    pts = np.ones((4, n, T))
    pts[:3] = np.transpose(x, (2, 1, 0))
    c["data"]["points"] = pts
    # The header's first frame carries the start time (to the nearest frame).
    c["header"]["points"]["first_frame"] = max(0, round(markers.start_s * markers.rate))
    missing = ~np.isfinite(x).all(axis=2).T  # (n, T)
    c["data"]["meta_points"] = {
        "residuals": np.where(missing, -1.0, 0.0)[None],
        "camera_masks": np.zeros((7, n, T), dtype=bool),
    }
    c.write(str(p))
    return p

"""C3D files through ezc3d: points (markers), analog channels, and a writer.

* Labels: the first ``POINT:USED`` entries of ``POINT:LABELS`` (then ``LABELS2``…),
  stripped; an empty label becomes ``point<i>``; a repeated label gets ``#2``, ``#3``….
* Units: ``POINT:UNITS`` (``mm``, ``cm`` or ``m``). A file that declares none (or
  only blanks) is read in mm, the C3D convention that BTK, Mokka and Vicon follow, with
  a warning naming the file: pass ``units=`` to state the unit (a script-written file
  in metres would otherwise be 1000× off, which the unit-plausibility warning of
  :func:`segpose.read_trial` also flags).
* Rate: ``POINT:RATE`` (either it or the header's frame rate alone is enough). When
  both are given and disagree, ``POINT:RATE`` wins, as in ezc3d and BTK, with a
  warning naming both; ``rate=`` decides.
* Start time: (header first frame − 1) / rate, the first frame being 1-based
  (``TRIAL:ACTUAL_START_FIELD`` when the 16-bit header field is saturated).
* Missing samples: a negative residual (ezc3d returns NaN), and — unless
  ``zero_is_missing=False`` — a marker at exactly (0, 0, 0), which some systems
  write for "not seen" without a negative residual (e.g. BTK's FunctionalStatic.c3d).
* Model outputs (points listed in ``POINT:ANGLES``, ``FORCES``, ``MOMENTS``,
  ``POWERS``, ``SCALARS``, ``REACTIONS``) are read like the other points, since they
  are points of the file, but they are not markers: :func:`model_outputs` names them
  and :func:`segpose.io.read_trial` keeps them out of cluster patterns.
* Truncation: ezc3d silently reads what is there, so the file size is checked
  against the frame count of the raw header.
* Analog channels: ezc3d subtracts ``|ANALOG:OFFSET|`` and ignores
  ``ANALOG:FORMAT = UNSIGNED``; :func:`read_c3d_analogs` corrects both so that a
  value is ``(raw − offset) × SCALE × GEN_SCALE`` as the C3D format defines it.
"""

from __future__ import annotations

import math
import struct
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..data import MarkerTrajectories
from ..errors import DataError
from ._common import UNIT_ALIASES, existing_file, normalise_units

#: POINT parameters that list points which are model outputs, not markers.
MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")


def _load(path: str | Path) -> tuple[Any, str, dict[str, Any]]:
    p = existing_file(path)
    src = str(p)
    import ezc3d

    try:
        c = ezc3d.c3d(src)
    except Exception as exc:  # ezc3d raises OSError/RuntimeError on bad bytes
        raise DataError(
            f"not a readable C3D file (corrupt or truncated): {exc}", source=src
        ) from None
    raw = _raw_header(p)
    _check_size(p, c, raw)
    return c, src, raw


def _raw_header(p: Path) -> dict[str, Any]:
    """First and last frame (1-based, unsigned) and frame rate as the header stores them.

    ezc3d replaces the header's rate by ``POINT:RATE``, so a file whose two
    rates disagree can only be told from the raw bytes.
    """
    with p.open("rb") as fh:
        raw = fh.read(512)
        if len(raw) < 24 or raw[0] < 1:  # ezc3d read it, so this cannot happen: be safe
            raise DataError("not a readable C3D file: no valid header", source=str(p))
        fh.seek((raw[0] - 1) * 512)
        blk = fh.read(4)
    processor = blk[3] - 83 if len(blk) == 4 else 1  # 1 Intel, 2 DEC, 3 MIPS (big-endian)
    endian = ">" if processor == 3 else "<"
    first, last = struct.unpack(endian + "HH", raw[6:10])
    word = raw[20:24]
    if processor == 2:  # DEC (VAX F-float): swap the 16-bit halves, then divide by 4
        rate = struct.unpack("<f", word[2:4] + word[0:2])[0] / 4.0
    else:
        rate = struct.unpack(endian + "f", word)[0]
    return {"first": first, "last": last, "rate": float(rate)}


def _check_size(p: Path, c: Any, raw: dict[str, Any]) -> None:
    """Raise if the file is shorter than its header's frame count requires."""
    first, last = raw["first"], raw["last"]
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
    if rest or whole == 0:
        raise DataError(
            f"truncated C3D file: the header announces {n_frames} frames of {frame_bytes} bytes, "
            + (
                f"the data section holds {whole} frames and a partial one"
                if rest
                else "the file ends before its data section"
            ),
            source=str(p),
        )
    # Cut at a frame boundary (e.g. ezc3d's Optotrak.c3d sample): readable, but say so.
    warnings.warn(
        f"{p}: the header announces {n_frames} frames, the file holds {whole}", stacklevel=3
    )


def _values(pars: dict[str, Any], group: str, key: str) -> list[Any]:
    """``group:key`` then ``key2``, ``key3``… (C3D splits lists longer than 255)."""
    out: list[Any] = []
    for k in [key] + [f"{key}{i}" for i in range(2, 100)]:
        if k not in pars.get(group, {}):
            break
        out.extend(np.asarray(pars[group][k]["value"]).ravel().tolist())
    return out


def _labels(pars: dict[str, Any], group: str, n: int, stem: str) -> list[str]:
    labels = [str(s).strip() for s in _values(pars, group, "LABELS")][:n]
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


def _point_units(pars: dict[str, Any], src: str) -> str:
    """The single length unit ``POINT:UNITS`` declares (mm with a warning if none; DataError if several)."""
    declared = [str(u).strip() for u in pars["POINT"].get("UNITS", {}).get("value", [])]
    declared = list(dict.fromkeys(u for u in declared if u))
    if not declared:
        # Not silent, not fatal: real files from some systems omit it, and mm is the
        # format's convention (BTK and Mokka assume it too).
        warnings.warn(
            f"{src}: POINT:UNITS is missing or blank; reading the points as mm "
            "(pass units='mm', 'cm' or 'm' to state the unit)",
            stacklevel=4,
        )
        return "mm"
    lengths = {UNIT_ALIASES[u.lower()] for u in declared if u.lower() in UNIT_ALIASES}
    if len(lengths) > 1:
        raise DataError(
            f"POINT:UNITS declares several length units {declared}; pass units=... to choose",
            source=src,
        )
    if lengths:
        return lengths.pop()
    return normalise_units(declared[0], src)


def _point_rate(c: Any, src: str, raw: dict[str, Any]) -> float:
    """``POINT:RATE``, checked against the header's frame rate."""
    header = raw["rate"] if np.isfinite(raw["rate"]) else 0.0
    values = _values(c["parameters"], "POINT", "RATE")
    param = float(values[0]) if values else 0.0
    if param > 0 and header > 0 and not math.isclose(param, header, rel_tol=1e-5):
        warnings.warn(
            f"{src}: the header's frame rate ({header:g} Hz) and POINT:RATE ({param:g} Hz) "
            f"disagree; using POINT:RATE (pass rate=... to choose)",
            stacklevel=4,
        )
    rate = param if param > 0 else header
    if not rate > 0:
        raise DataError(
            "no point rate: POINT:RATE and the header's frame rate are missing or zero; "
            "pass rate=...",
            source=src,
        )
    return rate


def _first_frame(c: Any, raw: dict[str, Any]) -> int:
    """The 1-based number of the file's first frame."""
    first = raw["first"]
    if first == 65535:  # saturated 16-bit field: the true start is in TRIAL
        words = _values(c["parameters"], "TRIAL", "ACTUAL_START_FIELD")
        if len(words) >= 2:
            first = (int(words[0]) & 0xFFFF) + 65536 * (int(words[1]) & 0xFFFF)
    return max(first, 1)


def model_outputs(pars: dict[str, Any], names: list[str] | tuple[str, ...]) -> dict[str, str]:
    """The points of a C3D file that are model outputs, not markers.

    Parameters
    ----------
    pars : dict
        The file's parameters as ezc3d reads them (``c["parameters"]``).
    names : sequence of str
        The points' names as :func:`read_c3d` gives them.

    Returns
    -------
    dict of str to str
        Point name → the ``POINT`` parameter that lists it, lower-cased
        (``"angles"``, ``"forces"``, ``"moments"``, ``"powers"``, ``"scalars"``,
        ``"reactions"``), in file order.
    """
    kind: dict[str, str] = {}
    for group in MODEL_OUTPUT_GROUPS:
        for label in _values(pars, "POINT", group):
            kind.setdefault(str(label).strip(), group.lower())
    return {n: kind[n] for n in names if n in kind}


def read_c3d_info(
    path: str | Path,
    *,
    units: str | None = None,
    zero_is_missing: bool = True,
    rate: float | None = None,
) -> tuple[MarkerTrajectories, dict[str, Any]]:
    """Read the points of a C3D file and what the file says about them.

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file.
    units : str, optional
        Override ``POINT:UNITS`` (default None: the unit the file declares).
    zero_is_missing : bool, default True
        Treat a point at exactly (0, 0, 0) as missing (NaN).
    rate : float, optional
        Override the point rate in Hz (default None: ``POINT:RATE``, checked
        against the header).

    Returns
    -------
    markers : MarkerTrajectories
        As :func:`read_c3d` returns them.
    info : dict
        ``model_outputs``: point name → kind (see :func:`model_outputs`);
        ``first_frame``: the 1-based first frame.

    Raises
    ------
    DataError
        As :func:`read_c3d`.
    """
    c, src, raw = _load(path)
    pars = c["parameters"]
    pts = np.asarray(c["data"]["points"], dtype=np.float64)[:3]  # (3, n, T)
    n, T = pts.shape[1], pts.shape[2]
    if n == 0:
        raise DataError("the C3D file has no points (markers)", source=src)
    if T == 0:
        raise DataError(
            f"the C3D file has no frames (header: first frame {raw['first']}, "
            f"last frame {raw['last']})",
            source=src,
        )
    names = _labels(pars, "POINT", n, "point")
    unit = normalise_units(units, src) if units is not None else _point_units(pars, src)
    point_rate = float(rate) if rate is not None else _point_rate(c, src, raw)
    positions = np.transpose(pts, (2, 1, 0)).copy()  # (T, n, 3)
    resid = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)[0].T  # (T, n)
    missing = resid < 0
    if zero_is_missing:
        missing |= (positions == 0).all(axis=2)
    positions[missing] = np.nan
    first = _first_frame(c, raw)
    markers = MarkerTrajectories(
        positions, names, point_rate, unit, (first - 1) / point_rate, source=src
    )
    return markers, {"model_outputs": model_outputs(pars, names), "first_frame": first}


def read_c3d(
    path: str | Path,
    *,
    units: str | None = None,
    zero_is_missing: bool = True,
    rate: float | None = None,
) -> MarkerTrajectories:
    """Read the points of a C3D file as marker trajectories.

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file.
    units : str, optional
        Override ``POINT:UNITS`` (default None: the unit the file declares; a
        file that declares none raises).
    zero_is_missing : bool, default True
        Treat a point at exactly (0, 0, 0) as missing (NaN).
    rate : float, optional
        Override the point rate in Hz (default None: ``POINT:RATE``, or the
        header's rate when the parameter is absent).

    Returns
    -------
    MarkerTrajectories
        The ``POINT:USED`` points, shape (T, n, 3), in the file's length unit (or
        ``units``), starting at (header first frame − 1) / rate seconds; NaN where
        a sample is missing. Model outputs (see :func:`model_outputs`) included.

    Raises
    ------
    DataError
        Missing, corrupt or truncated file; no or unknown unit; no point; no
        frame; a header rate that contradicts ``POINT:RATE``, or no rate at all.
    """
    return read_c3d_info(path, units=units, zero_is_missing=zero_is_missing, rate=rate)[0]


def _analog_params(pars: dict[str, Any], n: int) -> tuple[NDArray, NDArray, float, bool] | None:
    """Per-channel SCALE and OFFSET, GEN_SCALE, and whether the format is unsigned."""
    scale = np.asarray(_values(pars, "ANALOG", "SCALE"), dtype=np.float64)
    offset = np.asarray(_values(pars, "ANALOG", "OFFSET"), dtype=np.float64)
    if scale.size < n or offset.size < n:
        return None  # what ezc3d did with the missing entries is unknown: leave it
    gen = _values(pars, "ANALOG", "GEN_SCALE")
    fmt = [str(v).strip().upper() for v in _values(pars, "ANALOG", "FORMAT")]
    return scale[:n], offset[:n], float(gen[0]) if gen else 1.0, fmt[:1] == ["UNSIGNED"]


def _correct_analogs(c: Any, data: NDArray[np.float64]) -> NDArray[np.float64]:
    """Undo ezc3d's ``|OFFSET|`` and signed reading (measured with ezc3d 1.7.2)."""
    pars = c["parameters"]
    params = _analog_params(pars, data.shape[0])
    if params is None:
        return data
    scale, offset, gen, unsigned = params
    if not (offset < 0).any() and not unsigned:
        return data
    factor = (scale * gen)[:, None]
    integer = float(np.asarray(pars["POINT"]["SCALE"]["value"]).ravel()[0]) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = np.where(factor != 0, data / factor, 0.0) + np.abs(offset)[:, None]
    if integer:
        raw = np.round(raw)  # undo the float rounding of the division
    true_offset = offset.copy()
    if unsigned:
        true_offset[true_offset < 0] += 65536  # stored as int16, meant as uint16
        if integer:
            raw = np.where(raw < 0, raw + 65536, raw)  # ezc3d read the uint16 as int16
    return (raw - true_offset[:, None]) * factor


def read_c3d_analogs(path: str | Path) -> tuple[list[str], NDArray[np.float64], float]:
    """Read the analog channels of a C3D file.

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file.

    Returns
    -------
    names : list of str
        Channel labels (``ANALOG:LABELS``, ``LABELS2``…; blank → ``analog<i>``).
    data : ndarray, shape (n_channels, N)
        Values ``(raw − ANALOG:OFFSET) × ANALOG:SCALE × ANALOG:GEN_SCALE``, the offset
        signed unless ``ANALOG:FORMAT`` is ``UNSIGNED``.
    rate : float
        Analog sampling rate, Hz (the header's: samples per frame × frame rate).

    Raises
    ------
    DataError
        Missing, corrupt or truncated file.
    """
    c, _, _ = _load(path)
    data = np.asarray(c["data"]["analogs"], dtype=np.float64)[0]
    names = _labels(c["parameters"], "ANALOG", data.shape[0], "analog") if data.shape[0] else []
    if data.shape[0]:
        data = _correct_analogs(c, data)
    return names, data, float(c["header"]["analogs"]["frame_rate"])


def analog_at_point_rate(
    path: str | Path, channel: str, markers: MarkerTrajectories
) -> NDArray[np.float64]:
    """Sample one analog channel at the frames of ``markers`` (linear interpolation).

    A C3D frame holds ``k`` analog samples per point frame, the first one
    simultaneous with the points, so analog sample ``j`` is at
    ``t0 + j / (k × point rate)``. When ``path`` is the file ``markers`` came
    from, ``t0`` and the point rate are the markers' own (``start_s``, ``rate``);
    for another C3D file they are that file's (first frame − 1) / rate and rate.

    Parameters
    ----------
    path : str or Path
        The ``.c3d`` file holding the analog channel.
    channel : str
        Label of the analog channel (as in ``ANALOG:LABELS``, stripped).
    markers : MarkerTrajectories
        The markers whose frame times (``markers.time``, seconds) the channel is
        sampled at.

    Returns
    -------
    ndarray, shape (T,)
        The channel's scaled values at the ``T`` marker frames, in the channel's
        own unit; NaN at frames outside the analog recording.

    Raises
    ------
    DataError
        If the file has no analog channel named ``channel``, or no point frame
        to tell the analog clock from.
    """
    c, src, raw = _load(path)
    data = np.asarray(c["data"]["analogs"], dtype=np.float64)[0]
    names = _labels(c["parameters"], "ANALOG", data.shape[0], "analog") if data.shape[0] else []
    if channel not in names:
        raise DataError(f"no analog channel {channel!r}; the file has {names}", source=src)
    values = _correct_analogs(c, data)[names.index(channel)]
    n_frames = int(np.asarray(c["data"]["points"]).shape[2])
    if n_frames == 0 or values.size % n_frames:
        raise DataError(
            f"{values.size} analog samples for {n_frames} point frames: "
            "not a whole number of samples per frame",
            source=src,
        )
    per_frame = values.size // n_frames
    same = markers.source is not None and Path(markers.source).resolve() == Path(src).resolve()
    if same:
        t0, point_rate = markers.start_s, markers.rate
    else:
        point_rate = _point_rate(c, src, raw)
        t0 = (_first_frame(c, raw) - 1) / point_rate
    t_analog = t0 + np.arange(values.size) / (per_frame * point_rate)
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

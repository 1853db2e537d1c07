"""The page's per-trial data: every ok cell's stored series, apexes and joint angles, by unit.

One entry per unit (trial × cluster) with its filter values (segment type, trial,
cluster, lab, task) and, per method, references into one shared pool of arrays: the
time and the truth are stored once per unit, each method's columns once. The series are
thinned to every ``stride``-th frame, one stride for the whole page, chosen so that the
page's numbers stay within :data:`MAX_NUMBERS` (the page size budget); the stride is
printed above the plots. Each array is stored as 16-bit codes (:func:`encode`).
"""

from __future__ import annotations

import base64
import json
import math
from typing import Any

import numpy as np
import pandas as pd

from ...store import CellStore

#: The series columns drawn per method (the truth columns are drawn once per unit).
METHOD_COLUMNS = ("orientation_err_deg", "position_err_mm", "est_deg")
#: At most this many numbers of series in one page (2.67 bytes each: base64 of int16).
MAX_NUMBERS = 1_200_000


#: The code of a NaN frame in the int16 encoding (the others run from -32767 to 32767).
NAN_CODE = -32768


def encode(values: np.ndarray) -> dict[str, Any]:
    """One array as the page stores it: int16 codes of an affine scale, base64.

    ``x ≈ lo + (code + 32767) · step`` with ``step = (max − min) / 65534``, so the
    rounding error is at most ``step / 2``: 1/131068 of the array's range, far below a
    pixel of any plot; NaN is :data:`NAN_CODE` (a gap in the curve). Three times smaller
    than the numbers as JSON text, and decoded only when its trial is drawn.

    Parameters
    ----------
    values : ndarray
        The array (float).

    Returns
    -------
    dict
        ``lo``, ``step`` and ``b64`` (the little-endian int16 codes).
    """
    a = np.asarray(values, dtype=float)
    finite = np.isfinite(a)
    lo = float(a[finite].min()) if finite.any() else 0.0
    hi = float(a[finite].max()) if finite.any() else 0.0
    step = (hi - lo) / 65534 if hi > lo else 1.0
    codes = np.full(a.shape, NAN_CODE, dtype="<i2")
    codes[finite] = np.rint((a[finite] - lo) / step).astype(np.int32) - 32767
    return {"lo": lo, "step": step, "b64": base64.b64encode(codes.tobytes()).decode("ascii")}


def decode(entry: dict[str, Any]) -> np.ndarray:
    """Decode one array of :func:`encode` (NaN where the code is :data:`NAN_CODE`).

    Parameters
    ----------
    entry : dict
        ``lo``, ``step`` and ``b64``, as :func:`encode` returns them.

    Returns
    -------
    ndarray
        The values, within ``step / 2`` of the encoded ones.
    """
    codes = np.frombuffer(base64.b64decode(entry["b64"]), dtype="<i2")
    out = entry["lo"] + (codes.astype(float) + 32767) * entry["step"]
    return np.where(codes == NAN_CODE, np.nan, out)


class ArrayPool:
    """Arrays encoded once each (:func:`encode`), referred to by index from the page's data.

    Parameters
    ----------
    stride : int
        The thinning step of the series (every ``stride``-th frame is kept).
    """

    def __init__(self, stride: int) -> None:
        self.stride = stride
        self.parts: list[str] = []

    def add(self, values: Any, thin: bool = True) -> int:
        """Store one array.

        Parameters
        ----------
        values : array-like
            The values (float).
        thin : bool, default True
            Keep every ``stride``-th value only (a series; not the apexes).

        Returns
        -------
        int
            The array's index in the pool.
        """
        a = np.asarray(values, dtype=float)
        self.parts.append(json.dumps(encode(a[:: self.stride] if thin else a)))
        return len(self.parts) - 1

    def json(self) -> str:
        """Return the pool as JSON text.

        Returns
        -------
        str
            A JSON array of the encoded arrays, in the order of their indexes.
        """
        return "[" + ",".join(self.parts) + "]"


def choose_stride(cells: pd.DataFrame, max_numbers: int = MAX_NUMBERS) -> int:
    """Return the one thinning step of the page: 1 if every frame fits ``max_numbers``.

    Parameters
    ----------
    cells : pandas.DataFrame
        The cells table (``status``, ``n_frames``, ``unit``).
    max_numbers : int, default MAX_NUMBERS
        The budget of series numbers in the page.

    Returns
    -------
    int
        The smallest step that keeps the page's series within the budget.
    """
    ok = cells[cells["status"] == "ok"]
    frames = pd.to_numeric(ok["n_frames"], errors="coerce").fillna(0)
    total = float(frames.sum()) * len(METHOD_COLUMNS) + float(
        frames.groupby(ok["unit"]).max().sum() * 2
    )
    return max(1, math.ceil(total / max_numbers))


def _lab_task(trial: str) -> tuple[str, str]:
    """Lab and task of an ISB STA trial name (``dataSample_LAB_task``), else ``("", "")``."""
    parts = str(trial).split("_")
    if len(parts) >= 3 and parts[0] == "dataSample":
        return parts[1], "_".join(parts[2:])
    return "", ""


#: The apex columns the page's E% and backbone plots read (the apexes table's).
_APEX_COLUMNS = (
    "kind",
    "t_true_s",
    "e_pct",
    "f_true_hz",
    "f_est_hz",
    "theta_true_deg",
    "theta_est_deg",
)


def _apexes_by_cell(apexes: pd.DataFrame) -> dict[Any, dict[str, np.ndarray]]:
    """Each cell's apexes, column → values: the table split once (a mask over the whole
    table per cell costs seconds, and a DataFrame per cell most of the rest)."""
    columns = {c: apexes[c].to_numpy() for c in _APEX_COLUMNS}
    return {
        cell: {c: values[rows] for c, values in columns.items()}
        for cell, rows in apexes.groupby("cell", sort=False).indices.items()
    }


def _apex_columns(a: dict[str, np.ndarray], pool: ArrayPool) -> dict[str, Any]:
    """One method's apexes as the E% and backbone plots read them: pool references (every
    apex, not thinned) and ``kind``, one letter per apex (``M`` a maximum, ``m`` a minimum)."""
    cols = {
        "t_true_s": a["t_true_s"],
        "e_pct": a["e_pct"],
        "f_true_hz": a["f_true_hz"],
        "f_est_hz": a["f_est_hz"],
        "theta_true_abs_deg": np.abs(a["theta_true_deg"].astype(float)),
        "theta_est_abs_deg": np.abs(a["theta_est_deg"].astype(float)),
    }
    out: dict[str, Any] = {k: pool.add(v, thin=False) for k, v in cols.items()}
    out["kind"] = "".join("M" if k == "max" else "m" for k in a["kind"])
    return out


def _unit_entry(
    unit: str,
    rows: pd.DataFrame,
    apexes: dict[Any, dict[str, np.ndarray]],
    store: CellStore,
    pool: ArrayPool,
) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]] | None:
    """One unit's entry (None if none of its cells has a stored series) and its series."""
    from ..leaderboard import segment_type

    first = rows.iloc[0]
    entry: dict[str, Any] = {"unit": unit, "methods": {}, "apexes": {}, "joints": []}
    frames: dict[str, dict[str, np.ndarray]] = {}
    for _, r in rows.iterrows():
        rec = store.read(r["key"])
        s = store.series_arrays(rec) if rec else None
        if s is None:
            continue
        if "time" not in entry:
            entry["time"] = pool.add(s["time_s"])
            if "true_deg" in s:
                entry["true_deg"] = pool.add(s["true_deg"])
        frames[r["method"]] = s
        entry["methods"][r["method"]] = {c: pool.add(s[c]) for c in METHOD_COLUMNS if c in s}
        a = apexes.get(r["cell"])
        if a is not None and len(a["kind"]):
            entry["apexes"][r["method"]] = _apex_columns(a, pool)
    if not frames:
        return None
    lab, task = _lab_task(str(first["trial"]))
    entry.update(
        # the trial's name and cluster (the unit's id also holds the dataset spec and path)
        title=f"{first['trial']} · {first['cluster']}",
        trial=str(first["trial"]),
        trial_id=str(first["trial_id"]),
        cluster=str(first["cluster"]),
        segment=segment_type(str(first["cluster"])),
    )
    if lab:
        entry.update(lab=lab, task=task)
    return entry, frames


def _joint_traces(
    joints: pd.DataFrame,
    cells: pd.DataFrame,
    series: dict[str, dict[str, np.ndarray]],
    pool: ArrayPool,
) -> dict[str, list[dict[str, Any]]]:
    """Trial id → its joints' true and estimated Cardan angles, per angle of the sequence."""
    from ..joints import joint_series

    out: dict[str, list[dict[str, Any]]] = {}
    for (trial, name), g in joints.groupby(["trial_id", "joint"], sort=False):
        per_angle: list[dict[str, Any]] = []
        for _, r in g.iterrows():
            sp, sd = series.get(r["cell_proximal"]), series.get(r["cell_distal"])
            if sp is None or sd is None:
                continue
            true_deg, est_deg = joint_series(pd.DataFrame(sp), pd.DataFrame(sd), str(r["sequence"]))
            if not per_angle:
                per_angle = [
                    {"angle": f"{name} {axis}", "true": pool.add(true_deg[:, i]), "est": {}}
                    for i, axis in enumerate(str(r["sequence"]))
                ]
            for i, entry in enumerate(per_angle):
                entry["est"][r["method"]] = pool.add(est_deg[:, i])
        out.setdefault(str(trial), []).extend(per_angle)
    return out


def trial_series(
    cells: pd.DataFrame,
    apexes: pd.DataFrame,
    joints: pd.DataFrame | None,
    store: CellStore,
    max_numbers: int = MAX_NUMBERS,
) -> tuple[dict[str, Any], str]:
    """The per-trial data of the page and its array pool as JSON.

    Parameters
    ----------
    cells, apexes : pandas.DataFrame
        The output's cells and apexes tables.
    joints : pandas.DataFrame or None
        The joints table (``cell_proximal``, ``cell_distal``, ``sequence``), if any.
    store : CellStore
        The cell store whose series are read.
    max_numbers : int, default MAX_NUMBERS
        The budget of series numbers that sets the thinning step.

    Returns
    -------
    series : dict
        ``units`` (one entry per unit with a stored series), ``stride`` and ``arrays``
        (a placeholder string for the pool).
    arrays : str
        The pool, a JSON array of arrays, to put in place of the placeholder.
    """
    pool = ArrayPool(choose_stride(cells, max_numbers))
    ok = cells[cells["status"] == "ok"]
    units: list[dict[str, Any]] = []
    by_cell: dict[str, dict[str, np.ndarray]] = {}
    cell_of = dict(zip(zip(ok["unit"], ok["method"]), ok["cell"]))
    # only the joints' cells are kept in memory (all of senesh2009's would be ~0.3 GB)
    needed = (
        set(joints["cell_proximal"]) | set(joints["cell_distal"]) if joints is not None else set()
    )
    apexes_of = _apexes_by_cell(apexes)
    for unit, rows in ok.groupby("unit", sort=False):
        got = _unit_entry(str(unit), rows, apexes_of, store, pool)
        if got is None:
            continue
        units.append(got[0])
        for method, s in got[1].items():
            if cell_of[(unit, method)] in needed:
                by_cell[str(cell_of[(unit, method)])] = s
    if joints is not None and len(joints):
        traces = _joint_traces(joints, cells, by_cell, pool)
        for u in units:
            u["joints"] = traces.get(u["trial_id"], [])
    return {"units": units, "stride": pool.stride, "arrays": "__ARRAYS__"}, pool.json()

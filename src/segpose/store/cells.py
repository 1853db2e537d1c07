"""The cell store: every finished cell written atomically as soon as it completes.

Layout inside the output directory::

    store/<key>.json      status, error, timings, scalar measures, apexes of one cell
    series/<key>.arrow    its time series (time_s, true_deg, est_deg, pose errors), an
                          Arrow IPC file (Feather v2: ``pandas.read_feather``)

Each file is written to a temporary name in the same folder and moved into place
with :func:`os.replace` (atomic on POSIX and Windows); the series is written
before the JSON, and only the JSON marks a cell as finished. A run killed at any
instant (even SIGKILL) therefore leaves only complete cells, which the next run
skips by key. Floats go through JSON as their shortest round-trip ``repr`` (and
NaN), so a stored cell reads back bit-identical.

Arrow IPC rather than Parquet for the series: a 30 s series writes in 0.3 ms
instead of 2.7 ms (no encoding or compression), a tenth of the per-cell cost of
the runner; its columns read back bit-identical. Series stored as ``.parquet`` by
earlier versions are still read.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq

from ..analysis.compare import APEX_COLUMNS
from ..plan.cells import Cell
from .errors import DamagedStoreError
from .files import atomic_write_text, make_folder, write_atomically

STORE_DIR = "store"
SERIES_DIR = "series"
SERIES_SUFFIX = ".arrow"


def _jsonable(v: Any) -> Any:
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return float("nan")
    return v


@dataclass
class CellOutcome:
    """The result of one cell: status, scalar measures, apexes and series.

    Parameters
    ----------
    cell : Cell
        The cell.
    status : {"ok", "failed"}
        Whether the cell was computed.
    error : str, default ""
        A failure's message (``"<where>: <ExceptionType>: <message>"``).
    seconds : float, default 0.0
        Numerical work of the cell (estimator and analysis), s.
    prefilter_seconds : float, default 0.0
        Time of the group's prefilter run, s (shared by its cells).
    summary : dict of str to float, default {}
        Scalar measures: :data:`~segpose.store.schema.ANGLE_MEASURES`, :data:`~segpose.store.schema.POSE_MEASURES` (NaN where they
        do not apply), ``n_frames``, ``n_valid_frames``, ``reference_frame`` and the
        other summary entries of :func:`segpose.analysis.compare_angle`.
    apexes : pandas.DataFrame or None, default None
        The per-true-apex table of the angle comparison (columns
        :data:`~segpose.analysis.APEX_COLUMNS`), None without an angle truth.
    series : mapping of str to ndarray or None, default None
        Column name → (T,) array: ``time_s`` and, where they apply, ``true_deg``,
        ``est_deg``, ``orientation_err_deg``, ``position_err_mm`` and the bone and
        true quaternion columns.
    detail : str, default ""
        The traceback of a failure that is not a segpose error, for the log.
    diagnostics : dict, default {}
        The estimate's scalar diagnostics (numbers and text, e.g. the markers of the
        triangle solidification used), stored with the record.
    """

    cell: Cell
    status: str  # "ok" or "failed"
    error: str = ""
    seconds: float = 0.0
    prefilter_seconds: float = 0.0
    summary: dict[str, float] = field(default_factory=dict)
    apexes: pd.DataFrame | None = None
    # column name -> (T,) array; a plain dict (a DataFrame cost ~4 ms per 30 s cell to build)
    series: Mapping[str, np.ndarray] | None = None
    detail: str = ""  # traceback of a failure, for the log
    diagnostics: dict[str, Any] = field(default_factory=dict)


class CellStore:
    """Read and write finished cells under an output directory.

    Parameters
    ----------
    out : str or Path
        The output directory; its ``store`` and ``series`` folders are created.
    damaged : {"raise", "ignore"}, default "raise"
        What :meth:`read` does with a record file that exists but cannot be parsed:
        raise :class:`~segpose.store.errors.DamagedStoreError` naming it (``segpose
        report``), or treat the cell as not stored (a run: the cell is recomputed and
        the file replaced).
    """

    def __init__(self, out: str | Path, damaged: str = "raise") -> None:
        self.out = Path(out)
        self.damaged = damaged
        make_folder(self.out / STORE_DIR)
        make_folder(self.out / SERIES_DIR)

    def json_path(self, key: str) -> Path:
        """Return where the JSON of the cell with ``key`` lives.

        Parameters
        ----------
        key : str
            The cell key.

        Returns
        -------
        Path
            ``<out>/store/<key>.json``.
        """
        return self.out / STORE_DIR / f"{key}.json"

    def series_path(self, key: str) -> Path:
        """Return where the series of the cell with ``key`` lives.

        Parameters
        ----------
        key : str
            The cell key.

        Returns
        -------
        Path
            ``<out>/series/<key>.arrow``.
        """
        return self.out / SERIES_DIR / f"{key}{SERIES_SUFFIX}"

    def write(self, outcome: CellOutcome) -> None:
        """Store one finished cell (series first, then the JSON that marks it done).

        Parameters
        ----------
        outcome : CellOutcome
            The cell's outcome: its series (if any) go to an Arrow IPC file; its
            status, error, timings, summary and apexes to the JSON record.
        """
        key = outcome.cell.key
        series_rel = None
        if outcome.series is not None:
            path = self.series_path(key)
            # a mapping of columns (or a DataFrame: iterating it gives its column names)
            table = pa.table({str(c): np.asarray(outcome.series[c]) for c in outcome.series})

            def write(tmp: Path) -> None:
                with pa.OSFile(str(tmp), "wb") as sink, ipc.new_file(sink, table.schema) as w:
                    w.write_table(table)

            write_atomically(path, write)
            series_rel = f"{SERIES_DIR}/{path.name}"
        apexes = None
        if outcome.apexes is not None:
            # .tolist() gives Python scalars; json writes NaN as NaN (allow_nan) and floats
            # as their shortest round-trip repr, so the values read back bit-identical
            apexes = {c: outcome.apexes[c].to_numpy().tolist() for c in APEX_COLUMNS}
        record = {
            "key": key,
            "name": outcome.cell.name,
            "cell": asdict(outcome.cell),
            "status": outcome.status,
            "error": outcome.error,
            "detail": outcome.detail,
            "seconds": outcome.seconds,
            "prefilter_seconds": outcome.prefilter_seconds,
            "summary": {k: _jsonable(v) for k, v in outcome.summary.items()},
            "apexes": apexes,
            "series": series_rel,
        }
        if outcome.diagnostics:
            record["diagnostics"] = {k: _jsonable(v) for k, v in outcome.diagnostics.items()}
        # Not kept in memory: a run's main process stays flat whatever the number of cells
        # (a record is ~4 KB of JSON, ~10 KB as Python objects); the tables read it back.
        atomic_write_text(self.json_path(key), json.dumps(record, allow_nan=True))

    def read(self, key: str) -> dict[str, Any] | None:
        """Read the stored record of ``key``.

        Parameters
        ----------
        key : str
            The cell key.

        Returns
        -------
        dict or None
            The record (``key``, ``name``, ``cell``, ``status``, ``error``,
            ``detail``, ``seconds``, ``prefilter_seconds``, ``summary``, ``apexes``,
            ``series``), or None if absent, stored under another key, or (with
            ``damaged="ignore"``) unreadable.

        Raises
        ------
        DamagedStoreError
            With ``damaged="raise"``, if the file exists but is not a readable record.
        """
        path = self.json_path(key)
        try:
            rec: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            if self.damaged == "raise":
                raise DamagedStoreError(path, f"not a readable JSON record: {exc}") from None
            return None
        if not isinstance(rec, dict):
            if self.damaged == "raise":
                raise DamagedStoreError(path, "not a JSON object")
            return None
        return rec if rec.get("key") == key else None

    def finished(self, cell: Cell) -> bool:
        """Tell whether ``cell`` is stored with status ``ok`` (failed cells are retried).

        Parameters
        ----------
        cell : Cell
            The planned cell (its key is looked up).

        Returns
        -------
        bool
            True if a record with the cell's key and status ``ok`` is stored.
        """
        rec = self.read(cell.key)
        return rec is not None and rec.get("status") == "ok"

    def apexes(self, rec: dict[str, Any]) -> pd.DataFrame:
        """Return the apex table of a stored record.

        Parameters
        ----------
        rec : dict
            A record as returned by :meth:`read`.

        Returns
        -------
        pandas.DataFrame
            Columns :data:`~segpose.analysis.APEX_COLUMNS`, one row per true apex;
            empty (with the columns) if the record has no apex.
        """
        data = rec.get("apexes")
        if not data:
            return pd.DataFrame(
                {c: pd.Series(dtype=object if c == "kind" else float) for c in APEX_COLUMNS}
            )
        return pd.DataFrame({c: data[c] for c in APEX_COLUMNS})

    def series(self, rec: dict[str, Any]) -> pd.DataFrame | None:
        """Read the series of a stored record.

        Parameters
        ----------
        rec : dict
            A record as returned by :meth:`read`.

        Returns
        -------
        pandas.DataFrame or None
            The cell's series (``time_s`` and, where they apply, ``true_deg``,
            ``est_deg``, pose errors and quaternion columns), read from Arrow IPC
            (or Parquet, written by earlier versions); None if the record has none.

        Raises
        ------
        DamagedStoreError
            If the series file is missing or cannot be read (truncated, not Arrow).
        """
        table = self._series_table(rec)
        return None if table is None else table.to_pandas()

    def series_arrays(self, rec: dict[str, Any]) -> dict[str, np.ndarray] | None:
        """:meth:`series` as one array per column, without pandas (the same errors).

        The report's page reads every cell's series, and the DataFrame conversion was two
        thirds of that reading's time.

        Parameters
        ----------
        rec : dict
            A record as returned by :meth:`read`.

        Returns
        -------
        dict of str to ndarray, or None
            Column → the values :meth:`series` has; None if the record has no series.
        """
        table = self._series_table(rec)
        if table is None:
            return None
        return {name: table.column(name).to_numpy() for name in table.column_names}

    def _series_table(self, rec: dict[str, Any]) -> pa.Table | None:
        rel = rec.get("series")
        if not rel:
            return None
        path = self.out / rel
        try:
            if path.suffix == ".parquet":  # stored by an earlier version
                return pq.read_table(path)  # as pandas.read_parquet reads it
            with pa.OSFile(str(path), "rb") as source:  # into memory (no mapping left open)
                table: pa.Table = ipc.open_file(source).read_all()
        except (OSError, pa.ArrowException) as exc:
            raise DamagedStoreError(path, f"the series cannot be read: {exc}") from None
        return table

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
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.ipc as ipc

from ..analysis.compare import APEX_COLUMNS
from .cells import Cell
from .pipeline import CellOutcome

STORE_DIR = "store"
SERIES_DIR = "series"
SERIES_SUFFIX = ".arrow"


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file + ``os.replace``)."""
    _atomic_write_bytes(path, text.encode("utf-8"))


def _jsonable(v: Any) -> Any:
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return float("nan")
    return v


class CellStore:
    """Read and write finished cells under an output directory."""

    #: Records kept in memory after :meth:`write` (so that the tables built at the end of a
    #: run do not read them back); bounded, so that huge matrices do not fill the memory.
    MAX_CACHED = 20_000

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self._written: dict[str, dict[str, Any]] = {}
        (self.out / STORE_DIR).mkdir(parents=True, exist_ok=True)
        (self.out / SERIES_DIR).mkdir(parents=True, exist_ok=True)

    def json_path(self, key: str) -> Path:
        """Where the JSON of the cell with ``key`` lives."""
        return self.out / STORE_DIR / f"{key}.json"

    def series_path(self, key: str) -> Path:
        """Where the series of the cell with ``key`` lives."""
        return self.out / SERIES_DIR / f"{key}{SERIES_SUFFIX}"

    def write(self, outcome: CellOutcome) -> None:
        """Store one finished cell (series first, then the JSON that marks it done)."""
        key = outcome.cell.key
        series_rel = None
        if outcome.series is not None:
            path = self.series_path(key)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            # a mapping of columns (or a DataFrame: iterating it gives its column names)
            table = pa.table({str(c): np.asarray(outcome.series[c]) for c in outcome.series})
            with pa.OSFile(str(tmp), "wb") as sink, ipc.new_file(sink, table.schema) as writer:
                writer.write_table(table)
            os.replace(tmp, path)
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
        text = json.dumps(record, allow_nan=True)
        atomic_write_text(self.json_path(key), text)
        if len(self._written) < self.MAX_CACHED:
            # equal to what a read gives: plain dicts, lists, str, int, float (floats
            # round-trip exactly through their shortest repr)
            self._written[key] = record

    def read(self, key: str) -> dict[str, Any] | None:
        """The stored record of ``key``, or None if absent or unreadable."""
        if key in self._written:
            return self._written[key]
        try:
            rec: dict[str, Any] = json.loads(self.json_path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return rec if rec.get("key") == key else None

    def finished(self, cell: Cell) -> bool:
        """True if ``cell`` is stored with status ``ok`` (failed cells are retried)."""
        rec = self.read(cell.key)
        return rec is not None and rec.get("status") == "ok"

    def apexes(self, rec: dict[str, Any]) -> pd.DataFrame:
        """The apex table of a stored record (empty, with the columns, if none)."""
        data = rec.get("apexes")
        if not data:
            return pd.DataFrame(
                {c: pd.Series(dtype=object if c == "kind" else float) for c in APEX_COLUMNS}
            )
        return pd.DataFrame({c: data[c] for c in APEX_COLUMNS})

    def series(self, rec: dict[str, Any]) -> pd.DataFrame | None:
        """The series of a stored record, or None."""
        rel = rec.get("series")
        if not rel:
            return None
        path = self.out / rel
        if path.suffix == ".parquet":  # stored by an earlier version
            return pd.read_parquet(path)
        with pa.OSFile(str(path), "rb") as source:  # read into memory (no mapping left open)
            df: pd.DataFrame = ipc.open_file(source).read_all().to_pandas()
        return df

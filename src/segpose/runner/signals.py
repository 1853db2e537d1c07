"""Truth signals of each trial, analysed once per trial (the paper's Fig. 2 backbones).

A trial's truth may carry reference signals beyond the angle the cells are scored
against (``Truth.signals``, e.g. the pendulum's slider travel ``"slider_mm"``). They
are not compared with any estimate, but the paper plots their **frequency backbone**
next to the pendulum's (section 3.1, Figs. 2a and 2b): the amplitude of every apex
against its eq. 8 instantaneous frequency. The runner analyses, for each trial,
its truth angle (``Truth.angle_deg``) and every truth signal once, with
:func:`segpose.analysis.find_apexes` (dominant frequency from that signal alone, the
experiment's reading of eq. 8), where the trial is generated (the dataset task of an
executor), and stores the result as ``trials/<key>.json``, atomically, like a cell.

The trial's **key** hashes the dataset's fingerprint (plugin, parameters, version,
data files: as in the cell keys), the trial's id, the eq. 8 reading and the segpose
version; a stored record with that key is not recomputed on a re-run, and
``segpose report`` draws the figure from it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import __version__
from ..data import Trial

#: Folder of the trial records inside the output directory.
TRIALS_DIR = "trials"
#: Columns of a stored apex table (those of :func:`segpose.analysis.find_apexes`;
#: ``theta_deg`` is in the signal's own unit, e.g. mm for ``slider_mm``).
SIGNAL_APEX_COLUMNS = ("kind", "k", "t_s", "theta_deg", "f_hz")
#: The name under which the truth angle (``Truth.angle_deg``) is analysed.
ANGLE_SIGNAL = "angle_deg"
#: Metadata reported next to the backbones (the rig's natural frequencies).
FREQUENCY_METADATA = ("f_pendulum_hz", "f_slider_hz", "frequency_ratio")


def trial_key_base(fingerprint: Mapping[str, Any], periods: str) -> str:
    """Return the part of a trial key shared by every trial of one dataset spec.

    Parameters
    ----------
    fingerprint : mapping
        The dataset spec's :func:`~segpose.runner.cells.spec_fingerprint` (plugin,
        parameters, version, data files).
    periods : str
        The experiment's reading of eq. 8.

    Returns
    -------
    str
        The SHA-256 hex digest (64 digits) of the fingerprint, the eq. 8 reading and
        segpose's version.
    """
    payload = {"dataset": fingerprint, "segpose": __version__, "periods": periods}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def trial_key(base: str, trial_id: str) -> str:
    """Return the hex key (32 digits) of the trial ``trial_id`` of a dataset (see module docs).

    Parameters
    ----------
    base : str
        The dataset's :func:`trial_key_base`.
    trial_id : str
        The trial component of its cell names (:func:`~segpose.runner.cells.trial_ids`).

    Returns
    -------
    str
        The first 32 hex digits of SHA-256(``"<base>\\x00<trial_id>"``).
    """
    return hashlib.sha256(f"{base}\x00{trial_id}".encode()).hexdigest()[:32]


def _jsonable(value: Any) -> Any:
    """Metadata value as JSON: numbers, text, booleans and lists of them; else its repr."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value  # NaN and inf go through json as NaN / Infinity (read back exactly)
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return repr(value)


def analyse_signal(time_s: np.ndarray, signal: np.ndarray, periods: str) -> dict[str, Any]:
    """Find the apexes and eq. 8 frequencies of one reference signal.

    Parameters
    ----------
    time_s : ndarray (T,)
        Uniform sample times (s).
    signal : ndarray (T,)
        The signal, NaN where missing (any unit).
    periods : {"centred", "consecutive"}
        The reading of eq. 8 (the experiment's ``periods``).

    Returns
    -------
    dict
        ``dominant_hz`` (the signal's spectral peak, which sets the apex rejection
        rules), ``apexes`` (columns :data:`SIGNAL_APEX_COLUMNS` as lists) and
        ``error`` ("" unless the analysis raised: the trial then simply has no
        backbone of this signal; nothing else fails).
    """
    from ..analysis import dominant_frequency, find_apexes, sampling_interval

    try:
        f0 = dominant_frequency(signal, sampling_interval(time_s))
        table = find_apexes(time_s, signal, dominant_hz=f0, periods=periods)
    except Exception as exc:  # a signal the analysis cannot read must not cost the run
        return {"dominant_hz": math.nan, "apexes": None, "error": f"{type(exc).__name__}: {exc}"}
    apexes = {
        c: [x.item() if hasattr(x, "item") else x for x in table[c].tolist()]
        for c in SIGNAL_APEX_COLUMNS
    }
    return {"dominant_hz": float(f0), "apexes": apexes, "error": ""}


def analyse_trial(trial: Trial, periods: str) -> dict[str, Any]:
    """Analyse the truth angle and every truth signal of ``trial`` (see module docs).

    Parameters
    ----------
    trial : Trial
        The trial; its markers' frame times are the signals' times.
    periods : {"centred", "consecutive"}
        The reading of eq. 8 (the experiment's ``periods``).

    Returns
    -------
    dict
        ``trial`` (its name), ``metadata`` (JSON-able copy), ``signals``: name →
        :func:`analyse_signal` result, the truth angle first under
        :data:`ANGLE_SIGNAL` (when the truth has one), then ``Truth.signals`` in order.
    """
    t = trial.markers.time
    truth = trial.truth
    named: dict[str, np.ndarray] = {}
    if truth.angle_deg is not None:
        named[ANGLE_SIGNAL] = truth.angle_deg
    for name, s in truth.signals.items():
        named[name if name != ANGLE_SIGNAL else f"signals.{name}"] = s
    return {
        "trial": trial.name,
        "metadata": _jsonable(dict(trial.metadata)),
        "signals": {n: analyse_signal(t, s, periods) for n, s in named.items()},
    }


def apex_frame(analysis: Mapping[str, Any]) -> pd.DataFrame:
    """Return the apex table of one analysed signal.

    Parameters
    ----------
    analysis : mapping
        One :func:`analyse_signal` result (as stored in a trial record).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`SIGNAL_APEX_COLUMNS`, one row per apex; empty (with the
        columns) if the analysis has no apex.
    """
    data = analysis.get("apexes")
    if not data:
        return pd.DataFrame(
            {c: pd.Series(dtype=object if c == "kind" else float) for c in SIGNAL_APEX_COLUMNS}
        )
    return pd.DataFrame({c: data[c] for c in SIGNAL_APEX_COLUMNS})


class TrialStore:
    """Read and write the trial records (``trials/<key>.json``) of an output directory.

    Parameters
    ----------
    out : str or Path
        The output directory; the records live in its ``trials`` folder (created on
        the first write).
    """

    def __init__(self, out: str | Path) -> None:
        self.dir = Path(out) / TRIALS_DIR

    def path(self, key: str) -> Path:
        """Return where the record of trial ``key`` lives.

        Parameters
        ----------
        key : str
            The trial's key (:func:`trial_key`).

        Returns
        -------
        Path
            ``<out>/trials/<key>.json``.
        """
        return self.dir / f"{key}.json"

    def keys(self) -> frozenset[str]:
        """Return the keys of every stored record (from the file names: no file is read).

        Returns
        -------
        frozenset of str
            The stems of the ``trials/*.json`` files; empty if the folder is absent.
        """
        if not self.dir.is_dir():
            return frozenset()
        return frozenset(p.stem for p in self.dir.glob("*.json"))

    def write(self, record: Mapping[str, Any]) -> None:
        """Store one record atomically (temporary file + ``os.replace``).

        Parameters
        ----------
        record : mapping
            A trial record (JSON-able, NaN allowed) with its ``key``, as built by
            :func:`~segpose.runner.pipeline.load_and_analyse`.
        """
        from .store import atomic_write_text

        self.dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path(str(record["key"])), json.dumps(record, allow_nan=True))

    def read(self, key: str) -> dict[str, Any] | None:
        """Read the record of ``key``.

        Parameters
        ----------
        key : str
            The trial's key.

        Returns
        -------
        dict or None
            The stored record, or None if absent, unreadable, or stored under
            another key.
        """
        try:
            rec: dict[str, Any] = json.loads(self.path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return rec if rec.get("key") == key else None


def trials_tables(
    out: str | Path, planned: Sequence[Mapping[str, Any]]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Build the ``trials`` (one row per planned trial) and ``signals`` (one row per apex) tables.

    Parameters
    ----------
    out : str or Path
        The output directory holding the trial records.
    planned : sequence of mapping
        The plan's ``trials``: ``trial_id``, ``dataset``, ``trial`` and ``key`` of each.

    Returns
    -------
    trials : pandas.DataFrame
        Columns trial_id, dataset, trial, key, status (``ok`` or ``missing``), signals
        (names, comma separated), ``dominant_hz.<signal>`` and the trial's scalar
        metadata as ``meta.<name>`` (as text where its type differs between trials).
    signals : pandas.DataFrame
        Columns trial_id, signal, then :data:`SIGNAL_APEX_COLUMNS`.
    """
    store = TrialStore(out)
    rows: list[dict[str, Any]] = []
    parts: list[pd.DataFrame] = []
    for p in planned:
        rec = store.read(str(p["key"]))
        row: dict[str, Any] = {
            "trial_id": p["trial_id"],
            "dataset": p["dataset"],
            "trial": p["trial"],
            "key": p["key"],
            "status": "ok" if rec else "missing",
            "signals": ",".join(rec["signals"]) if rec else "",
        }
        if rec:
            for name, a in rec["signals"].items():
                row[f"dominant_hz.{name}"] = float(a["dominant_hz"])
                df = apex_frame(a)
                df.insert(0, "signal", name)
                df.insert(0, "trial_id", p["trial_id"])
                parts.append(df)
            for k, v in rec.get("metadata", {}).items():
                if isinstance(v, bool | int | float | str) or v is None:
                    row[f"meta.{k}"] = v
        rows.append(row)
    trials = pd.DataFrame(rows)
    empty = pd.DataFrame(
        {c: pd.Series(dtype=object) for c in ("trial_id", "signal")}
        | {c: apex_frame({}).iloc[:, i] for i, c in enumerate(SIGNAL_APEX_COLUMNS)}
    )
    signals = pd.concat([empty, *parts], ignore_index=True) if parts else empty
    signals["k"] = signals["k"].astype(int)
    # metadata of mixed types per column (e.g. a number in one trial, text in another) as text
    for c in trials.columns:
        if c.startswith("meta.") and trials[c].map(type).nunique() > 1:
            trials[c] = trials[c].map(lambda v: "" if v is None else str(v))
    return trials, signals


def signal_figures(
    plan: dict[str, Any], out: Path, cells: pd.DataFrame, figs: Path, captions: dict[str, str]
) -> list[str]:
    """Write the report's Fig. 2a+b section: the report trial's truth-signal backbones.

    The section gives the trial's natural frequencies (from its metadata), the dominant
    frequency of each truth signal, and a figure of their frequency backbones.

    Parameters
    ----------
    plan : dict
        The run's plan; its ``trials`` and ``report.trial`` (default: the first trial
        with an ``ok`` cell, else the first planned trial) choose the trial.
    out : Path
        The output directory holding the trial records.
    cells : pandas.DataFrame
        The cells table (its ``status`` and ``trial_id`` columns).
    figs : Path
        Folder the figure is drawn into (``signal_backbones__<trial>.png``).
    captions : dict of str to str
        Figure file name → caption; the new figure's caption is added to it.

    Returns
    -------
    list of str
        The Markdown lines of the section; empty when the plan has no trials or the
        trial has no record.
    """
    from . import figures as F
    from .report import _fmt

    planned = plan.get("trials") or []
    if not planned:
        return []
    cfg = plan.get("report", {}) or {}
    ok = cells[cells["status"] == "ok"]
    wanted = cfg.get("trial") or (ok["trial_id"].iloc[0] if len(ok) else planned[0]["trial_id"])
    entry = next((t for t in planned if t["trial_id"] == wanted), planned[0])
    rec = TrialStore(out).read(entry["key"])
    if rec is None:
        return []
    meta = rec.get("metadata", {})
    md = [f"### Truth signals of {entry['trial_id']}", ""]
    freqs = [
        f"{k} = {_fmt(float(meta[k]))}"
        for k in FREQUENCY_METADATA
        if isinstance(meta.get(k), int | float)
    ]
    if freqs:
        md += [f"Natural frequencies from the trial's metadata: {', '.join(freqs)}.", ""]
    apx = {n: apex_frame(a) for n, a in rec["signals"].items()}
    apx = {n: a for n, a in apx.items() if len(a)}
    dom = [
        f"{n}: {_fmt(float(a['dominant_hz']))} Hz"
        for n, a in rec["signals"].items()
        if math.isfinite(float(a["dominant_hz"]))
    ]
    if dom:
        md += [f"Dominant frequency (spectral peak) of each truth signal: {'; '.join(dom)}.", ""]
    if not apx:
        return md
    slug = "".join(ch if ch.isalnum() else "_" for ch in entry["trial_id"])[:80].strip("_")
    name = f"signal_backbones__{slug}.png"
    captions[name] = F.signal_backbones(apx, meta, entry["trial_id"], figs / name)
    return [*md, f"![backbones](figures/{name})", "", f"*{captions[name]}*", ""]

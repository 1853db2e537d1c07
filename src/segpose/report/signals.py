"""The truth signals of each trial in the report: the ``trials`` and ``signals`` tables and Fig. 2a+b."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from ..store.trials import FREQUENCY_METADATA, SIGNAL_APEX_COLUMNS, TrialStore, apex_frame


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
            # samples the readers' plausibility check flagged (segpose.io.plausibility_report)
            "implausible_samples": len(rec.get("plausibility", [])) if rec else 0,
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
    from .formatting import fmt as _fmt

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
    from functools import partial

    from .figure_sets import _draw

    # drawn at once, or queued with the other figures inside figure_sets.drawing_in_parallel
    name = f"signal_backbones__{slug}.png"
    _draw(md, captions, figs, name, partial(signal_backbones, apx, meta, entry["trial_id"]))
    return md


def natural_frequency_key(signal: str) -> str:
    """Return the metadata entry holding a signal's natural frequency (drawn as a dashed line).

    Parameters
    ----------
    signal : str
        The signal's name: a ``Truth.signals`` key, or ``"angle_deg"`` for the truth
        angle.

    Returns
    -------
    str
        ``f_<prefix>_hz`` with ``prefix`` the signal's name up to its first underscore
        (``slider_mm`` → ``f_slider_hz``); for the truth angle, ``f_pendulum_hz``.
    """
    from ..store.trials import ANGLE_SIGNAL

    if signal == ANGLE_SIGNAL:
        return "f_pendulum_hz"
    return f"f_{signal.split('_', 1)[0]}_hz"


def signal_backbones(
    apexes: Mapping[str, pd.DataFrame],
    metadata: Mapping[str, object],
    trial: str,
    path: Path,
) -> str:
    """Draw the frequency backbones of a trial's truth signals side by side (Figs. 2a and 2b).

    Parameters
    ----------
    apexes : mapping
        Signal name → its apex table (columns kind, theta_deg, f_hz), the truth angle
        (``angle_deg``) first.
    metadata : mapping
        The trial's metadata; ``f_<prefix>_hz`` entries (see
        :func:`natural_frequency_key`) are drawn as dashed lines.
    trial : str
        The trial's id, for the caption.
    path : Path
        Where to save the PNG (a PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    import matplotlib.pyplot as plt
    import numpy as np

    from ..store.trials import ANGLE_SIGNAL
    from .figures import WIDTH_IN, save
    from .labels import axis_label
    from .styles import PALETTE

    names = list(apexes)
    fig, axes = plt.subplots(
        1, len(names), figsize=(WIDTH_IN, 2.8), squeeze=False, layout="constrained"
    )
    parts = []
    for i, (ax, name) in enumerate(zip(axes[0], names)):
        a = apexes[name]
        letter = "abcdefghijklmnopqrstuvwxyz"[i % 26]
        for (kind, mk, label), c in zip((("max", "^", "maxima"), ("min", "v", "minima")), PALETTE):
            sel = a[a["kind"] == kind]
            ax.plot(sel["f_hz"], sel["theta_deg"].abs(), mk, color=c, mfc="none", ms=4, label=label)
        f_nat = metadata.get(natural_frequency_key(name))
        if isinstance(f_nat, int | float) and np.isfinite(f_nat):
            ax.axvline(float(f_nat), color="k", ls="--", lw=0.8, label=f"natural {f_nat:.3g} Hz")
        what = "truth angle θ" if name == ANGLE_SIGNAL else name
        ax.set_title(
            f"({letter}) {what if name == ANGLE_SIGNAL else axis_label(name).split(' (')[0]}"
        )
        ax.set_xlabel(axis_label("f_hz"))
        ax.set_ylabel(f"|amplitude| at the apex: {axis_label(name)}")
        ax.legend(frameon=False)
        parts.append(f"({letter}) {what}")
    save(fig, path)
    return (
        f"Frequency backbones of the truth signals of {trial}: {', '.join(parts)}; each apex's "
        "amplitude (spline-refined) against its eq. 8 instantaneous frequency, maxima ▲ and "
        "minima ▼, dashed: the natural frequency from the trial's metadata (the paper's "
        "Figs. 2a, pendulum, and 2b, slider mass)."
    )

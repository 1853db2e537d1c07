"""The per-axis and agreement tables' files, their report section and the per-axis figure."""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..store import CellStore
from .agreement import bland_altman_table, draw_bland_altman, joint_angle_frames
from .axes import axes_table, per_trial_axes
from .formatting import to_markdown, write_tables

_AXIS_LABELS = {
    "rot_ml_rms_deg": "about ML (Z)",
    "rot_ap_rms_deg": "about AP (X)",
    "rot_long_rms_deg": "about long (Y)",
    "ml_rms_mm": "along ML (Z)",
    "ap_rms_mm": "along AP (X)",
    "long_rms_mm": "along long (Y)",
}


def _options(plan: dict[str, Any]) -> tuple[dict[str, str], list[list[str]], str, float]:
    cfg = plan.get("report") or {}
    board = cfg.get("leaderboard")
    board = board if isinstance(board, dict) else {}
    sequences, pairs = dict(cfg.get("axes") or {}), list(cfg.get("agreement") or [])
    return sequences, pairs, board.get("baseline", "svd"), float(board.get("margin_deg", 0.5))


def axes_tables(
    cells: pd.DataFrame, plan: dict[str, Any], store: CellStore
) -> dict[str, pd.DataFrame]:
    """Build ``axes`` (with a leaderboard) and ``bland_altman`` (with joints), beside the other tables.

    Parameters
    ----------
    cells : pandas.DataFrame
        The cells table.
    plan : dict
        The run's plan (its ``joints`` and ``[report]`` axes, agreement, leaderboard).
    store : CellStore
        The cell store.

    Returns
    -------
    dict of str to pandas.DataFrame
        Table name → table; without a ``[report] leaderboard`` or a bone truth, no
        ``axes``; without a joint, no ``bland_altman``.
    """
    from .leaderboard import rank_against_baseline

    sequences, pairs, baseline, margin = _options(plan)
    out: dict[str, pd.DataFrame] = {}
    # the per-axis view of the leaderboard: made where the experiment asks for a leaderboard
    # ([report] leaderboard), as the SPM table is; every cell keeps its per-axis columns
    board = (plan.get("report") or {}).get("leaderboard")
    per_trial = per_trial_axes(cells, store, sequences, baseline) if board else pd.DataFrame()
    if not per_trial.empty:
        # the leaderboard's trial-level row builder, its margin in each measure's unit
        rank = partial(rank_against_baseline, margin=margin)
        out["axes"] = axes_table(per_trial, rank, baseline=baseline)
    if plan.get("joints"):
        frames = joint_angle_frames(cells, plan, store)
        if not frames.empty:
            out["bland_altman"] = bland_altman_table(frames, pairs)
    return out


def draw_axes(board: pd.DataFrame, path: Path) -> str:
    """Draw the per-axis errors per estimator, one row of panels per segment type.

    Left: the RMS rotation error about each anatomical axis (deg); right: the RMS origin
    error along it (mm); bars: the mean over trials, one per estimator, without a prefilter
    (``none``) where the table has it, else under its first prefilter.

    Parameters
    ----------
    board : pandas.DataFrame
        The ``axes`` table.
    path : Path
        The PNG written.

    Returns
    -------
    str
        The figure's caption.
    """
    import matplotlib.pyplot as plt

    from .figures import save

    prefilters = list(dict.fromkeys(board["prefilter"].astype(str)))
    pre = "none" if "none" in prefilters else prefilters[0]
    b = board[board["prefilter"] == pre]
    segments = sorted(b["segment"].unique())
    methods = sorted(set(b["method"]))
    fig, axs = plt.subplots(len(segments), 2, figsize=(11, 2.8 * len(segments)), squeeze=False)
    width = 0.8 / max(len(methods), 1)
    for row, seg in zip(axs, segments, strict=True):
        for ax, unit in zip(row, ("deg", "mm"), strict=True):
            measures = [m for m in _AXIS_LABELS if m.endswith(unit)]
            g = b[(b["segment"] == seg) & b["measure"].isin(measures)]
            for k, method in enumerate(methods):
                v = g[g["method"] == method].set_index("measure")["value"]
                x = np.arange(len(measures)) + (k - (len(methods) - 1) / 2) * width
                ax.bar(x, [v.get(m, np.nan) for m in measures], width, label=method)
            ax.set_xticks(np.arange(len(measures)), [_AXIS_LABELS[m] for m in measures])
            ax.set_ylabel(f"{seg}: RMS error ({unit})")
    axs[0][1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save(fig, path)
    return (
        f"Per-axis bone-pose errors (prefilter {pre}): RMS of the error rotation's Cardan angle "
        "about each anatomical axis (ISB sequence per segment type) and of the origin error "
        "along it, mean over trials, per estimator."
    )


def axes_section(out: Path, tables: Path, written: list[str]) -> list[str]:
    """Write the per-axis and agreement tables; return their report section.

    Parameters
    ----------
    out : Path
        The output directory (``axes.parquet``, ``bland_altman.parquet``).
    tables : Path
        The folder of the report's tables.
    written : list of str
        The tables written so far (appended to).

    Returns
    -------
    list of str
        The Markdown lines (empty without either table).
    """
    md: list[str] = []
    if (out / "axes.parquet").exists():
        board = pd.read_parquet(out / "axes.parquet")
        cap = (
            "Per-axis bone-pose errors per segment type: value = mean over trials of the "
            "per-trial RMS (deg about, mm along each anatomical axis), bias = mean of the "
            "per-trial signed means; diff and CI: paired difference to the baseline under "
            "the same prefilter; p: Wilcoxon, corrected within the segment type."
        )
        write_tables(board, tables, "axes", cap, keys=("segment", "method"))
        written.append("axes")
        md += ["## Per-axis errors", "", cap, ""]
    if (out / "bland_altman.parquet").exists():
        ba = pd.read_parquet(out / "bland_altman.parquet")
        cap = (
            "Bland–Altman agreement of each joint angle with the reference (deg): bias and 95 % "
            "limits of agreement, trials as subjects, repeated-measures corrected (Bland & "
            "Altman 2007)."
        )
        write_tables(ba, tables, "bland_altman", cap, keys=("joint", "method"))
        written.append("bland_altman")
        md += ["## Joint-angle agreement", "", cap, "", to_markdown(ba), ""]
    return md


def axes_figures(out: Path, figs: Path, captions: dict[str, str]) -> list[str]:
    """Draw the per-axis figure and one Bland–Altman figure per joint (its first method).

    Parameters
    ----------
    out : Path
        The output directory (its ``axes`` and ``bland_altman`` tables, plan and store).
    figs : Path
        The figures folder (PNG and PDF of each).
    captions : dict of str to str
        Figure file name → caption (added to).

    Returns
    -------
    list of str
        The Markdown of the figures (empty without either table).
    """
    from .figure_sets import _draw

    md: list[str] = []
    if (out / "axes.parquet").exists():
        board = pd.read_parquet(out / "axes.parquet")
        if len(board):
            md += ["### Per-axis errors", ""]
            _draw(md, captions, figs, "axes.png", partial(draw_axes, board))
    if not (out / "bland_altman.parquet").exists():
        return md
    from ..store import load_plan

    ba = pd.read_parquet(out / "bland_altman.parquet")
    cells = pd.read_parquet(out / "cells.parquet")
    plan, store = load_plan(out), CellStore(out)
    frames_of: dict[str, pd.DataFrame] = {}  # method → its frames, every joint's
    for joint, g in ba[ba["reference"] == "truth"].groupby("joint", sort=False):
        method = str(g["method"].iloc[0])
        # the frames of the one method drawn, not of every method (the table has them all)
        if method not in frames_of:
            frames_of[method] = joint_angle_frames(cells[cells["method"] == method], plan, store)
        frames = frames_of[method]
        md += [f"### Agreement: {joint}", ""]
        draw = partial(draw_bland_altman, frames[frames["joint"] == joint], g, method)
        _draw(md, captions, figs, f"bland_altman__{joint}.png", draw)
    return md

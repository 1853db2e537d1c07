"""Error curves over the movement and SPM paired t-tests against the baseline estimator.

For a run with bone truth (a ``[report] leaderboard``), every ok cell's per-frame
orientation error (its stored series, deg) is normalised to 101 nodes
(:mod:`segpose.analysis.curves`): over the gait window its trial's events give (the trial
record's ``metadata.events_s``: a cycle, stance or swing), else over the whole trial. Per
segment type (:func:`~segpose.report.leaderboard.segment_type`), prefilter and analysis:

* ``tables/curves.csv``: the mean ± SD error curve of each method across its trials;
* ``tables/spm.csv``: an SPM paired t-test (spm1d, α = 0.05, two-tailed) of each
  estimator's curves against the baseline's on the trials both completed, one row per
  supra-threshold cluster (:data:`SPM_COLUMNS`), or one row saying there is none or why
  no test was made;
* one spm1d-style figure per segment type and prefilter with a test: the mean ± SD
  curves, and the t curve with ±t* and the clusters shaded.

t > 0 where the estimator's error is above the baseline's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..analysis.curves import (
    N_POINTS,
    SpmResult,
    curve_stats,
    event_window,
    normalise_time,
    normalise_window,
    spm_paired,
)
from ..store import CellStore
from ..store.trials import TrialStore
from .figure_sets import _draw, later, slug
from .formatting import to_markdown, write_tables
from .leaderboard import segment_type

#: Columns of ``tables/spm.csv``.
SPM_COLUMNS = (
    "segment",
    "prefilter",
    "analysis",
    "method",
    "baseline",
    "n_trials",
    "normalised_by",
    "alpha",
    "df",
    "fwhm_nodes",
    "t_critical",
    "t_max_abs",
    "cluster",
    "cluster_start_pct",
    "cluster_end_pct",
    "cluster_p",
    "direction",
    "note",
)
#: Columns of ``tables/curves.csv``.
CURVE_COLUMNS = (
    "segment",
    "prefilter",
    "analysis",
    "method",
    "n_trials",
    "pct",
    "mean_deg",
    "sd_deg",
)
ALPHA = 0.05


def trial_events(out: Path, plan: Mapping[str, Any]) -> dict[str, dict[str, list[float]]]:
    """Each planned trial's events, from its trial record.

    Parameters
    ----------
    out : Path
        The output directory.
    plan : Mapping
        Its stored plan.

    Returns
    -------
    dict
        ``trial_id`` → event kind → times, s (trials without events are left out).
    """
    store = TrialStore(out)
    events: dict[str, dict[str, list[float]]] = {}
    for p in plan.get("trials", []):
        rec = store.read(str(p["key"])) or {}
        ev = (rec.get("metadata") or {}).get("events_s")
        if isinstance(ev, dict) and ev:
            events[str(p["trial_id"])] = ev
    return events


def cell_curve(
    store: Any, key: str, events: Mapping[str, Any] | None
) -> tuple[np.ndarray, str] | None:
    """The normalised orientation-error curve of one stored cell, and what it spans.

    Parameters
    ----------
    store : CellStore
        The output directory's cell store.
    key : str
        The cell's key.
    events : Mapping or None
        The trial's events (kind → times, s), or None.

    Returns
    -------
    tuple of (numpy.ndarray, str) or None
        The 101-node curve and its basis (``"time"`` or the gait window's kind); None
        where the cell has no orientation-error series.
    """
    rec = store.read(key)
    s = store.series_arrays(rec) if rec else None
    if s is None or "orientation_err_deg" not in s or len(s["time_s"]) < 2:
        return None
    t = s["time_s"].astype(float)
    e = s["orientation_err_deg"].astype(float)
    window = event_window(events, float(t[0]), float(t[-1])) if events else None
    if window is None:
        return normalise_time(t, e), "time"
    return normalise_window(t, e, window[0], window[1]), window[2]


def _group_curves(
    g: pd.DataFrame, store: Any, events: Mapping[str, Any]
) -> dict[str, dict[str, tuple[np.ndarray, str]]]:
    """estimator → unit → (curve, basis) for the ok cells of one group."""
    out: dict[str, dict[str, tuple[np.ndarray, str]]] = {}
    for _, c in g.iterrows():
        got = cell_curve(store, str(c["key"]), events.get(str(c["trial_id"])))
        if got is not None:
            out.setdefault(str(c["estimator"]), {})[str(c["unit"])] = got
    return out


def _basis(items: list[tuple[np.ndarray, str]]) -> str:
    kinds = pd.Series([b for _, b in items]).value_counts()
    return ", ".join(f"{k} ({n})" for k, n in sorted(kinds.items()))


def _spm_rows(key: dict[str, Any], res: SpmResult, basis: str) -> list[dict[str, Any]]:
    """One row per cluster, or one row saying there is none (or why no test)."""
    t_max = float(np.nanmax(np.abs(res.t))) if np.isfinite(res.t).any() else math.nan
    base = {
        **key,
        "n_trials": res.n_trials,
        "normalised_by": basis,
        "alpha": res.alpha,
        "df": res.df,
        "fwhm_nodes": res.fwhm,
        "t_critical": res.t_critical,
        "t_max_abs": t_max,
    }
    none = {"cluster": 0, "cluster_start_pct": math.nan, "cluster_end_pct": math.nan}
    if not res.clusters:
        if not np.isfinite(res.t).any():  # no test: the note says why
            note = res.note
        else:
            note = "no supra-threshold cluster" + (f" ({res.note})" if res.note else "")
        return [{**base, **none, "cluster_p": math.nan, "direction": "", "note": note}]
    return [
        {
            **base,
            "cluster": i,
            "cluster_start_pct": c.start_pct,
            "cluster_end_pct": c.end_pct,
            "cluster_p": c.p,
            "direction": "above baseline" if c.sign > 0 else "below baseline",
            "note": res.note,
        }
        for i, c in enumerate(res.clusters, 1)
    ]


def spm_tables(
    out: str | Path,
    plan: Mapping[str, Any],
    cells: pd.DataFrame,
    baseline: str = "svd",
    store: Any = None,
) -> tuple[pd.DataFrame, pd.DataFrame, dict[tuple[str, str, str], dict[str, Any]]]:
    """The SPM table, the curves table and, per group, what the figure draws.

    Parameters
    ----------
    out : str or Path
        The output directory (its store and trial records).
    plan : mapping
        The run's plan.
    cells : pandas.DataFrame
        The cells table.
    baseline : str, default "svd"
        The estimator every other one is tested against.
    store : CellStore, optional
        Where the series are read (``read(key)``, ``series(record)``); default: the
        output directory's.

    Returns
    -------
    spm : pandas.DataFrame
        Columns :data:`SPM_COLUMNS`.
    curves : pandas.DataFrame
        Columns :data:`CURVE_COLUMNS` (101 rows per method and group).
    drawn : dict
        (segment, prefilter, analysis) → ``{"curves": {estimator: (mean, sd, n)},
        "tests": {estimator: SpmResult}}``.
    """
    out = Path(out)
    store, events = store or CellStore(out), trial_events(out, plan)
    ok = cells[cells["status"] == "ok"].copy()
    ok["segment"] = [segment_type(str(c)) for c in ok["cluster"]]
    rows: list[dict[str, Any]] = []
    crows: list[pd.DataFrame] = []
    drawn: dict[tuple[str, str, str], dict[str, Any]] = {}
    for keys, g in ok.groupby(["segment", "prefilter", "analysis"], sort=True):
        seg, pre, ana = (str(k) for k in keys)
        by_est = _group_curves(g, store, events)
        group: dict[str, dict[str, Any]] = {"curves": {}, "tests": {}}
        for est, units in by_est.items():
            mean, sd = curve_stats(np.stack([c for c, _ in units.values()]))
            group["curves"][est] = (mean, sd, len(units))
            crows.append(_curve_frame(seg, pre, ana, est, mean, sd, len(units)))
        base = by_est.get(baseline, {})
        for est, units in by_est.items():
            if est == baseline or not base:
                continue
            common = sorted(set(units) & set(base))
            res = spm_paired(
                np.stack([units[u][0] for u in common]) if common else np.empty((0, N_POINTS)),
                np.stack([base[u][0] for u in common]) if common else np.empty((0, N_POINTS)),
                alpha=ALPHA,
            )
            group["tests"][est] = res
            key = {"segment": seg, "prefilter": pre, "analysis": ana, "method": est}
            rows += _spm_rows(
                {**key, "baseline": baseline}, res, _basis([units[u] for u in common])
            )
        drawn[(seg, pre, ana)] = group
    spm = pd.DataFrame(rows, columns=list(SPM_COLUMNS))
    curves = pd.concat(crows, ignore_index=True) if crows else pd.DataFrame(columns=CURVE_COLUMNS)
    return spm, curves, drawn


def _curve_frame(
    seg: str, pre: str, ana: str, est: str, mean: np.ndarray, sd: np.ndarray, n: int
) -> pd.DataFrame:
    q = len(mean)
    return pd.DataFrame(
        {
            "segment": seg,
            "prefilter": pre,
            "analysis": ana,
            "method": est,
            "n_trials": n,
            "pct": np.linspace(0.0, 100.0, q),
            "mean_deg": mean,
            "sd_deg": sd,
        }
    )


def draw_spm(group: Mapping[str, Any], baseline: str, title: str, path: Path) -> str:
    """Draw one group's curves and SPM t curves (spm1d's style).

    Parameters
    ----------
    group : Mapping
        ``tests`` (method → SpmResult) and ``curves`` (method → mean, sd, n).
    baseline : str
        The baseline method.
    title : str
        The figure's title.
    path : Path
        Where to save it (PNG and PDF).

    Returns
    -------
    str
        The figure's caption.
    """
    import matplotlib.pyplot as plt

    from .figures import save

    tests: dict[str, SpmResult] = group["tests"]
    ests = list(tests)
    fig, axes = plt.subplots(2, len(ests), figsize=(2.6 * len(ests), 4.6), squeeze=False)
    x = np.linspace(0.0, 100.0, N_POINTS)
    for j, est in enumerate(ests):
        top, bottom = axes[0, j], axes[1, j]
        for name, colour in ((baseline, "0.4"), (est, "C0")):
            mean, sd, n = group["curves"][name]
            top.plot(x, mean, color=colour, lw=1.0, label=f"{name} (n={n})")
            top.fill_between(x, mean - sd, mean + sd, color=colour, alpha=0.2, lw=0)
        top.set_title(est, fontsize=8)
        top.legend(fontsize=6, frameon=False)
        res = tests[est]
        _draw_t(bottom, x, res)
        top.tick_params(labelsize=7)
        bottom.tick_params(labelsize=7)
        bottom.set_xlabel("% of the movement", fontsize=7)
    axes[0, 0].set_ylabel("orientation error (deg)", fontsize=7)
    axes[1, 0].set_ylabel("SPM{t}", fontsize=7)
    fig.suptitle(title, fontsize=9)
    save(fig, path)
    plt.close(fig)
    return (
        f"{title}: mean ± SD orientation error across trials (top) and the SPM paired t "
        f"curve against {baseline} (bottom; dashed: ±t* at α = {ALPHA:g}, two-tailed, "
        "random-field theory; shaded: supra-threshold clusters with their p)."
    )


def _draw_t(ax: Any, x: np.ndarray, res: SpmResult) -> None:
    if not np.isfinite(res.t).any():
        ax.text(0.5, 0.5, res.note, ha="center", va="center", fontsize=6, transform=ax.transAxes)
        return
    ax.plot(x, res.t, color="k", lw=1.0)
    ax.axhline(0.0, color="0.6", lw=0.5)
    for s in (1, -1):
        ax.axhline(s * res.t_critical, color="r", ls="--", lw=0.8)
    for c in res.clusters:
        inside = (x >= c.start_pct) & (x <= c.end_pct)
        edge = res.t_critical * c.sign
        ax.fill_between(x, edge, res.t, where=inside, color="0.6", alpha=0.6, lw=0)
        ax.text(
            (c.start_pct + c.end_pct) / 2,
            edge,
            f"p={c.p:.3g}",
            fontsize=6,
            ha="center",
            va="bottom" if c.sign > 0 else "top",
        )
    ax.text(1, res.t_critical, f"t*={res.t_critical:.2f}", fontsize=6, va="bottom")


def spm_section(
    out: Path,
    plan: Mapping[str, Any],
    cells: pd.DataFrame,
    tables: Path,
    figs: Path,
    written: list[str],
    captions: dict[str, str],
) -> list[str]:
    """The report's SPM section (runs with a ``[report] leaderboard``, against its baseline).

    Parameters
    ----------
    out : Path
        The output directory.
    plan : Mapping
        Its stored plan.
    cells : pandas.DataFrame
        The cells table.
    tables, figs : Path
        Where the tables and the figures go.
    written : list of str
        The table files written so far (appended to).
    captions : dict of str to str
        Figure file name → caption, completed with the figures drawn.

    Returns
    -------
    list of str
        The section's Markdown lines (empty without a leaderboard).
    """
    board = (plan.get("report") or {}).get("leaderboard")
    if not board:
        return []
    baseline = board.get("baseline", "svd") if isinstance(board, dict) else "svd"
    spm, curves, drawn = spm_tables(out, plan, cells, baseline)
    if spm.empty:
        return []
    curves.to_csv(tables / "curves.csv", index=False)
    cap = (
        f"SPM paired t-tests of each estimator's orientation-error curve (101 nodes over the "
        f"movement) against {baseline}'s, per segment type and prefilter, on the trials both "
        f"completed; α = {ALPHA:g}, two-tailed, critical t* by random-field theory (spm1d) "
        "with the smoothness estimated from the residuals; one row per supra-threshold "
        "cluster (0–100 %), or none. Several tasks are pooled per segment type."
    )
    write_tables(spm, tables, "spm", cap, keys=("segment", "method"))
    written.append("spm")
    md = ["## Error curves and SPM", "", cap, "", to_markdown(spm), ""]
    for (seg, pre, ana), group in drawn.items():
        if not any(np.isfinite(r.t).any() for r in group["tests"].values()):
            continue
        name = f"spm__{slug(f'{seg}__{pre}' + (f'__{ana}' if ana else ''))}.png"
        title = f"{seg}, {pre}" + (f", {ana}" if ana else "")
        _draw(md, captions, figs, name, later("spm.draw_spm", group, baseline, title))
    return md

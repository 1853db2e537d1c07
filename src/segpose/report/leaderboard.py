"""The real-bone leaderboard: every method against a baseline, per segment type, trial by trial.

For the cells whose truth is a bone pose (intracortical pins, fluoroscopy: the ISB STA
recordings), each cell (one trial × segment × method) gives **per-trial** values, over its
scored frames only (the calibration frames, where the error is 0 by construction, are not
scored: :func:`segpose.compute.anchors.scored_frames`): the mean, 95th percentile and
maximum of the orientation error (deg), the mean origin error (mm).

* The segment type is the cluster name without a side token (``R_thigh`` → ``thigh``; see
  :func:`segment_type`), so every lab's thighs are ranked together.
* The **trial is the unit, the lab the cluster**: a row's ``orientation_mean_deg`` is the
  mean over its trials of each trial's mean orientation error, and the test compares the
  same quantity with the baseline's, trial by trial
  (:func:`segpose.analysis.verdicts.paired_comparison`: a paired t, or a mixed model with
  a lab random intercept with 3 labs or more). One long trial cannot stand for a type.
* ``p_corrected``: Holm within each segment type × prefilter, over that group's
  comparisons with the baseline only.
* ``verdict`` (:func:`segpose.analysis.verdicts.verdict`): ``baseline``, ``same`` (poses
  equal to the baseline's within 1e-6° on every scored frame of every trial, read from the
  stored bone quaternions), ``better``, ``worse``, ``equivalent`` (TOST within ±margin),
  ``undetermined``.
* Rank within each (segment type, prefilter) by ``orientation_mean_deg``; rows within
  0.01° of the first row of a rank share it; ``same`` rows share the baseline's rank.
* Frame-pooled figures are kept as descriptive ``pooled_*`` columns only.

Rows are built on the trials every estimator of that prefilter completed (a trial one
estimator failed is left out for all, so that no method is ranked on an easier set).
Leave-one-lab-out rows for a tuned parameter: :mod:`segpose.report.leaderboard_tune`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..analysis.verdicts import holm_within, paired_comparison, verdict
from ..store import CellStore
from ..store.schema import BONE_Q

#: Leading or trailing side tokens removed from a cluster name to get its segment type.
_SIDE = re.compile(r"^(?:left|right|l|r)[_\-. ]+|[_\-. ]+(?:left|right|l|r)$", re.I)
_GLUED_SIDE = re.compile(r"(?<=[a-z])[LR]$")
#: Rows whose value is within this of a rank's first row share its rank (deg).
RANK_TIE_DEG = 0.01
#: Poses within this of the baseline's on every scored frame are ``same`` (deg).
SAME_TOLERANCE_DEG = 1e-6

#: The columns of :func:`rank_against_baseline` (``<value>`` is the measure ranked).
RANK_COLUMNS = (
    "segment",
    "prefilter",
    "method",
    "rank",
    "n_trials",
    "n_labs",
    "<value>",
    "diff_deg",
    "ci_low_deg",
    "ci_high_deg",
    "p",
    "p_corrected",
    "p_tost",
    "verdict",
    "test",
    "baseline",
    "note",
)
#: Per-trial measures summarised by :func:`leaderboard_table` (mean over trials unless max).
TRIAL_MEASURES = (
    "orientation_mean_deg",
    "orientation_p95_deg",
    "orientation_max_deg",
    "position_mean_mm",
    "flagged_fraction",
    "jump_max_deg",
    "n_scored_frames",
)
#: The columns of :func:`leaderboard_table` (``tables/leaderboard.csv``): the row builder's,
#: ranked on the mean orientation error, then the other per-trial summaries and the pooled
#: descriptive figures.
LEADERBOARD_COLUMNS = (
    *(TRIAL_MEASURES[0] if c == "<value>" else c for c in RANK_COLUMNS),
    *TRIAL_MEASURES[1:],
    "pooled_frames",
    "pooled_orientation_mean_deg",
    "pooled_orientation_p95_deg",
    "estimator",
)


def segment_type(cluster: str) -> str:
    """Return the segment type of a cluster name: lower case, without a side token.

    Parameters
    ----------
    cluster : str
        A cluster name such as ``R_thigh``, ``L-shank``, ``left_humerus`` or ``scapulaR``.

    Returns
    -------
    str
        ``thigh``, ``shank``, ``humerus``, ``scapula`` …: the name with one leading or
        trailing side token (l, r, left, right, separated by ``_ - .`` or a space, or a
        capital L/R glued to the end) removed, lower case.
    """
    name = _SIDE.sub("", cluster.strip(), count=1)
    if name == cluster.strip():
        name = _GLUED_SIDE.sub("", name, count=1)
    return (name or cluster).lower()


def _estimator_of(method: str) -> str:
    """The estimator label of a method ``prefilter/estimator[@analysis]``."""
    return method.split("/", 1)[-1].split("@", 1)[0]


def _group_keys(df: pd.DataFrame) -> list[str]:
    return ["segment", "prefilter", "analysis"] if "analysis" in df else ["segment", "prefilter"]


def _shared_ranks(values: np.ndarray) -> np.ndarray:
    """Competition ranks of ``values`` ascending; a value within RANK_TIE_DEG of its rank's
    first value shares that rank (NaN last, each its own rank)."""
    order = np.argsort(np.where(np.isfinite(values), values, np.inf), kind="stable")
    ranks = np.empty(values.size, dtype=int)
    first = math.nan
    rank = 0
    for pos, i in enumerate(order):
        v = values[i]
        if not (math.isfinite(v) and math.isfinite(first) and v - first <= RANK_TIE_DEG):
            rank, first = pos + 1, v
        ranks[i] = rank
    return ranks


def _row(g: pd.DataFrame, base: pd.DataFrame | None, value: str, margin: float) -> dict[str, Any]:
    """One method's statistics against the baseline's trials (``base``; None: the baseline)."""
    vals = g.set_index("trial")[value].astype(float)
    out: dict[str, Any] = {
        "n_trials": int(np.isfinite(vals).sum()),
        "n_labs": int(g.loc[np.isfinite(g[value].astype(float)), "lab"].nunique()),
        value: float(vals.mean()),
        "same": False,
        "p": math.nan,
        "p_tost": math.nan,
        "diff_deg": math.nan,
        "ci_low_deg": math.nan,
        "ci_high_deg": math.nan,
        "test": "",
        "note": "",
    }
    if base is None:
        out["note"] = "the baseline"
        return out
    b = base.set_index("trial")[value].astype(float)
    trials = vals.index.intersection(b.index)
    same = g.set_index("trial")["same_as_baseline"].reindex(trials).fillna(False)
    if len(trials) and bool(same.all()):
        out.update(same=True, diff_deg=0.0, note="poses equal the baseline's on every scored frame")
        return out
    d = (vals[trials] - b[trials]).to_numpy(float)
    labs = g.set_index("trial")["lab"].reindex(trials).to_numpy(object)
    res = paired_comparison(d, labs, margin=margin)
    out.update(
        diff_deg=res.diff,
        ci_low_deg=res.ci_low,
        ci_high_deg=res.ci_high,
        p=res.p,
        p_tost=res.p_tost,
        test=res.test,
        note=res.note,
    )
    return out


def rank_against_baseline(
    per_trial: pd.DataFrame, value: str, *, baseline: str = "svd", margin: float = 0.5
) -> pd.DataFrame:
    """Rank every method per (segment, prefilter) by ``value`` and test it against the baseline.

    Parameters
    ----------
    per_trial : pandas.DataFrame
        One row per trial × method, columns ``segment``, ``prefilter``, ``method``
        (``prefilter/estimator[@analysis]``), ``trial``, ``lab``, ``value`` and the bool
        ``same_as_baseline`` (the method's poses equal the baseline's within 1e-6° on every
        scored frame of that trial); optional ``analysis`` (a group key with it).
    value : str
        The per-trial measure (lower is better), e.g. ``"orientation_mean_deg"``.
    baseline : str, default "svd"
        The baseline's estimator label (the ``estimator`` of ``method``).
    margin : float, default 0.5
        The equivalence margin of the TOST, in the unit of ``value``.

    Returns
    -------
    pandas.DataFrame
        One row per (segment, prefilter[, analysis], method), columns
        :data:`RANK_COLUMNS` with ``<value>`` = ``value`` (the mean over the method's trials),
        sorted by group and rank. ``diff_deg`` etc. are in the unit of ``value``. The Holm
        family of ``p_corrected`` is the group's comparisons with its baseline.
    """
    keys = _group_keys(per_trial)
    rows: list[dict[str, Any]] = []
    for gkey, grp in per_trial.groupby(keys, sort=True):
        is_base = np.array([_estimator_of(str(m)) == baseline for m in grp["method"]])
        base_methods = sorted(set(grp.loc[is_base, "method"]))
        base = grp[grp["method"] == base_methods[0]] if base_methods else None
        for method, g in grp.groupby("method", sort=True):
            is_b = base is not None and method == base_methods[0]
            stats = _row(g, None if is_b else base, value, margin)
            if base is None:
                stats["note"] = f"no {baseline} cell in this group"
            rows.append(
                {
                    **dict(zip(keys, gkey, strict=True)),
                    "method": method,
                    "is_baseline": is_b,
                    "baseline": base_methods[0] if base_methods else "",
                    **stats,
                }
            )
    df = pd.DataFrame(rows)
    if df.empty:
        cols = [value if c == "<value>" else c for c in RANK_COLUMNS]
        return pd.DataFrame(columns=cols)
    df["p_corrected"] = holm_within(df, keys)
    df["verdict"] = [
        verdict(is_baseline=b, same=s, diff=d, p_corrected=pc, p_tost=pt)
        for b, s, d, pc, pt in zip(
            df["is_baseline"], df["same"], df["diff_deg"], df["p_corrected"], df["p_tost"]
        )
    ]
    df["rank"] = 0
    for _, g in df.groupby(keys, sort=False):
        ranks = _shared_ranks(g[value].to_numpy(float))
        base_rank = ranks[g["is_baseline"].to_numpy(bool)]
        if base_rank.size:  # "same" shares the baseline's rank, whatever the rounding
            ranks[(g["verdict"] == "same").to_numpy(bool)] = base_rank[0]
        df.loc[g.index, "rank"] = ranks
    df = df.sort_values([*keys, "rank", "method"], kind="stable", ignore_index=True)
    cols = [value if c == "<value>" else c for c in RANK_COLUMNS]
    extra = [k for k in keys if k not in cols]
    return df[cols[:2] + extra + cols[2:]]


def _quaternion_gap_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """The rotation angle between unit quaternions, deg, precise near 0.

    ``‖q_a − s·q_b‖ = 2 sin(θ/4)`` with the sign ``s`` that makes ``q_a · s q_b ≥ 0``;
    ``arccos`` of the dot product would lose every angle below ~1e-6° to rounding.
    """
    s = np.where(np.sum(qa * qb, axis=1) < 0, -1.0, 1.0)
    chord = np.linalg.norm(qa - s[:, None] * qb, axis=1)
    return np.degrees(4.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0)))


def _trial_values(series: pd.DataFrame | None) -> dict[str, Any]:
    """One cell's per-trial errors over its scored frames, and its arrays for the pooled and
    ``same`` columns (the stored error series is NaN at the calibration frames)."""
    q: np.ndarray | None = None
    if series is None or "orientation_err_deg" not in series:
        o = p = np.array([])
    else:
        o = series["orientation_err_deg"].to_numpy(float)
        p = series["position_err_mm"].to_numpy(float)
        if set(BONE_Q) <= set(series):
            q = series[list(BONE_Q)].to_numpy(float)
    fo, fp = o[np.isfinite(o)], p[np.isfinite(p)]
    return {
        "orientation_mean_deg": float(fo.mean()) if fo.size else math.nan,
        "orientation_p95_deg": float(np.percentile(fo, 95)) if fo.size else math.nan,
        "orientation_max_deg": float(fo.max()) if fo.size else math.nan,
        "position_mean_mm": float(fp.mean()) if fp.size else math.nan,
        "n_scored_frames": int(fo.size),
        "_o": o,
        "_q": q,
    }


def _same(a: dict[str, Any], b: dict[str, Any] | None) -> bool:
    """True if cell ``a``'s bone poses equal baseline cell ``b``'s on every scored frame."""
    if b is None or a["_q"] is None or b["_q"] is None or a["_q"].shape != b["_q"].shape:
        return False
    scored = np.isfinite(a["_o"]) | np.isfinite(b["_o"])
    qa, qb = a["_q"][scored], b["_q"][scored]
    if not (np.isfinite(qa).all() and np.isfinite(qb).all()):
        return False
    return bool(np.all(_quaternion_gap_deg(qa, qb) <= SAME_TOLERANCE_DEG))


def _lab_of(row: pd.Series) -> str:
    """The trial's lab: its dataset's ``lab`` metadata (STA: the file's lab), else the dataset."""
    lab = row.get("diag.trial_lab")
    if isinstance(lab, str) and lab:
        return lab
    return str(row.get("dataset", ""))


def per_trial_table(ok: pd.DataFrame, store: CellStore, baseline: str = "svd") -> pd.DataFrame:
    """Return one row per ok bone-pose cell: its per-trial values over its scored frames.

    Parameters
    ----------
    ok : pandas.DataFrame
        Cells-table rows (``ok``, with a bone-pose truth) with a ``segment`` column.
    store : CellStore
        The store the cells' series are read from.
    baseline : str, default "svd"
        The baseline's estimator label, for ``same_as_baseline``.

    Returns
    -------
    pandas.DataFrame
        Columns segment, prefilter, [analysis,] method, estimator, trial (the unit
        ``trial_id/cluster``), lab, key, same_as_baseline, :data:`TRIAL_MEASURES`, and the
        per-frame arrays ``_o`` (orientation error, NaN where not scored).
    """
    values = {}
    for _, c in ok.iterrows():
        rec = store.read(str(c["key"]))
        values[c["key"]] = _trial_values(store.series(rec) if rec else None)
    keys = [k for k in ("prefilter", "analysis") if k in ok]
    is_base = ok["method"].map(lambda m: _estimator_of(str(m)) == baseline)
    base_key = {(*(r[k] for k in keys), r["unit"]): r["key"] for _, r in ok[is_base].iterrows()}
    rows = []
    for _, c in ok.iterrows():
        v = values[c["key"]]
        bkey = base_key.get((*(c[k] for k in keys), c["unit"]))
        rows.append(
            {
                "segment": c["segment"],
                **{k: c[k] for k in keys},
                "method": c["method"],
                "estimator": c["estimator"],
                "trial": c["unit"],
                "lab": _lab_of(c),
                "key": c["key"],
                "same_as_baseline": _same(v, values.get(bkey)) if bkey != c["key"] else True,
                "flagged_fraction": float(c["flagged_fraction"]),
                "jump_max_deg": float(c["jump_max_deg"]),
                **v,
            }
        )
    return pd.DataFrame(rows)


def _summaries(per_trial: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per group × method: the per-trial measures summarised over trials, and pooled figures."""
    rows = []
    for gkey, g in per_trial.groupby([*keys, "method"], sort=False):
        pooled = np.concatenate([o[np.isfinite(o)] for o in g["_o"]] or [np.array([])])
        rows.append(
            {
                **dict(zip([*keys, "method"], gkey, strict=True)),
                "estimator": g["estimator"].iloc[0],
                "orientation_p95_deg": float(g["orientation_p95_deg"].mean()),
                "orientation_max_deg": float(g["orientation_max_deg"].max()),
                "position_mean_mm": float(g["position_mean_mm"].mean()),
                "flagged_fraction": float(g["flagged_fraction"].mean()),
                "jump_max_deg": float(g["jump_max_deg"].max()),
                "n_scored_frames": int(g["n_scored_frames"].sum()),
                "pooled_frames": int(pooled.size),
                "pooled_orientation_mean_deg": float(pooled.mean()) if pooled.size else math.nan,
                "pooled_orientation_p95_deg": (
                    float(np.percentile(pooled, 95)) if pooled.size else math.nan
                ),
            }
        )
    return pd.DataFrame(rows)


def leaderboard_table(
    cells: pd.DataFrame,
    store: CellStore,
    baseline: str = "svd",
    *,
    margin: float = 0.5,
    tune: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """Rank every method per segment type on its per-trial bone-pose errors (see the module docs).

    Parameters
    ----------
    cells : pandas.DataFrame
        The cells table (:func:`~segpose.report.tables.cells_table`); only ``ok`` cells
        with a finite ``orientation_rms_deg`` (a bone-pose truth) count.
    store : CellStore
        The store the cells' error series are read from.
    baseline : str, default "svd"
        The estimator label every method is tested against, under the same prefilter.
    margin : float, default 0.5
        The equivalence margin, deg (``[report] leaderboard.margin_deg``).
    tune : dict, optional
        ``{estimator, param, values, by}``: adds leave-one-lab-out rows
        (:func:`segpose.report.leaderboard_tune.leave_one_lab_out`).

    Returns
    -------
    pandas.DataFrame
        One row per segment type, prefilter and method, columns :data:`LEADERBOARD_COLUMNS`,
        ranked by ``orientation_mean_deg`` within each segment type and prefilter; empty
        (with the columns) when no cell has a bone-pose truth.
    """
    ok = cells[(cells["status"] == "ok") & np.isfinite(cells["orientation_rms_deg"].astype(float))]
    if ok.empty:
        return pd.DataFrame(columns=list(LEADERBOARD_COLUMNS))
    ok = _common_units(ok.assign(segment=[segment_type(c) for c in ok["cluster"]]))
    per_trial = per_trial_table(ok, store, baseline)
    if tune:
        from .leaderboard_tune import leave_one_lab_out

        per_trial = pd.concat(
            [per_trial, leave_one_lab_out(per_trial, ok, tune, "orientation_mean_deg")],
            ignore_index=True,
        )
    board = rank_against_baseline(
        per_trial, "orientation_mean_deg", baseline=baseline, margin=margin
    )
    keys = _group_keys(per_trial)
    board = board.merge(_summaries(per_trial, keys), on=[*keys, "method"], how="left")
    if "tune_choice" in per_trial:  # the leave-one-lab-out rows say which value each lab got
        chosen = per_trial.dropna(subset=["tune_choice"]).groupby([*keys, "method"])
        board = board.merge(chosen["tune_choice"].first().reset_index(), how="left")
        tuned = board["tune_choice"].notna()
        board.loc[tuned, "note"] = board.loc[tuned, "tune_choice"] + (
            "; " + board.loc[tuned, "note"]
        ).where(board.loc[tuned, "note"] != "", "")
    extra = [k for k in keys if k not in LEADERBOARD_COLUMNS]
    cols = list(LEADERBOARD_COLUMNS)
    return board[cols[:2] + extra + cols[2:]]


def _common_units(ok: pd.DataFrame) -> pd.DataFrame:
    """Keep, per segment type and prefilter, the trials every estimator has an ok cell on.

    Methods are ranked against each other only on the same trials: a method that failed
    a trial (a prefilter's automatic setting refusing a short trial, say) must not be
    ranked on an easier set than the others.
    """
    keep = []
    for _, g in ok.groupby(_group_keys(ok)):
        per_method = [set(m["unit"]) for _, m in g.groupby("method")]
        common = set.intersection(*per_method) if per_method else set()
        keep.append(g[g["unit"].isin(common)])
    return pd.concat(keep) if keep else ok.iloc[:0]


def leaderboard_caption(baseline: str, margin: float) -> str:
    """Return the caption of ``tables/leaderboard``: what each column is, and the Holm family.

    Parameters
    ----------
    baseline : str
        The baseline's estimator label.
    margin : float
        The equivalence margin, deg.

    Returns
    -------
    str
        The caption.
    """
    return (
        "Bone-pose errors against the pins / fluoroscopy, per trial (calibration frames not "
        "scored), summarised over the trials of each segment type; rank within each segment "
        "type and prefilter by orientation_mean_deg (the mean over trials of each trial's mean "
        f"orientation error; rows within {RANK_TIE_DEG}° share a rank). diff_deg: the mean "
        f"per-trial difference with {baseline} under the same prefilter, with its 95 % CI; p: "
        "paired t test on the trial means, or a mixed model with a lab random intercept "
        "(t on n_labs − 1 d.o.f.) with 3 labs or more (column test); p_corrected: Holm over "
        f"the comparisons with {baseline} within each segment type × prefilter (the family); "
        f"p_tost: equivalence within ±{margin:g}°. verdict: same (poses equal to the "
        f"baseline's within {SAME_TOLERANCE_DEG:g}° on every scored frame), better/worse "
        "(p_corrected < 0.05), else equivalent (p_tost < 0.05), else undetermined. pooled_*: "
        "over every scored frame of the type (descriptive only: one long trial can dominate)."
    )


#: The columns of the report's leaderboard table (Markdown, LaTeX; the CSV has every column).
REPORT_COLUMNS = (
    "segment",
    "prefilter",
    "method",
    "rank",
    "n_trials",
    "n_labs",
    "orientation_mean_deg",
    "orientation_p95_deg",
    "diff_deg",
    "ci_low_deg",
    "ci_high_deg",
    "p",
    "p_corrected",
    "p_tost",
    "verdict",
    "test",
    "note",
)


def draw_leaderboard(board: pd.DataFrame, segment: str, path: Path) -> str:
    """Draw one segment type's leaderboard: mean, p95 and max orientation error per method.

    Parameters
    ----------
    board : pandas.DataFrame
        The rows of :func:`leaderboard_table` for one segment type.
    segment : str
        The segment type (the title).
    path : Path
        Where to save the figure (PNG at 300 dpi, and a PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    import matplotlib.pyplot as plt

    from .figures import save  # the figures' style (Agg, fonts) and how every figure is saved

    g = board.sort_values("orientation_mean_deg", ascending=False, kind="stable")
    y = np.arange(len(g))
    fig, ax = plt.subplots(figsize=(6.5, 0.8 + 0.32 * len(g)))
    left = max(float(np.nanmin(g["orientation_mean_deg"])) / 1.5, 1e-3)
    ax.barh(
        y,
        g["orientation_p95_deg"] - left,
        left=left,
        color="#56B4E9",
        label="95th percentile (mean over trials)",
    )
    ax.plot(g["orientation_mean_deg"], y, "o", color="#000000", ms=4, label="mean over trials")
    ax.plot(
        g["orientation_max_deg"], y, "|", color="#D55E00", ms=10, mew=2, label="maximum (any trial)"
    )
    for yi, word in zip(y, g["verdict"]):
        if word in ("better", "worse", "same", "equivalent"):
            ax.annotate(
                word,
                (0, yi),
                xytext=(3, 0),
                textcoords="offset points",
                va="center",
                fontsize=6,
                color="white",
            )
    ax.set_yticks(y, g["method"], fontsize=7)
    ax.set_xlabel("bone orientation error (deg, log scale)")
    ax.set_title(f"{segment}: {int(g['n_trials'].max())} trial(s)", fontsize=9)
    values = g[["orientation_mean_deg", "orientation_p95_deg", "orientation_max_deg"]]
    finite = values.to_numpy(float)
    finite = finite[np.isfinite(finite) & (finite > 0)]
    if finite.size:
        ax.set_xscale("log")
        ax.set_xlim(finite.min() / 1.5, finite.max() * 1.5)
        from matplotlib.ticker import FuncFormatter, LogLocator

        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
    ax.legend(
        fontsize=7,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12 - 0.6 / (1 + len(g))),
        ncol=3,
        frameon=False,
    )
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    save(fig, path)
    return (
        f"{segment}: orientation error of the estimated bone against the truth, per trial over "
        "its scored frames (bar: mean over trials of each trial's 95th percentile, dot: mean "
        "over trials of each trial's mean, tick: the largest frame error; log axis); labels: "
        "the verdict against the baseline (table leaderboard)."
    )

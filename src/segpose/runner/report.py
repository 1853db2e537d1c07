"""``report.md`` with its ``tables/`` (Markdown, LaTeX, CSV) and ``figures/`` (PNG).

Everything is rebuilt from the output directory's tables, plan and stored
series: ``segpose report DIR`` never recomputes a cell.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .signals import signal_figures
from .store import CellStore
from .tables import build_tables, load_plan

#: Measures summarised per method in the methods table (those with any finite value).
SUMMARY_MEASURES = (
    "rms_deg",
    "max_err_deg",
    "lag_ms",
    "e_pct_max_mean",
    "e_pct_min_mean",
    "s_max_hz",
    "s_min_hz",
    "smoothness_deg",
    "orientation_rms_deg",
    "position_rms_mm",
)
MAX_ROWS_MD = 40


def _fmt(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        if not math.isfinite(float(v)):
            return "–"
        a = abs(float(v))
        return f"{v:.3g}" if a and (a < 1e-3 or a >= 1e5) else f"{v:.4g}"
    return str(v)


def to_markdown(df: pd.DataFrame) -> str:
    """Format ``df`` as a GitHub Markdown table (no index).

    Parameters
    ----------
    df : pandas.DataFrame
        The table; floats are shown with 4 significant digits (3 in exponent form
        below 1e-3 or from 1e5), NaN and inf as "–", booleans as yes/no.

    Returns
    -------
    str
        The Markdown lines (header, separator, one line per row; ``|`` in cells
        escaped), ending with a newline.
    """
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v).replace("|", "\\|") for v in row) + " |")
    return "\n".join(lines) + "\n"


def _tex(s: str) -> str:
    for a, b in (
        ("\\", r"\textbackslash{}"),
        ("&", r"\&"),
        ("%", r"\%"),
        ("$", r"\$"),
        ("#", r"\#"),
        ("_", r"\_"),
        ("{", r"\{"),
        ("}", r"\}"),
        ("~", r"\~{}"),
        ("^", r"\^{}"),
    ):
        s = s.replace(a, b)
    return s


def to_latex(df: pd.DataFrame, caption: str = "") -> str:
    """Format ``df`` as a LaTeX ``table`` (booktabs), text escaped.

    Parameters
    ----------
    df : pandas.DataFrame
        The table (values formatted as in :func:`to_markdown`, no index).
    caption : str, default ""
        The table's caption; none if empty.

    Returns
    -------
    str
        A ``table`` environment with a left-aligned ``tabular`` (``\\toprule``,
        ``\\midrule``, ``\\bottomrule``: needs the booktabs package), ending with a
        newline.
    """
    spec = "l" * len(df.columns)
    lines = [
        r"\begin{table}[ht]",
        r"\centering",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        " & ".join(_tex(str(c)) for c in df.columns) + r" \\",
        r"\midrule",
    ]
    for row in df.itertuples(index=False):
        lines.append(" & ".join(_tex(_fmt(v)) for v in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if caption:
        lines.append(rf"\caption{{{_tex(caption)}}}")
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def write_tables(df: pd.DataFrame, folder: Path, name: str, caption: str) -> None:
    """Write ``name.md``, ``name.tex`` and ``name.csv`` in ``folder``.

    Parameters
    ----------
    df : pandas.DataFrame
        The table.
    folder : Path
        The folder to write into (must exist).
    name : str
        The files' stem.
    caption : str
        The caption, above the Markdown table and in the LaTeX ``\\caption``.
    """
    (folder / f"{name}.md").write_text(f"{caption}\n\n" + to_markdown(df), encoding="utf-8")
    (folder / f"{name}.tex").write_text(to_latex(df, caption), encoding="utf-8")
    df.to_csv(folder / f"{name}.csv", index=False)


def methods_table(cells: pd.DataFrame) -> pd.DataFrame:
    """Compute the mean (and SD over trials) of each measure per dataset pool, cluster and method.

    Parameters
    ----------
    cells : pandas.DataFrame
        The cells table; only ``ok`` rows count.

    Returns
    -------
    pandas.DataFrame
        One row per pool (dataset without its seed, × cluster) and method: columns
        ``trial/cluster`` (the pool, or the trial's own name when the pool has one
        trial), ``method``, ``cells``, then each of :data:`SUMMARY_MEASURES` with a
        finite value (its mean) and, for groups of more than one cell, ``<measure>_sd``
        (SD, ddof 1).
    """
    ok = cells[cells["status"] == "ok"]
    measures = [m for m in SUMMARY_MEASURES if np.isfinite(ok[m].astype(float)).any()]
    rows = []
    trials_per_pool = {str(k): int(v) for k, v in ok.groupby("pool")["trial_id"].nunique().items()}
    for (pool, method), g in ok.groupby(["pool", "method"], sort=False):
        # a pool of one trial is named by that trial's own (shorter) name
        name = (
            pool
            if trials_per_pool[str(pool)] > 1
            else f"{g['trial'].iloc[0]}/{g['cluster'].iloc[0]}"
        )
        row: dict[str, Any] = {"trial/cluster": name, "method": method, "cells": len(g)}
        for m in measures:
            v = g[m].astype(float)
            row[m] = float(v.mean())
            if len(g) > 1:
                row[f"{m}_sd"] = float(v.std(ddof=1))
        rows.append(row)
    return pd.DataFrame(rows)


def _methods_display(table: pd.DataFrame) -> pd.DataFrame:
    out = table[[c for c in table.columns if not c.endswith("_sd")]].copy()
    for c in list(out.columns):
        if f"{c}_sd" in table.columns:
            out[c] = [f"{_fmt(m)} ± {_fmt(s)}" for m, s in zip(table[c], table[f"{c}_sd"])]
    return out


def _comparisons_display(cmp: pd.DataFrame) -> pd.DataFrame:
    """Pooled and across-unit rows when there are any (else the per-trial rows)."""
    summary = cmp[cmp["level"] != "trial"]
    show = summary if len(summary) else cmp
    cols = [
        "test",
        "measure",
        "level",
        "dataset",
        "trial",
        "cluster",
        "method_a",
        "method_b",
        "statistic",
        "df1",
        "df2",
        "p",
        "p_corrected",
        "critical",
        "significant",
        "effect",
        "n",
    ]
    return show[cols]


def _comparisons_caption(cmp: pd.DataFrame, correction: str) -> str:
    levels = {
        "trial": "per trial",
        "pooled": "pooled over repeated trials",
        "units": "across units (trial × cluster)",
    }
    shown = [lv for lv in ("pooled", "units") if (cmp["level"] == lv).any()] or ["trial"]
    parts = [f"Table 2. Comparisons {' and '.join(levels[lv] for lv in shown)}"]
    if shown != ["trial"] and (cmp["level"] == "trial").any():
        parts.append("(the per-trial rows are in tables/comparisons_all.csv)")
    text = " ".join(parts) + f"; p corrected with {correction} over all {len(cmp)} tests."
    tests = set(cmp["test"])
    if "f_dispersion" in tests:
        text += " F = s_a²/s_b² of eq. 10's dispersions (critical value and df as in the paper)."
    if tests & {"paired_t", "wilcoxon"}:
        text += (
            " Paired t and Wilcoxon tests on eq. 9's E% at the same true apexes, or on one "
            "value per unit (level units)."
        )
    return text


def _reported(
    rep: Sequence[dict[str, Any]], cells: pd.DataFrame, cmp: pd.DataFrame, apexes: pd.DataFrame
) -> pd.DataFrame:
    """The paper's reported figures next to ours (``[[report.reported]]`` entries)."""
    rows = []
    for r in rep:
        ours = math.nan
        if "test" in r:
            m = cmp[
                (cmp["test"] == r["test"])
                & (cmp["measure"] == r.get("measure", cmp["measure"]))
                & (cmp["method_a"] == r.get("method_a"))
                & (cmp["method_b"] == r.get("method_b"))
                & (cmp["cluster"] == r.get("cluster", cmp["cluster"]))
            ]
            level = r.get("level", "pooled" if (m["level"] == "pooled").any() else "trial")
            m = m[m["level"] == level]
            field = r.get("field", "statistic")
            if len(m):
                ours = float(m[field].astype(float).mean())
        elif r.get("measure") == "e_pct_abs_max":
            sel = (cells["method"] == r.get("method")) & (cells["status"] == "ok")
            if "cluster" in r:
                sel &= cells["cluster"] == r["cluster"]
            names = cells.loc[sel, "cell"]
            e = apexes.loc[apexes["cell"].isin(names), "e_pct"].abs()
            ours = float(e.max()) if len(e) else math.nan
        elif "measure" in r and r["measure"] in cells:
            v = cells.loc[
                (cells["method"] == r.get("method")) & (cells["status"] == "ok"), r["measure"]
            ]
            ours = float(v.astype(float).mean()) if len(v) else math.nan
        rows.append(
            {
                "what": r.get("what", ""),
                "paper": r.get("value", math.nan),
                "segpose": ours,
                "note": r.get("note", ""),
            }
        )
    return pd.DataFrame(rows)


def _units_for_figures(cells: pd.DataFrame, report_cfg: dict[str, Any]) -> list[str]:
    ok = cells[cells["status"] == "ok"]
    if ok.empty:
        return []
    trial = report_cfg.get("trial") or ok["trial_id"].iloc[0]
    units = list(dict.fromkeys(ok.loc[ok["trial_id"] == trial, "unit"]))
    wanted = report_cfg.get("clusters")
    if wanted:
        units = [u for u in units if u.rsplit("/", 1)[1] in wanted]
    return units


def _joint_figures(
    joints: pd.DataFrame,
    cells: pd.DataFrame,
    store: CellStore,
    figs: Path,
    captions: dict[str, str],
    cfg: dict[str, Any],
) -> list[str]:
    """Joint-angle figures of one trial (``[report] trial`` or the first with joints)."""
    from . import figures as F
    from .joints import joint_series

    trial = cfg.get("trial") if cfg.get("trial") in set(joints["trial_id"]) else None
    trial = trial or joints["trial_id"].iloc[0]
    md: list[str] = []
    for name, g in joints[joints["trial_id"] == trial].groupby("joint", sort=False):
        angles: dict[str, tuple[Any, Any]] = {}
        time_s = None
        for _, r in g.iterrows():
            keys = cells.set_index("cell")["key"]
            sp = store.series(store.read(keys[r["cell_proximal"]]) or {})
            sd = store.series(store.read(keys[r["cell_distal"]]) or {})
            if sp is None or sd is None:
                continue
            angles[r["method"]] = joint_series(sp, sd, r["sequence"])
            time_s = sp["time_s"].to_numpy(float)
        if not angles or time_s is None:
            continue
        slug = "".join(ch if ch.isalnum() else "_" for ch in f"{name}_{g['trial'].iloc[0]}")[:80]
        fname = f"joint__{slug}.png"
        title = f"{name} of {g['trial'].iloc[0]}"
        captions[fname] = F.joint_angles(
            time_s, angles, str(g["sequence"].iloc[0]), title, figs / fname
        )
        md += [f"![{name}](figures/{fname})", "", f"*{captions[fname]}*", ""]
    return md


def build_report(out: str | Path) -> Path:
    """Write ``report.md``, ``tables/`` and ``figures/`` of output directory ``out``.

    Parameters
    ----------
    out : str or Path
        An output directory of ``segpose run`` (its plan, store and tables; the tables
        are rebuilt first if ``cells.parquet`` is missing).

    Returns
    -------
    Path
        The report written, ``<out>/report.md``.

    Raises
    ------
    MissingResultsError
        If the directory holds no plan.
    """
    from . import figures as F

    out = Path(out)
    plan = load_plan(out)
    if not (out / "cells.parquet").exists():
        build_tables(out)
    cells = pd.read_parquet(out / "cells.parquet")
    apexes = pd.read_parquet(out / "apexes.parquet")
    cmp = pd.read_parquet(out / "comparisons.parquet")
    tables, figs = out / "tables", out / "figures"
    tables.mkdir(exist_ok=True)
    figs.mkdir(exist_ok=True)
    store = CellStore(out)
    cfg: dict[str, Any] = plan.get("report", {}) or {}
    n_ok = int((cells["status"] == "ok").sum())
    md = [f"# {plan['experiment']}: segpose report", ""]
    if plan.get("description"):
        md += [str(plan["description"]), ""]
    md += [
        f"{len(cells)} cells ({n_ok} ok, {len(cells) - n_ok} not ok) = trials × clusters × "
        f"{len(plan['prefilters'])} prefilters × {len(plan['estimators'])} estimators "
        f"({len(plan['methods'])} methods, prefilter/estimator); experiment seed {plan['seed']}. "
        "Full tables: cells.csv, apexes.csv, comparisons.csv; versions, seeds and timings: "
        "manifest.json; column definitions: docs/runner.md.",
        "",
        "Angles are in degrees, frequencies in Hz. Where the truth is an angle, the estimate is "
        "the true angle at the reference frame plus the estimated rotation about the truth's "
        "axis since that frame (the paper measures from the rest position). E% is eq. 9 at each "
        "true apex; s_max_hz / s_min_hz the eq. 10 dispersion of the eq. 8 instantaneous "
        "frequencies of maxima / minima; orientation and position errors compare the estimated "
        "bone pose with the true one.",
        "",
    ]
    mt = methods_table(cells)
    if not mt.empty:
        cap = "Table 1. Mean of each measure per trial (or pool of repeated trials) × cluster and method (± SD over trials)."
        write_tables(_methods_display(mt), tables, "methods", cap)
        mt.to_csv(tables / "methods_raw.csv", index=False)
        md += [
            "## Measures per method",
            "",
            cap,
            "",
            to_markdown(_methods_display(mt).head(MAX_ROWS_MD)),
            "",
        ]
    if not cmp.empty:
        shown = _comparisons_display(cmp)
        cap = _comparisons_caption(cmp, plan["compare"]["correction"])
        cmp.to_csv(tables / "comparisons_all.csv", index=False)
        write_tables(shown, tables, "comparisons", cap)
        md += ["## Comparisons", "", cap, "", to_markdown(shown.head(MAX_ROWS_MD)), ""]
        if len(shown) > MAX_ROWS_MD:
            md += [f"({len(shown) - MAX_ROWS_MD} more rows in tables/comparisons.csv)", ""]
    if cfg.get("reported"):
        rep = _reported(cfg["reported"], cells, cmp, apexes)
        cap = "Table 3. The paper's reported figures next to this experiment's."
        write_tables(rep, tables, "reported", cap)
        md += ["## Against the paper", "", cap, "", to_markdown(rep), ""]
    joints = pd.read_parquet(out / "joints.parquet") if (out / "joints.parquet").exists() else None
    if joints is not None and len(joints):
        rms = [c for c in joints.columns if c.startswith("rms_")]
        jt = joints.groupby(["joint", "method"], sort=False)[rms].mean().reset_index()
        jt.insert(2, "trials", joints.groupby(["joint", "method"], sort=False).size().to_numpy())
        cap = (
            "Table 4. Joint-angle error: RMS over frames of each Cardan angle of the estimated "
            "joint rotation against the true one (deg), mean over trials."
        )
        write_tables(jt, tables, "joints", cap)
        md += ["## Joint angles", "", cap, "", to_markdown(jt.head(MAX_ROWS_MD)), ""]
    failed = cells[cells["status"] != "ok"][["cell", "status", "error"]]
    if len(failed):
        write_tables(failed, tables, "failed", "Cells that did not complete.")
        md += ["## Failed cells", "", to_markdown(failed.head(MAX_ROWS_MD)), ""]
    captions: dict[str, str] = {}
    md += ["## Figures", ""]
    md += signal_figures(plan, out, cells, figs, captions)
    for unit in _units_for_figures(cells, cfg):
        rows = cells[(cells["unit"] == unit) & (cells["status"] == "ok")]
        series: dict[str, pd.DataFrame] = {}
        apx: dict[str, pd.DataFrame] = {}
        for _, r in rows.iterrows():
            rec = store.read(r["key"])
            s = store.series(rec) if rec else None
            if s is not None:
                series[r["method"]] = s
            a = apexes[apexes["cell"] == r["cell"]]
            if len(a):
                apx[r["method"]] = a
        slug = "".join(ch if ch.isalnum() else "_" for ch in unit)[:80].strip("_")
        draw: list[tuple[str, Callable[[Path], str]]] = []
        if any("est_deg" in s for s in series.values()):
            draw.append(("angles", partial(F.angles, series, unit)))
            draw.append(("closeup", partial(F.closeup, series, apx, unit)))
        if apx:
            draw += [
                ("amplitudes", partial(F.amplitudes, apx, unit)),
                ("e_percent", partial(F.e_percent, apx, unit)),
                ("frequencies", partial(F.frequencies, apx, unit)),
                ("backbone", partial(F.backbones, apx, unit)),
            ]
        if any("orientation_err_deg" in s for s in series.values()):
            draw.append(("pose_errors", partial(F.pose_errors, series, unit)))
        md += [f"### {unit}", ""]
        for kind, fn in draw:
            name = f"{kind}__{slug}.png"
            try:
                caption = fn(figs / name)
            except Exception as exc:  # one unplottable figure must not cost the whole report
                import matplotlib.pyplot as plt

                plt.close("all")
                md += [f"(figure {kind} could not be drawn: {type(exc).__name__}: {exc})", ""]
                continue
            captions[name] = caption
            md += [f"![{kind}](figures/{name})", "", f"*{caption}*", ""]
    if joints is not None and len(joints):
        md += _joint_figures(joints, cells, store, figs, captions, cfg)
    if cells["unit"].nunique() > 1 and n_ok:
        for measure in ("rms_deg", "orientation_rms_deg"):
            if np.isfinite(cells[measure].astype(float)).any():
                name = f"by_method__{measure}.png"
                captions[name] = F.measure_by_method(cells, measure, figs / name)
                md += [f"![{measure}](figures/{name})", "", f"*{captions[name]}*", ""]
    (figs / "captions.json").write_text(json.dumps(captions, indent=1), encoding="utf-8")
    path = out / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    return path

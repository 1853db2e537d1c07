"""``report.md`` with its ``tables/`` (Markdown, LaTeX, CSV) and ``figures/`` (PNG), and ``report.html``.

Everything is rebuilt from the output directory's tables, plan and stored
series: ``segpose report DIR`` never recomputes a cell.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd

from ..store import CellStore, load_plan, write_manifest
from .axes_figures import axes_figures, axes_section
from .figure_sets import (
    _draw,
    comparison_figures,
    drawing_in_parallel,
    figure_comparisons,
    later,
    overview_figures,
    slug,
    start_drawing_processes,
    unit_data,
)
from .formatting import to_markdown, write_tables, write_tex_document
from .html import trial_series, write_html
from .labels import method_labels
from .readings import conditions_section
from .signals import signal_figures
from .spm import spm_section
from .styles import method_styles
from .summaries import (
    MAX_ROWS_MD,
    TABLE_KEYS,
    comparisons_caption,
    comparisons_display,
    methods_display,
    methods_table,
    reported_table,
    select_columns,
)
from .tables import build_tables


def _joint_figures(
    joints: pd.DataFrame,
    cells: pd.DataFrame,
    store: CellStore,
    figs: Path,
    captions: dict[str, str],
    cfg: dict[str, Any],
    labels: dict[str, str],
    compared: list[list[str]],
) -> list[str]:
    """Joint-angle figures of one trial (``[report] trial`` or the first with joints)."""
    from .joints import joint_series

    trial = cfg.get("trial") if cfg.get("trial") in set(joints["trial_id"]) else None
    trial = trial or joints["trial_id"].iloc[0]
    keys = cells.set_index("cell")["key"]
    md: list[str] = []
    for name, g in joints[joints["trial_id"] == trial].groupby("joint", sort=False):
        angles: dict[str, tuple[Any, Any]] = {}
        time_s = None
        for _, r in g.iterrows():
            sp = store.series(store.read(keys[r["cell_proximal"]]) or {})
            sd = store.series(store.read(keys[r["cell_distal"]]) or {})
            if sp is None or sd is None:
                continue
            angles[r["method"]] = joint_series(sp, sd, r["sequence"])
            time_s = sp["time_s"].to_numpy(float)
        if not angles or time_s is None:
            continue
        fname = f"joint__{slug(str(name) + '_' + str(g['trial'].iloc[0]))}.png"
        title = f"{name} of {g['trial'].iloc[0]}"
        # the methods of the figure comparisons, when the joint has them (else every method)
        chosen = [m for m in dict.fromkeys(m for c in compared for m in c) if m in angles]
        styles = method_styles(chosen or list(angles), labels)
        sequence = str(g["sequence"].iloc[0])
        draw = later("figures.joint_angles", time_s, angles, sequence, title, styles=styles)
        _draw(md, captions, figs, fname, draw)
    return md


def _ticker(progress: Callable[[str, int, int], None] | None, total: int) -> Callable[[str], None]:
    """``tick(step)``: report ``step`` done to ``progress`` (the steps counted); 0 done at once."""
    done = iter(range(total + 1))
    if progress is not None:
        progress("", next(done), total)
    return lambda step: None if progress is None else progress(step, next(done), total)


def build_report(out: str | Path, progress: Callable[[str, int, int], None] | None = None) -> Path:
    """Write ``report.md``, ``tables/`` and ``figures/`` of output directory ``out``.

    Parameters
    ----------
    out : str or Path
        An output directory of ``segpose run`` (its plan, store and tables; the tables
        are rebuilt first if ``cells.parquet`` is missing).
    progress : callable, optional
        Called as ``progress(step, done, total)`` with ``done = 0`` first, then after each
        step (the truth-signal figures, each unit's figures and the joint figures asked
        for, the tables, the figures drawn, the page) with the step's name and the steps
        done.

    Returns
    -------
    Path
        The report written, ``<out>/report.md``.

    Raises
    ------
    MissingResultsError
        If the directory holds no plan.
    """
    t0 = time.perf_counter()
    start_drawing_processes()  # matplotlib is imported there while the tables are written
    out = Path(out)
    plan = load_plan(out)
    if not (out / "cells.parquet").exists():
        build_tables(out)
    cells = pd.read_parquet(out / "cells.parquet")
    apexes = pd.read_parquet(out / "apexes.parquet")
    cmp = pd.read_parquet(out / "comparisons.parquet")
    joints = pd.read_parquet(out / "joints.parquet") if (out / "joints.parquet").exists() else None
    tables, figs = out / "tables", out / "figures"
    tables.mkdir(exist_ok=True)
    figs.mkdir(exist_ok=True)
    labels = method_labels(plan)
    comparisons = figure_comparisons(plan, cells)
    tick = _ticker(progress, len(comparisons) + 5)
    md = _introduction(plan, cells)
    captions: dict[str, str] = {}
    # The figures are asked for first and drawn on worker processes while this process
    # writes the tables and reads the page's series (on a thread: the series need no
    # figure); the block ends when the last figure is drawn, and every figure's placeholder
    # in the Markdown (the figures section's and the tables sections') is then replaced.
    with ThreadPoolExecutor(1) as background, drawing_in_parallel(md, captions, figs):
        series = background.submit(trial_series, cells, apexes, joints, CellStore(out))
        figure_md = _figures_section(
            plan, out, cells, apexes, joints, labels, comparisons, captions, tick
        )
        md += _tables_sections(plan, out, cells, apexes, cmp, joints, labels, captions)
        md += figure_md
        tick("tables")
    tick("figures drawn")
    (figs / "captions.json").write_text(json.dumps(captions, indent=1), encoding="utf-8")
    path = out / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    write_html(out, series.result())
    tick("report page")
    _record_seconds(out, time.perf_counter() - t0)
    return path


def _tables_sections(
    plan: dict[str, Any],
    out: Path,
    cells: pd.DataFrame,
    apexes: pd.DataFrame,
    cmp: pd.DataFrame,
    joints: pd.DataFrame | None,
    labels: dict[str, str],
    captions: dict[str, str],
) -> list[str]:
    """The report's tables, each with its section (and the figures of the leaderboard and
    SPM sections), and the LaTeX document of the paper tables."""
    tables, figs = out / "tables", out / "figures"
    written: list[str] = []
    md = _methods_section(cells, plan, labels, tables, written)
    md += _comparisons_section(cmp, plan, labels, tables, written)
    if (plan.get("report") or {}).get("reported"):
        md += _reported_section(plan, cells, cmp, apexes, tables, written)
    if joints is not None and len(joints):
        md += _joints_section(joints, labels, tables, written)
    md += _readings_section(out, tables, written)
    md += conditions_section(out, tables, written)  # the companion conditions run (readings.py)
    md += _leaderboard_section(out, tables, figs, written, captions)
    md += axes_section(out, tables, written)
    md += spm_section(out, plan, cells, tables, figs, written, captions)  # report/spm.py
    md += _failed_section(cells, tables)
    write_tex_document(tables, written)
    return md


def _record_seconds(out: Path, seconds: float) -> None:
    """Add the report's own time to ``manifest.json``'s timings (``report_seconds``), beside
    the cells' ``wall_seconds``: the report/cells ratio of benchmarks/bench_report.py."""
    manifest_file = out / "manifest.json"
    if not manifest_file.is_file():
        return
    manifest = json.loads(manifest_file.read_text(encoding="utf-8"))
    manifest.setdefault("timings", {})["report_seconds"] = seconds
    write_manifest(out, manifest)


def _figures_section(
    plan: dict[str, Any],
    out: Path,
    cells: pd.DataFrame,
    apexes: pd.DataFrame,
    joints: pd.DataFrame | None,
    labels: dict[str, str],
    comparisons: list[dict[str, Any]],
    captions: dict[str, str],
    tick: Callable[[str], None],
) -> list[str]:
    """Ask for the figures: truth signals, each figure comparison, joints, the all-methods
    overviews (inside :func:`drawing_in_parallel`: their Markdown is placeholders)."""
    figs, store = out / "figures", CellStore(out)
    md = ["## Figures", ""]
    data: dict[str, Any] = {}

    def read(unit: str) -> Any:  # a unit's series, apexes and ok cells, read once
        if unit not in data:
            data[unit] = unit_data(unit, cells, apexes, store)
        return data[unit]

    units = list(dict.fromkeys(c["unit"] for c in comparisons))
    tags: dict[str, int] = {}
    # the largest first (the all-methods figures, shown last): the workers end together
    overview = overview_figures(units, cells, lambda u: read(u)[0], plan, figs, captions)
    md += signal_figures(plan, out, cells, figs, captions)
    tick("truth-signal figures")
    for comparison in comparisons:
        unit = comparison["unit"]
        tags[unit] = tags.get(unit, 0) + 1
        tag = slug(unit) + (f"__{tags[unit]}" if tags[unit] > 1 else "")
        md += comparison_figures(comparison, read(unit), plan, figs, captions, tag)
        tick(f"figures of {unit}")
    if joints is not None and len(joints):
        compared = [c["methods"] for c in comparisons]
        cfg = plan.get("report") or {}
        md += _joint_figures(joints, cells, store, figs, captions, cfg, labels, compared)
    md += axes_figures(out, figs, captions)
    tick("joint figures")
    if overview:
        md += ["### All methods", "", *overview]
    return md


def _introduction(plan: dict[str, Any], cells: pd.DataFrame) -> list[str]:
    """The report's title, what the matrix is, and how the measures read."""
    n_ok = int((cells["status"] == "ok").sum())
    md = [f"# {plan['experiment']}: segpose report", ""]
    if plan.get("description"):
        md += [str(plan["description"]), ""]
    return [
        *md,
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


def _methods_section(
    cells: pd.DataFrame,
    plan: dict[str, Any],
    labels: dict[str, str],
    tables: Path,
    written: list[str],
) -> list[str]:
    """Table 1: the mean (± SD) of each measure per pool × cluster and method."""
    mt = methods_table(cells)
    if mt.empty:
        return []
    cap = "Mean of each measure per trial (or pool of repeated trials) × cluster and method (± SD over trials)."
    shown = select_columns(methods_display(mt, labels), "methods", plan)
    write_tables(shown, tables, "methods", cap, number=1, keys=TABLE_KEYS["methods"])
    written.append("methods")
    mt.to_csv(tables / "methods_raw.csv", index=False)
    return [
        "## Measures per method",
        "",
        f"Table 1. {cap}",
        "",
        to_markdown(shown.head(MAX_ROWS_MD)),
        "",
    ]


def _comparisons_section(
    cmp: pd.DataFrame,
    plan: dict[str, Any],
    labels: dict[str, str],
    tables: Path,
    written: list[str],
) -> list[str]:
    """Table 2: the statistical comparisons (pooled and across-unit rows when there are any)."""
    if cmp.empty:
        return []
    correction = plan["compare"]["correction"]
    shown = comparisons_display(cmp, correction, plan, labels)
    cap = comparisons_caption(cmp, correction)
    cmp.to_csv(tables / "comparisons_all.csv", index=False)
    write_tables(shown, tables, "comparisons", cap, number=2, keys=TABLE_KEYS["comparisons"])
    written.append("comparisons")
    md = ["## Comparisons", "", f"Table 2. {cap}", "", to_markdown(shown.head(MAX_ROWS_MD)), ""]
    if len(shown) > MAX_ROWS_MD:
        md += [f"({len(shown) - MAX_ROWS_MD} more rows in tables/comparisons.csv)", ""]
    return md


def _reported_section(
    plan: dict[str, Any],
    cells: pd.DataFrame,
    cmp: pd.DataFrame,
    apexes: pd.DataFrame,
    tables: Path,
    written: list[str],
) -> list[str]:
    """Table 3: the paper's reported figures next to this experiment's."""
    rep = select_columns(
        reported_table(plan["report"]["reported"], cells, cmp, apexes), "reported", plan
    )
    cap = "The paper's reported figures next to this experiment's."
    write_tables(rep, tables, "reported", cap, number=3, keys=TABLE_KEYS["reported"])
    written.append("reported")
    return ["## Against the paper", "", f"Table 3. {cap}", "", to_markdown(rep), ""]


def _joints_section(
    joints: pd.DataFrame, labels: dict[str, str], tables: Path, written: list[str]
) -> list[str]:
    """Table 4: the joint-angle errors, mean over trials."""
    rms = [c for c in joints.columns if c.startswith("rms_")]
    jt = joints.groupby(["joint", "method"], sort=False)[rms].mean().reset_index()
    jt.insert(2, "trials", joints.groupby(["joint", "method"], sort=False).size().to_numpy())
    jt["method"] = jt["method"].map(lambda m: labels.get(m, m))
    cap = (
        "Joint-angle error: RMS over frames of each Cardan angle of the estimated "
        "joint rotation against the true one (deg), mean over trials."
    )
    write_tables(jt, tables, "joints", cap, number=4, keys=("joint", "method"))
    written.append("joints")
    return ["## Joint angles", "", f"Table 4. {cap}", "", to_markdown(jt.head(MAX_ROWS_MD)), ""]


def _readings_section(out: Path, tables: Path, written: list[str]) -> list[str]:
    """Which reading of the paper reproduces which finding (``[[report.readings]]``)."""
    from .readings import readings_summary

    if not (out / "readings.parquet").exists():
        return []
    full = pd.read_parquet(out / "readings.parquet")
    summary = readings_summary(full)
    cap = (
        "The paper's findings under each reading: the readings (analysis · prefilter "
        "variant) that reproduce each one, or the closest value and why none does. Every "
        "value: tables/readings_all.csv."
    )
    full.to_csv(tables / "readings_all.csv", index=False)
    write_tables(summary, tables, "readings", cap, keys=("finding",))
    written.append("readings")
    return ["## Readings of the paper", "", cap, "", to_markdown(summary), ""]


def _leaderboard_section(
    out: Path, tables: Path, figs: Path, written: list[str], captions: dict[str, str]
) -> list[str]:
    """The real-bone leaderboard, per segment type, with one figure per segment type."""
    from .leaderboard import REPORT_COLUMNS, draw_leaderboard, leaderboard_caption

    if not (out / "leaderboard.parquet").exists():
        return []
    board = pd.read_parquet(out / "leaderboard.parquet")
    if board.empty:
        return []
    cols = [c for c in REPORT_COLUMNS if c in board]
    opts = (load_plan(out).get("report") or {}).get("leaderboard")
    opts = opts if isinstance(opts, dict) else {}
    cap = leaderboard_caption(opts.get("baseline", "svd"), opts.get("margin_deg", 0.5))
    write_tables(board[cols], tables, "leaderboard", cap, keys=("segment", "method"))
    board.to_csv(tables / "leaderboard.csv", index=False)  # every column, not only the shown
    written.append("leaderboard")
    md = ["## Leaderboard on real bones", "", cap, "", to_markdown(board[cols]), ""]
    for segment, g in board.groupby("segment", sort=True):
        draw = partial(draw_leaderboard, g, str(segment))
        _draw(md, captions, figs, f"leaderboard__{segment}.png", draw)
    return md


def _failed_section(cells: pd.DataFrame, tables: Path) -> list[str]:
    """The cells that did not complete, with their errors."""
    failed = cells[cells["status"] != "ok"][["cell", "status", "error"]]
    if not len(failed):
        return []
    write_tables(failed, tables, "failed", "Cells that did not complete.")
    return ["## Failed cells", "", to_markdown(failed.head(MAX_ROWS_MD)), ""]

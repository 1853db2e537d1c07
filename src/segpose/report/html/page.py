"""Assemble ``report.html`` from the output directory: data JSON, plotly.js, script, style."""

from __future__ import annotations

import json
import re
from concurrent.futures import ThreadPoolExecutor
from html import escape
from importlib.resources import files
from pathlib import Path
from typing import Any

import pandas as pd

from ...store import CellStore, load_plan
from ..labels import method_labels
from .experiment import experiment_html
from .figure_png import take
from .series import trial_series
from .tables import VERDICTS, read_tables

PAGE = "report.html"


def _asset(name: str) -> str:
    return (files(__package__) / "assets" / name).read_text(encoding="utf-8")


def _script_safe(text: str) -> str:
    """``text`` with every ``</`` escaped, so that it cannot close its ``<script>`` early."""
    return text.replace("</", "<\\/")


def _figures(out: Path) -> list[dict[str, str]]:
    """Every PNG of ``figures/`` (:func:`~.figure_png.page_png`) with its caption from ``captions.json``."""
    figs = out / "figures"
    if not figs.is_dir():
        return []
    captions_file = figs / "captions.json"
    captions = (
        json.loads(captions_file.read_text(encoding="utf-8")) if captions_file.is_file() else {}
    )
    paths = sorted(figs.glob("*.png"))
    # Pillow releases the GIL while it resizes and encodes: two threads, the machine's cores
    # (most figures' copies were made when they were drawn: figure_png.remember)
    with ThreadPoolExecutor(2) as pool:
        pngs = list(pool.map(take, paths))
    return [
        {"name": p.name, "caption": str(captions.get(p.name, "")), "png": png}
        for p, png in zip(paths, pngs)
    ]


def _labels() -> dict[str, str]:
    """Column → header label with its unit, from the catalogue of measures (the column's
    own name stays in the header's tooltip and in the CSV)."""
    from ...measures import MEASURES

    return {m.name: m.label for m in MEASURES}


def page_data(
    out: Path, series: tuple[dict[str, Any], str] | None = None
) -> tuple[dict[str, Any], str]:
    """The page's data (JSON-ready) and its series array pool (JSON text).

    Parameters
    ----------
    out : Path
        An output directory whose report tables and figures are written.
    series : tuple, optional
        :func:`~.series.trial_series` of ``out`` if already made.

    Returns
    -------
    data : dict
        ``title``, ``tables``, ``verdicts``, ``labels``, ``methodLabels``, ``series``,
        ``figures`` and ``experiment`` (HTML).
    arrays : str
        The series pool (:func:`segpose.report.html.series.trial_series`).
    """
    plan = load_plan(out)
    manifest_file = out / "manifest.json"
    manifest = (
        json.loads(manifest_file.read_text(encoding="utf-8")) if manifest_file.is_file() else {}
    )
    cells = pd.read_parquet(out / "cells.parquet")
    if series is None:
        apexes = pd.read_parquet(out / "apexes.parquet")
        joints_file = out / "joints.parquet"
        joints = pd.read_parquet(joints_file) if joints_file.exists() else None
        series = trial_series(cells, apexes, joints, CellStore(out))
    index, arrays = series
    n_ok = int((cells["status"] == "ok").sum())
    data = {
        "title": f"{plan['experiment']}: segpose report",
        "tables": read_tables(out / "tables"),
        "verdicts": VERDICTS,
        "labels": _labels(),
        "methodLabels": method_labels(plan),
        "series": index,
        "figures": _figures(out),
        "experiment": experiment_html(plan, manifest, len(cells), n_ok),
    }
    return data, arrays


def render(data: dict[str, Any], arrays: str) -> str:
    """Return the page's HTML text.

    Parameters
    ----------
    data : dict
        The page's data (:func:`page_data`); its ``experiment`` HTML is taken out of it.
    arrays : str
        The series pool, JSON text, put in place of its placeholder.

    Returns
    -------
    str
        The whole page: template, style, data, plotly.js and the page's script.
    """
    import plotly.offline

    experiment = data.pop("experiment")
    stride = data["series"]["stride"]
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    text = text.replace('"__ARRAYS__"', arrays, 1)
    page = _asset("template.html")
    decimation = "every frame" if stride == 1 else f"every {stride}th frame, to keep the page small"
    values = {
        "css": _asset("report.css"),
        "title": escape(data["title"]),
        "subtitle": escape(
            f"{len(data['tables'])} tables, {len(data['series']['units'])} trial × cluster "
            f"units, {len(data['figures'])} figures"
        ),
        "experiment": experiment,
        "decimation": decimation,
        "data": _script_safe(text),
        "plotly": _script_safe(plotly.offline.get_plotlyjs()),
        "js": _asset("report.js"),
    }
    # one pass over the template (not str.format: the style and scripts are full of braces,
    # and a value must never be searched for the next placeholder)
    page = re.sub(r"\{(" + "|".join(values) + r")\}", lambda m: values[m.group(1)], page)
    return page


def write_html(out: str | Path, series: tuple[dict[str, Any], str] | None = None) -> Path:
    """Write ``<out>/report.html`` from the output directory's tables, store and figures.

    Parameters
    ----------
    out : str or Path
        An output directory whose report (tables, figures) has been built.
    series : tuple, optional
        Its :func:`~.series.trial_series`, if already made (else made here).

    Returns
    -------
    Path
        The page written.
    """
    out = Path(out)
    data, arrays = page_data(out, series)
    path = out / PAGE
    path.write_text(render(data, arrays), encoding="utf-8")
    return path

"""Which figures the report draws: the experiment's figure comparisons and the overviews.

A *figure comparison* is a set of methods drawn side by side on one trial × cluster
(``[report] figures = [{ methods = [...], cluster = "...", trial = "...", kinds = [...] }]``).
Without ``[report] figures`` the default is the paper's comparison generalised: the
**first estimator of the file crossed with the first prefilter of each prefilter plugin**
(for senesh2009: ``none/pct``, the first ``kalman[…]/pct`` and ``butterworth[…]/pct``),
drawn for each cluster of ``[report] clusters`` (default: every cluster of the trial).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import os
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from importlib import import_module
from multiprocessing import forkserver
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..measures import FIGURE_KINDS, names
from ..store import CellStore
from .html.figure_png import handed_over, receive
from .labels import method_labels
from .styles import method_styles

PageCopies = dict[str, tuple[tuple[int, int], str]]


@dataclass(frozen=True)
class Later:
    """A figure to draw, named rather than imported: ``function(*args, path, **kwargs)``.

    The process that asks for the figures then never imports matplotlib (1.7 s, and the
    workers would wait for it); the drawing process imports the module when it draws.

    Parameters
    ----------
    function : str
        ``"<module>.<name>"`` of :mod:`segpose.report` (``"figures.overview"``).
    args : tuple
        The arguments before the figure's path.
    kwargs : mapping
        The keyword arguments.
    """

    function: str
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self, path: Path) -> str:
        module, _, name = self.function.rpartition(".")
        draw = getattr(import_module(f".{module}", __package__), name)
        return str(draw(*self.args, path, **self.kwargs))


def later(function: str, *args: Any, **kwargs: Any) -> Later:
    """The figure ``function(*args, path, **kwargs)`` of :class:`Later`, to give :func:`_draw`.

    Parameters
    ----------
    function : str
        ``"<module>.<name>"`` of a drawing function of :mod:`segpose.report`, e.g.
        ``"figures.angles"``; it takes the figure's path after ``args``.
    *args, **kwargs
        Its other arguments (pickled to the drawing process).

    Returns
    -------
    Later
        The call, made when the figure is drawn.
    """
    return Later(function, args, kwargs)


def default_methods(plan: dict[str, Any]) -> list[str]:
    """Return the default methods of a figure: the first estimator × the first of each prefilter plugin.

    Parameters
    ----------
    plan : dict
        The run's plan (``prefilters``, ``estimators``).

    Returns
    -------
    list of str
        ``prefilter.label/estimator.label`` for the first prefilter spec of each
        prefilter plugin, in file order, with the first estimator.
    """
    if not plan.get("estimators"):
        return []
    est = plan["estimators"][0]["label"]
    firsts: dict[str, str] = {}
    for p in plan.get("prefilters", []):
        firsts.setdefault(p["plugin"], p["label"])
    return [f"{p}/{est}" for p in firsts.values()]


def _report_trial(cells: pd.DataFrame, wanted: str | None) -> str | None:
    """The trial id of the figures: ``wanted`` (a trial id or trial name) or the first ok one."""
    ok = cells[cells["status"] == "ok"]
    if ok.empty:
        return None
    if wanted:
        for col in ("trial_id", "trial"):
            hit = ok.loc[ok[col] == wanted, "trial_id"]
            if len(hit):
                return str(hit.iloc[0])
    return str(ok["trial_id"].iloc[0])


def figure_comparisons(plan: dict[str, Any], cells: pd.DataFrame) -> list[dict[str, Any]]:
    """Return the figure comparisons to draw, each resolved to one trial and one cluster.

    Parameters
    ----------
    plan : dict
        The run's plan: ``report.figures`` (validated by the plan), ``report.trial``,
        ``report.clusters``.
    cells : pandas.DataFrame
        The cells table.

    Returns
    -------
    list of dict
        Each with ``methods`` (those with an ok cell in the unit), ``unit``
        (``trial_id/cluster``), ``kinds`` and ``title``; comparisons whose unit has no
        ok cell of their methods are left out.
    """
    cfg = plan.get("report") or {}
    declared = cfg.get("figures") or [{"methods": default_methods(plan)}]
    ok = cells[cells["status"] == "ok"]
    out = []
    for spec in declared:
        trial = _report_trial(cells, spec.get("trial") or cfg.get("trial"))
        if trial is None:
            continue
        here = ok[ok["trial_id"] == trial]
        present = list(dict.fromkeys(here["cluster"]))
        if "cluster" in spec:
            clusters = [spec["cluster"]]
        else:
            clusters = [c for c in present if not cfg.get("clusters") or c in cfg["clusters"]]
        for cl in clusters:
            have = set(here.loc[here["cluster"] == cl, "method"])
            methods = [m for m in spec["methods"] if m in have]
            if methods:
                out.append(
                    {
                        "methods": methods,
                        "unit": f"{trial}/{cl}",
                        "kinds": list(spec.get("kinds", FIGURE_KINDS)),
                        "title": spec.get("title", ""),
                    }
                )
    return out


def slug(text: str) -> str:
    """Return ``text`` as a file-name part: alphanumerics kept, others ``_``, at most 80 characters.

    Parameters
    ----------
    text : str
        E.g. a unit, ``pendulum[seed=1]/static``.

    Returns
    -------
    str
        E.g. ``pendulum_seed_1__static``.
    """
    return "".join(ch if ch.isalnum() else "_" for ch in text)[:80].strip("_")


def unit_data(
    unit: str, cells: pd.DataFrame, apexes: pd.DataFrame, store: CellStore
) -> tuple[dict[str, pd.DataFrame], dict[str, pd.DataFrame], pd.DataFrame]:
    """Read the stored series and apex tables of every ok cell of one unit.

    Parameters
    ----------
    unit : str
        The unit (``trial_id/cluster``).
    cells : pandas.DataFrame
        The cells table.
    apexes : pandas.DataFrame
        The apexes table.
    store : CellStore
        The output directory's cell store.

    Returns
    -------
    series : dict of str to pandas.DataFrame
        Method → stored series.
    apexes : dict of str to pandas.DataFrame
        Method → apex rows (methods without apexes left out).
    rows : pandas.DataFrame
        The unit's ok cells.
    """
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
    return series, apx, rows


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the cores this process may run on
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


#: Worker processes of :func:`drawing_in_parallel`: the cores this process may use, at most
#: 8 (each worker holds matplotlib and a figure's data, about 150 MB).
DRAW_WORKERS = min(_cores(), 8)
#: What the drawing processes import once, in the fork server, before any is forked.
_PRELOAD = ["matplotlib.pyplot", "segpose.report.figures"]


class _Drawing:
    """The figures asked for inside one :func:`drawing_in_parallel` block.

    Each figure is submitted to the worker processes as soon as it is asked for, so the
    workers draw while this process still reads the next unit's data; without workers it
    is drawn at once. Either way its Markdown is a placeholder until the block ends.
    """

    def __init__(self, captions: dict[str, str], figs: Path, workers: int) -> None:
        self.captions, self.figs = captions, figs
        self.markdown: dict[str, str] = {}
        self.futures: dict[str, Future[tuple[str, str, PageCopies]]] = {}
        self.asked: dict[str, Callable[[Path], str]] = {}
        self.pool: ProcessPoolExecutor | None = None  # None: draw in this process
        self.broken = False  # a worker died: the pool takes no more figures
        self.older: set[BaseProcess] = set()  # the processes started before the pool's
        if workers > 1:
            start_drawing_processes()
            self.older = set(multiprocessing.active_children())
            self.pool = ProcessPoolExecutor(workers, mp_context=_forkserver())

    def submit(self, name: str, fn: Callable[[Path], str]) -> None:
        self.asked[name] = fn
        if self.pool is not None and not self.broken:
            try:
                self.futures[name] = self.pool.submit(_run, fn, self.figs / name)
                return
            except BrokenProcessPool:  # a worker died earlier: draw here from now on
                self.broken = True
        self.markdown[name] = _draw_one(self.captions, self.figs, name, fn)

    def finish(self) -> dict[str, str]:
        """Wait for every figure; file name → its Markdown (or why it could not be drawn).

        A worker that dies (killed, out of memory) breaks the pool; the figures it leaves
        undrawn are drawn in this process instead, so none is lost.
        """
        try:
            for name, future in self.futures.items():
                try:
                    drawn = future.result()
                except BrokenProcessPool:
                    self.broken = True
                    drawn = _run(self.asked[name], self.figs / name)
                self.markdown[name] = _markdown(self.captions, name, drawn)
        finally:
            if self.pool is not None:
                if self.broken:
                    self._kill_strays()
                self.pool.shutdown(cancel_futures=True)
        return self.markdown

    def _kill_strays(self) -> None:
        """End the workers a broken pool left running, so that shutting it down returns.

        When a worker dies, the pool's manager thread terminates the workers it knows of
        and waits for them; a worker the pool spawned meanwhile (a figure submitted just
        as the other died: the workers are spawned as figures are submitted) is neither
        terminated nor given work, and that wait never ends (CPython 3.11's
        ``concurrent.futures.process``, ``terminate_broken``; seen about once in 12 runs of
        tests/report/test_figure_drawing.py's dying worker). Every process this process
        started since the pool was made is one of its workers, and the pool is done with
        them: killed.
        """
        for process in multiprocessing.active_children():
            if process not in self.older:
                process.kill()


#: The :class:`_Drawing` of the :func:`drawing_in_parallel` block running; None: each
#: figure is drawn at once.
_DRAWING: ContextVar[_Drawing | None] = ContextVar("_DRAWING", default=None)


def _forkserver() -> multiprocessing.context.BaseContext:
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def start_drawing_processes() -> None:
    """Start the fork server of the drawing processes, which imports matplotlib meanwhile.

    A fork server, not plain fork: forking a process that runs threads can deadlock. Its
    imports (about 2 s) run in the server's own process, so calling this early, before
    the tables are written, takes them off the report's path; the workers are then forked
    from it in milliseconds. Calling it again is harmless.
    """
    _forkserver()
    forkserver.ensure_running()


#: A figure's Markdown until :func:`drawing_in_parallel` ends: ``_PLACEHOLDER.format(name)``.
_PLACEHOLDER = "\x00figure:{}\x00"


def _draw(
    md: list[str], captions: dict[str, str], figs: Path, name: str, fn: Callable[[Path], str]
) -> None:
    """Draw one figure into ``figs/name``; a figure that fails is reported, not fatal.

    Inside :func:`drawing_in_parallel` the figure goes to the worker processes and its
    Markdown is a placeholder that the drawing replaces when the block ends.
    """
    drawing = _DRAWING.get()
    if drawing is not None:
        drawing.submit(name, fn)
        md += [_PLACEHOLDER.format(name), ""]
        return
    md += [_draw_one(captions, figs, name, fn), ""]


def _draw_one(captions: dict[str, str], figs: Path, name: str, fn: Callable[[Path], str]) -> str:
    """Draw one figure in this process; its Markdown, or the reason it could not be drawn."""
    return _markdown(captions, name, _run(fn, figs / name))


def _markdown(captions: dict[str, str], name: str, drawn: tuple[str, str, PageCopies]) -> str:
    """The Markdown of a figure :func:`_run` drew (its caption and page copy kept), or the
    reason it could not be drawn."""
    caption, error, copies = drawn
    receive(copies)  # the page's copy, wherever it was drawn (figure_png)
    if error:
        return f"(figure {name} could not be drawn: {error})"
    captions[name] = caption
    return embed(name, caption)


def _run(fn: Callable[[Path], str], path: Path) -> tuple[str, str, PageCopies]:
    """``(caption, "", page copy)`` of ``fn(path)``, or ``("", "<Type>: <message>", {})`` if
    it raised; the page copy of the PNG (:mod:`.html.figure_png`) goes back to the parent."""
    try:
        caption = fn(path)
    except Exception as exc:  # one unplottable figure must not cost the whole report
        import matplotlib.pyplot as plt

        plt.close("all")
        return "", f"{type(exc).__name__}: {exc}", {}
    return caption, "", handed_over(path)


@contextmanager
def drawing_in_parallel(
    md: list[str], captions: dict[str, str], figs: Path, workers: int = DRAW_WORKERS
) -> Iterator[None]:
    """Draw the figures asked for inside the block on ``workers`` processes, as they are asked.

    The figures are independent files drawn from pickled data, so the result is the same as
    drawing them one after the other. The workers share out the figures in the order they
    are asked for: ask for the largest first, so that the workers end together.

    Parameters
    ----------
    md : list of str
        The report's Markdown lines; when the block ends, each figure's placeholder in it
        is replaced by the figure's Markdown.
    captions : dict of str to str
        File name → caption, completed with the figures drawn.
    figs : Path
        The figures folder.
    workers : int, default DRAW_WORKERS
        Processes; 1 draws each figure at once, in this process.

    Yields
    ------
    None
        Inside the block, :func:`_draw` submits instead of drawing.
    """
    drawing = _Drawing(captions, figs, workers)
    token = _DRAWING.set(drawing)
    try:
        yield
    finally:
        _DRAWING.reset(token)
        done = drawing.finish()
    placeholders = {_PLACEHOLDER.format(name): text for name, text in done.items()}
    md[:] = [placeholders.get(line, line) for line in md]


def embed(name: str, caption: str) -> str:
    """Return the Markdown of one figure: the PNG, a link to its PDF, the caption.

    Parameters
    ----------
    name : str
        The PNG's file name in ``figures/``.
    caption : str
        The caption.

    Returns
    -------
    str
        ``![stem](figures/NAME.png)`` then, on the next lines, the PDF link and the
        caption in italics.
    """
    stem = name.rsplit(".", 1)[0]
    return f"![{stem}](figures/{name})\n\n*{caption}* [PDF](figures/{stem}.pdf)"


def comparison_figures(
    comparison: dict[str, Any],
    data: tuple[dict[str, pd.DataFrame], dict[str, pd.DataFrame], pd.DataFrame],
    plan: dict[str, Any],
    figs: Path,
    captions: dict[str, str],
    tag: str,
) -> list[str]:
    """Draw the figures of one figure comparison and return their Markdown.

    Parameters
    ----------
    comparison : dict
        One entry of :func:`figure_comparisons`.
    data : tuple
        The unit's series, apexes and ok cells (:func:`unit_data`).
    plan : dict
        The run's plan (display labels).
    figs : Path
        The figures folder.
    captions : dict of str to str
        File name → caption, completed with the figures drawn.
    tag : str
        The file-name part of this comparison (``<kind>__<tag>.png``).

    Returns
    -------
    list of str
        The section's Markdown lines.
    """
    series, apx, rows = data
    styles = method_styles(comparison["methods"], method_labels(plan))
    unit, kinds = comparison["unit"], comparison["kinds"]
    disp = {r["method"]: (float(r["s_max_hz"]), float(r["s_min_hz"])) for _, r in rows.iterrows()}
    has_angle = any("est_deg" in series.get(m, {}) for m in styles)
    has_apexes = any(m in apx for m in styles)
    has_pose = any("orientation_err_deg" in series.get(m, {}) for m in styles)
    draw: dict[str, tuple[bool, Callable[[Path], str]]] = {
        "angles": (has_angle, later("figures.angles", series, apx, styles, unit)),
        "closeup": (has_angle, later("figures.closeup", series, apx, styles, unit)),
        "amplitudes": (has_apexes, later("figures.amplitudes", apx, styles, unit)),
        "e_percent": (has_apexes, later("figures.e_percent", apx, styles, unit)),
        "frequencies": (
            has_apexes,
            later("figures.frequencies", apx, styles, unit, dispersion=disp),
        ),
        "backbone": (has_apexes, later("figures.backbones", apx, styles, unit)),
        "pose_errors": (has_pose, later("figures.pose_errors", series, styles, unit)),
    }
    title = comparison["title"] or ", ".join(s.code + ": " + s.label for s in styles.values())
    md = [f"### {unit}", "", f"Methods compared: {title}.", ""]
    for kind in kinds:
        wanted, fn = draw[kind]
        if wanted:
            _draw(md, captions, figs, f"{kind}__{tag}.png", fn)
    return md


def overview_figures(
    units: list[str],
    cells: pd.DataFrame,
    unit_series: Callable[[str], Mapping[str, pd.DataFrame]],
    plan: dict[str, Any],
    figs: Path,
    captions: dict[str, str],
) -> list[str]:
    """Draw the all-methods overviews: per unit a row per method; per measure a facet per cluster.

    They share one key (``methods_key.png``, drawn once: the plan's methods, coded in the
    plan's order), as a page of figures shares its legend, rather than each repeating it:
    with an experiment's dozens of methods the key is most of each figure's drawing.

    Parameters
    ----------
    units : list of str
        The units drawn in the figures section.
    cells : pandas.DataFrame
        The cells table.
    unit_series : callable
        Unit → its method → stored series (read when called).
    plan : dict
        The run's plan (methods in order, display labels).
    figs : Path
        The figures folder.
    captions : dict of str to str
        File name → caption, completed with the figures drawn.

    Returns
    -------
    list of str
        The Markdown lines.
    """
    styles = method_styles(
        plan.get("methods") or list(dict.fromkeys(cells["method"])), method_labels(plan)
    )
    ok = cells[cells["status"] == "ok"]
    several = [u for u in units if ok.loc[ok["unit"] == u, "method"].nunique() > 1]
    by_method: list[str] = []
    if cells["unit"].nunique() > 1 and len(ok):
        by_method = [
            m for m in names(figure="by_method") if np.isfinite(cells[m].astype(float)).any()
        ]
    # The key and the per-measure figures need the cells table only: asked for first, so the
    # workers draw while the units' series are read. The key leads the Markdown: every
    # overview names its methods by the codes it maps.
    key: list[str] = []
    if several or by_method:
        _draw(key, captions, figs, "methods_key.png", later("figures.methods_key", styles))
    measures: list[str] = []
    for m in by_method:
        draw = later("figures.measure_by_method", cells, m, styles)
        _draw(measures, captions, figs, f"by_method__{m}.png", draw)
    overviews: list[str] = []
    for unit in several:
        series = unit_series(unit)
        if len(series) > 1:
            draw = later("figures.overview", series, styles, unit)
            _draw(overviews, captions, figs, f"overview__{slug(unit)}.png", draw)
    return key + overviews + measures

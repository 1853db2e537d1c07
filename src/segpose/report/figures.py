"""The paper's figures for the comparisons of an experiment (matplotlib).

Each drawing function takes data frames read from the store, saves the figure as a
PDF (vector) and, beside it, a 300 dpi PNG of the same name rasterized from that PDF
(:func:`save`), and returns its caption.
Figure numbers refer to Senesh & Wolf (2009).

Style (one rule for every figure): the truth is black; each compared method has its own
colour from the Okabe–Ito colour-blind-safe palette, its own marker and line style
(:func:`method_styles`), and a short code (A, B, …) in panel titles with a key mapping
each code to the method's full label (every parameter the experiment wrote) below the
panels. Several methods are drawn as small multiples (one row or panel per method,
shared axes) rather than overlaid; axes are labelled with their units
(:func:`~segpose.report.labels.axis_label`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox

from .fonts import use_figure_font
from .html.figure_png import remember
from .labels import axis_label
from .raster import rasterize
from .styles import Style, method_styles

DPI = 300
TRUTH = "k"
WIDTH_IN = 7.0  # a two-column journal page
ERROR_LABEL = "θₑ − θₘ (deg)"  # Unicode subscripts: no mathtext, no italic font to embed
plt.rcParams.update(
    {
        "font.size": 8,
        "axes.titlesize": 8,
        "axes.labelsize": 8,
        "legend.fontsize": 7,
        "xtick.labelsize": 7,
        "ytick.labelsize": 7,
        "axes.spines.top": False,
        "axes.spines.right": False,
        "pdf.fonttype": 42,  # TrueType in the PDF: editable text
        "svg.fonttype": "none",
    }
)
use_figure_font()  # DejaVu Sans cut to the figures' blocks: the PDFs' font subsetting 6x faster


def _key(
    fig: plt.Figure,
    styles: Mapping[str, Style],
    truth: bool = True,
    lines: bool = True,
    marker: str = "o",
    method_marker: str | None = None,
) -> None:
    """The key below the panels: the truth, then ``code: full label`` of each method."""
    mk: dict[str, Any] = {} if lines else {"marker": marker, "mfc": "none", "ls": "none", "ms": 4}
    handles = [Line2D([], [], color=TRUTH, lw=1.2, label="true", **mk)] if truth else []
    for s in styles.values():
        handles.append(
            Line2D(
                [],
                [],
                color=s.color,
                marker=method_marker or s.marker,
                ls=s.linestyle if lines else "none",
                lw=1.0,
                ms=4,
                label=f"{s.code}: {s.label}",
            )
        )
    ncol = 1 if max(len(str(h.get_label())) for h in handles) > 48 else 2
    fig.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.0, 0.0),
        ncol=ncol,
        frameon=False,
        handlelength=3.0,
    )


def tight_box(fig: plt.Figure) -> Bbox:
    """The box, in inches, of everything ``fig`` draws (its laid-out content and its legends).

    A constrained layout places what it manages (the axes with their ticks, titles, colour
    bars) inside the figure, its pads (``w_pad``, ``h_pad``) in from the edges (matplotlib's
    ``_constrained_layout``: the margins are made from the pads). So that box is the
    content's, with what the layout leaves out measured and added: the figure legends and
    texts (the key hangs below the panels) and the axis labels, which it counts by their
    height (x) or width (y) only. This holds what ``Figure.get_tightbbox`` finds
    (tests/report/test_raster.py checks it for each figure kind), without measuring every
    tick label of every axes again: that pass was 9 % of the demo report's figure time.
    Any other figure gets ``Figure.get_tightbbox``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure whose layout has been executed.

    Returns
    -------
    matplotlib.transforms.Bbox
        The box, inches (as ``savefig``'s ``bbox_inches``).
    """
    engine = fig.get_layout_engine()
    if not isinstance(engine, ConstrainedLayoutEngine):
        return fig.get_tightbbox()
    pads = engine.get()
    x0, y0, w, h = pads["rect"]
    width, height = fig.get_size_inches()
    content = Bbox.from_extents(
        x0 * width + pads["w_pad"],
        y0 * height + pads["h_pad"],
        (x0 + w) * width - pads["w_pad"],
        (y0 + h) * height - pads["h_pad"],
    )
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    to_inches = fig.dpi_scale_trans.inverted()
    # the axis labels count in the layout by their height (an x label) or width (a y label)
    # only: a label longer than its axes reaches past them
    labels = [a for ax in fig.axes if ax.get_visible() for a in (ax.xaxis.label, ax.yaxis.label)]
    unmanaged = [
        a
        for a in [*fig.legends, *fig.texts, *labels]
        if a.get_visible() and (not hasattr(a, "get_text") or a.get_text())
    ]
    extents = [a.get_window_extent(renderer).transformed(to_inches) for a in unmanaged]
    return Bbox.union([content, *extents])


def save(fig: plt.Figure, path: Path) -> None:
    """Save ``fig`` as a PDF beside ``path`` and as a 300 dpi PNG at ``path``, then close it.

    matplotlib draws the PDF; the PNG is that PDF rasterized (:func:`~.raster.rasterize`),
    so the figure is drawn once and its two files show the same thing.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : Path
        The PNG's path (``.png``); the PDF gets the same stem.
    """
    # The layout and the tight box once. savefig with bbox_inches="tight" would draw
    # twice and run the constrained layout each time; a draw without rendering before the
    # layout would be one more. The engine is run by itself (it measures the artists it
    # places; the file is byte-identical to a drawn layout's) and then removed, not set to
    # "none": savefig still draws once without rendering before printing when the figure
    # has any engine, even the "none" placeholder (matplotlib's print_figure). So the
    # figure costs the layout, the tight box and one rendering draw.
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
    box = tight_box(fig).padded(plt.rcParams["savefig.pad_inches"])
    with plt.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)  # None with both rc layouts off: no engine at all
    pdf = path.with_suffix(".pdf")
    fig.savefig(pdf, bbox_inches=box, metadata={"CreationDate": None})
    plt.close(fig)
    # the page's copy from the pixels just rendered: the page need not decode the PNG again
    remember(path, rasterize(pdf, path, DPI))


def _grid(nrows: int, ncols: int, row_in: float, **kw: Any) -> tuple[plt.Figure, np.ndarray]:
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(WIDTH_IN, row_in * nrows + 0.5),
        squeeze=False,
        layout="constrained",
        **kw,
    )
    return fig, axes


def window(
    series: Mapping[str, pd.DataFrame], apexes: Mapping[str, pd.DataFrame]
) -> tuple[float, float]:
    """Return a window of about three periods in the middle of the trial.

    Parameters
    ----------
    series : mapping of str to pandas.DataFrame
        Method → stored series (``time_s``), the same frames for every method.
    apexes : mapping of str to pandas.DataFrame
        Method → apex table (``f_true_hz``); the period is the median true eq. 8
        frequency of the first method with one.

    Returns
    -------
    tuple of float
        ``(start_s, end_s)``: three periods, or 4 s when no frequency is known.
    """
    t = next(iter(series.values()))["time_s"].to_numpy(float)
    freq = np.nan
    for a in apexes.values():
        f = a["f_true_hz"].to_numpy(float)
        if np.isfinite(f).any():
            freq = float(np.nanmedian(f))
            break
    half = 1.5 / freq if np.isfinite(freq) and freq > 0 else 2.0
    mid = 0.5 * (t[0] + t[-1])
    return max(mid - half, float(t[0])), min(mid + half, float(t[-1]))


def angles(
    series: Mapping[str, pd.DataFrame],
    apexes: Mapping[str, pd.DataFrame],
    styles: Mapping[str, Style],
    unit: str,
    path: Path,
) -> str:
    """Draw the true angle, then per method truth vs estimate (zoomed) and the error (Figs. 3–5, 10).

    The top panel is the true angle over the whole trial (Fig. 3), the zoom window
    shaded; below, one row per method: on the left the true (black) and estimated
    angle in the window, on the right the error θ_e − θ_m over the whole trial (shared
    axes, so the methods compare at a glance).

    Parameters
    ----------
    series : mapping of str to pandas.DataFrame
        Method → the cell's stored series (``time_s``, ``true_deg``, ``est_deg``).
    apexes : mapping of str to pandas.DataFrame
        Method → the cell's apex table (for the window's period, :func:`window`).
    styles : mapping of str to Style
        The methods drawn, in order, and their styles (:func:`method_styles`).
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if "est_deg" in series.get(m, {})]
    t0, t1 = window(series, apexes)
    fig = plt.figure(figsize=(WIDTH_IN, 1.35 * (len(methods) + 1) + 0.4), layout="constrained")
    gs = fig.add_gridspec(len(methods) + 1, 2, width_ratios=(1, 1.6))
    top = fig.add_subplot(gs[0, :])
    s0 = series[methods[0]]
    top.plot(s0["time_s"], s0["true_deg"], color=TRUTH, lw=0.7)
    top.axvspan(t0, t1, color="0.85", lw=0)
    top.set(title="true angle (shaded: the window on the left)", xlabel=axis_label("time_s"))
    top.set_ylabel(axis_label("true_deg"))
    left = right = None
    for i, m in enumerate(methods):
        st, s = styles[m], series[m]
        t = s["time_s"].to_numpy(float)
        sel = (t >= t0) & (t <= t1)
        left = fig.add_subplot(gs[i + 1, 0], sharex=left, sharey=left)
        left.plot(t[sel], s["true_deg"].to_numpy(float)[sel], color=TRUTH, lw=2.2)
        left.plot(
            t[sel], s["est_deg"].to_numpy(float)[sel], color=st.color, ls=st.linestyle, lw=0.9
        )
        left.set_ylabel(f"{st.title}\nθ (deg)")
        right = fig.add_subplot(gs[i + 1, 1], sharex=top, sharey=right)
        err = s["est_deg"].to_numpy(float) - s["true_deg"].to_numpy(float)
        right.plot(t, err, color=st.color, lw=0.5)
        right.axhline(0, color=TRUTH, lw=0.4)
        right.set_ylabel(ERROR_LABEL)
        if i == 0:
            left.set_title("true (black) and estimated, zoom")
            right.set_title("error of the estimate, whole trial")
    assert left is not None and right is not None
    left.set_xlabel(axis_label("time_s"))
    right.set_xlabel(axis_label("time_s"))
    _key(fig, {m: styles[m] for m in methods})
    save(fig, path)
    return (
        f"True angle θ_m of {unit} (top; the paper's Fig. 3) and, per method, the estimated "
        f"angle θ_e against the truth in a {t1 - t0:.1f} s window (left; Figs. 4, 5 and 10) and "
        "its error θ_e − θ_m over the whole trial (right, shared axes)."
    )


def closeup(
    series: Mapping[str, pd.DataFrame],
    apexes: Mapping[str, pd.DataFrame],
    styles: Mapping[str, Style],
    unit: str,
    path: Path,
) -> str:
    """Draw a window of about three periods, every compared method on one axis (Fig. 8).

    Below it, the error of each method in the same window, one panel per method.

    Parameters
    ----------
    series : mapping of str to pandas.DataFrame
        Method → the cell's stored series (``time_s``, ``true_deg``, ``est_deg``).
    apexes : mapping of str to pandas.DataFrame
        Method → the cell's apex table (for the window, :func:`window`).
    styles : mapping of str to Style
        The methods drawn, in order, and their styles.
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if "est_deg" in series.get(m, {})]
    t0, t1 = window(series, apexes)
    fig = plt.figure(figsize=(WIDTH_IN, 2.4 + 0.9 * len(methods)), layout="constrained")
    gs = fig.add_gridspec(1 + len(methods), 1, height_ratios=(2.6, *([1] * len(methods))))
    ax = fig.add_subplot(gs[0])
    first = series[methods[0]]
    t = first["time_s"].to_numpy(float)
    sel = (t >= t0) & (t <= t1)
    ax.plot(t[sel], first["true_deg"].to_numpy(float)[sel], color=TRUTH, lw=1.8)
    every = max(int(sel.sum()) // 12, 1)
    for j, m in enumerate(methods):
        st = styles[m]
        est = series[m]["est_deg"].to_numpy(float)[sel]
        ax.plot(
            t[sel],
            est,
            color=st.color,
            ls=st.linestyle,
            marker=st.marker,
            ms=3.5,
            markevery=(j * every // max(len(methods), 1), every),
            lw=1.0,
        )
    ax.set_ylabel(axis_label("angle_deg"))
    ax.set_title("true and estimated angle")
    err_ax = None
    for m in methods:
        st = styles[m]
        err = series[m]["est_deg"].to_numpy(float)[sel] - first["true_deg"].to_numpy(float)[sel]
        err_ax = fig.add_subplot(gs[1 + methods.index(m)], sharex=ax, sharey=err_ax)
        err_ax.plot(t[sel], err, color=st.color, ls=st.linestyle, lw=0.9)
        err_ax.axhline(0, color=TRUTH, lw=0.4)
        err_ax.set_ylabel(f"{st.code}: error\n(deg)")
    assert err_ax is not None
    err_ax.set_xlabel(axis_label("time_s"))
    _key(fig, {m: styles[m] for m in methods})
    save(fig, path)
    return (
        f"Close-up of {t1 - t0:.1f} s in the middle of {unit}: true angle (black) and each "
        "method's estimate (top; the paper's Fig. 8), and each method's error θ_e − θ_m in the "
        "same window (below, shared axes)."
    )


def _by_kind(apexes: Mapping[str, pd.DataFrame], kind: str) -> dict[str, pd.DataFrame]:
    return {m: a[a["kind"] == kind].sort_values("k") for m, a in apexes.items()}


def amplitudes(
    apexes: Mapping[str, pd.DataFrame], styles: Mapping[str, Style], unit: str, path: Path
) -> str:
    """Draw the angle at each maximum, true and estimated, one panel per method (Fig. 6).

    Parameters
    ----------
    apexes : mapping of str to pandas.DataFrame
        Method → the cell's apex table (``kind``, ``k``, ``theta_true_deg``,
        ``theta_est_deg``), the same true apexes for every method.
    styles : mapping of str to Style
        The methods drawn, in order, and their styles.
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if m in apexes]
    mx = _by_kind(apexes, "max")
    fig, axes = _grid(1, len(methods), 2.4, sharey=True, sharex=True)
    for ax, m in zip(axes[0], methods):
        a, st = mx[m], styles[m]
        ax.plot(a["k"], a["theta_true_deg"], "+", color=TRUTH, ms=7)
        ax.plot(a["k"], a["theta_est_deg"], st.marker, color=st.color, mfc="none", ms=4)
        ax.set(title=st.title, xlabel="maximum number k")
    axes[0, 0].set_ylabel("θ at the maximum (deg)")
    _key(fig, {m: styles[m] for m in methods}, lines=False, marker="+")
    save(fig, path)
    return (
        f"Maximal angular amplitudes of {unit} (spline-refined apexes): true (+) and estimated, "
        "one panel per method (the paper's Fig. 6)."
    )


def _annotate(ax: plt.Axes, text: str) -> None:
    """A panel's statistic, above its top right corner (never over the data)."""
    ax.set_title(text, loc="right", fontsize=7, color="0.25")


def e_percent(
    apexes: Mapping[str, pd.DataFrame], styles: Mapping[str, Style], unit: str, path: Path
) -> str:
    """Draw E% (eq. 9) at each maximum and minimum, one row per method (Fig. 7).

    Parameters
    ----------
    apexes : mapping of str to pandas.DataFrame
        Method → the cell's apex table (``kind``, ``k``, ``e_pct``).
    styles : mapping of str to Style
        The methods drawn, in order, and their styles.
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if m in apexes]
    fig, axes = _grid(len(methods), 2, 1.3, sharex=True, sharey=True)
    for j, kind in enumerate(("max", "min")):
        groups = _by_kind(apexes, kind)
        for i, m in enumerate(methods):
            ax, st, a = axes[i, j], styles[m], groups[m]
            ax.axhline(0, color=TRUTH, lw=0.5)
            ax.plot(
                a["k"],
                a["e_pct"],
                color=st.color,
                marker=st.marker,
                ls=st.linestyle,
                lw=0.6,
                ms=3.5,
            )
            e = a["e_pct"].to_numpy(float)
            if np.isfinite(e).any():
                _annotate(ax, f"mean {np.nanmean(e):.2f} %, max |E%| {np.nanmax(np.abs(e)):.2f} %")
            if j == 0:
                ax.set_ylabel(f"{st.code}: E% (%)")
        axes[0, j].set_title(f"E% at the {'maxima' if kind == 'max' else 'minima'}", loc="left")
        axes[-1, j].set_xlabel(f"{'maximum' if kind == 'max' else 'minimum'} number k")
    _key(fig, {m: styles[m] for m in methods}, truth=False)
    save(fig, path)
    return (
        f"Relative amplitude error E% = (|θ_m| − |θ_e|)/|θ_m| × 100 (eq. 9) at each maximum "
        f"(left; the paper's Fig. 7) and minimum (right) of {unit}, one row per method (shared axes)."
    )


def frequencies(
    apexes: Mapping[str, pd.DataFrame],
    styles: Mapping[str, Style],
    unit: str,
    path: Path,
    dispersion: Mapping[str, tuple[float, float]] | None = None,
) -> str:
    """Draw the instantaneous frequency (eq. 8) at each maximum and minimum, per method (Fig. 9).

    Parameters
    ----------
    apexes : mapping of str to pandas.DataFrame
        Method → the cell's apex table (``kind``, ``k``, ``f_true_hz``, ``f_est_hz``).
    styles : mapping of str to Style
        The methods drawn, in order, and their styles.
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).
    dispersion : mapping of str to tuple of float, optional
        Method → the cell's stored ``(s_max_hz, s_min_hz)`` (eq. 10), written in its panels.

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if m in apexes]
    fig, axes = _grid(len(methods), 2, 1.3, sharex=True, sharey=True)
    for j, (kind, tag) in enumerate((("max", "(a) maxima"), ("min", "(b) minima"))):
        groups = _by_kind(apexes, kind)
        for i, m in enumerate(methods):
            ax, st, a = axes[i, j], styles[m], groups[m]
            ax.plot(a["k"], a["f_true_hz"], "o", color=TRUTH, mfc="none", ms=4)
            ax.plot(a["k"], a["f_est_hz"], st.marker, color=st.color, ms=3)
            s = (dispersion or {}).get(m)
            if s is not None and np.isfinite(s[j]):
                _annotate(ax, f"s = {s[j]:.3g} Hz (eq. 10)")
            if j == 0:
                ax.set_ylabel(f"{st.code}: f (Hz)")
        axes[0, j].set_title(tag, loc="left")
        axes[-1, j].set_xlabel("apex number k")
    _key(fig, {m: styles[m] for m in methods}, lines=False)
    save(fig, path)
    return (
        f"Instantaneous maximal (a) and minimal (b) frequencies (eq. 8) of {unit}: true (○) and "
        "estimated, one row per method (shared axes); s is eq. 10's dispersion about the truth "
        "(the paper's Fig. 9)."
    )


def backbones(
    apexes: Mapping[str, pd.DataFrame], styles: Mapping[str, Style], unit: str, path: Path
) -> str:
    """Draw the frequency backbone (|amplitude| against frequency), one panel per method (Fig. 2a).

    Parameters
    ----------
    apexes : mapping of str to pandas.DataFrame
        Method → the cell's apex table (``kind``, ``theta_true_deg``, ``theta_est_deg``,
        ``f_true_hz``, ``f_est_hz``), the same true apexes for every method.
    styles : mapping of str to Style
        The methods drawn, in order, and their styles.
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if m in apexes]
    fig, axes = _grid(1, len(methods), 2.6, sharex=True, sharey=True)
    for ax, m in zip(axes[0], methods):
        a, st = apexes[m], styles[m]
        for kind, mk in (("max", "^"), ("min", "v")):
            sel = a[a["kind"] == kind]
            ax.plot(
                sel["f_true_hz"], sel["theta_true_deg"].abs(), mk, color=TRUTH, mfc="none", ms=4
            )
            ax.plot(sel["f_est_hz"], sel["theta_est_deg"].abs(), mk, color=st.color, ms=3)
        ax.set_title(st.title)
    # one x label for the shared axis: under each panel it outgrew them from four methods on
    fig.supxlabel(axis_label("f_hz"), fontsize=plt.rcParams["axes.labelsize"])
    axes[0, 0].set_ylabel("|θ| at the apex (deg)")
    _key(fig, {m: styles[m] for m in methods}, lines=False, marker="^", method_marker="^")
    save(fig, path)
    return (
        f"Frequency backbone of {unit}: apex amplitude against instantaneous frequency, true (open) "
        "and estimated (filled), maxima ▲ and minima ▼, one panel per method (the paper's Fig. 2a "
        "with the estimates)."
    )


def pose_errors(
    series: Mapping[str, pd.DataFrame], styles: Mapping[str, Style], unit: str, path: Path
) -> str:
    """Draw the orientation and position error of the bone pose over time, one row per method.

    Beyond the paper: its truth is an angle, not a bone pose.

    Parameters
    ----------
    series : mapping of str to pandas.DataFrame
        Method → the cell's stored series (``time_s``, ``orientation_err_deg``,
        ``position_err_mm``); methods without them are left out.
    styles : mapping of str to Style
        The methods drawn, in order, and their styles.
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    methods = [m for m in styles if "orientation_err_deg" in series.get(m, {})]
    fig, axes = _grid(len(methods), 2, 1.2, sharex=True, sharey="col")
    for i, m in enumerate(methods):
        s, st = series[m], styles[m]
        for j, col in enumerate(("orientation_err_deg", "position_err_mm")):
            v = s[col].to_numpy(float)
            axes[i, j].plot(s["time_s"], v, color=st.color, lw=0.5)
            if np.isfinite(v).any():
                _annotate(axes[i, j], f"RMS {np.sqrt(np.nanmean(v**2)):.3g} {('deg', 'mm')[j]}")
            axes[i, j].set_ylabel(f"{st.code}: {axis_label(col).replace(' error', '')}")
    axes[0, 0].set_title(axis_label("orientation_err_deg"), loc="left")
    axes[0, 1].set_title(axis_label("position_err_mm"), loc="left")
    for ax in axes[-1]:
        ax.set_xlabel(axis_label("time_s"))
    _key(fig, {m: styles[m] for m in methods}, truth=False)
    save(fig, path)
    return (
        f"Bone-pose error against the true pose for {unit}: orientation (angle of R_trueᵀ·R_est, "
        "left) and origin position (right), one row per method (shared axes); the "
        "cluster-to-bone calibration is taken at the reference frame."
    )


#: Columns of the overview's colour map at most: about 3 device pixels each at 300 dpi.
OVERVIEW_BINS = 600


def extreme_bins(values: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Decimate rows of a signal to ``bins`` columns, each the signed value of largest magnitude.

    A bin's mean would average a zero-mean error away; its extreme keeps every peak that
    the full-resolution signal shows (min/max decimation), so the colour map shows no
    smaller error than the curve it replaces.

    Parameters
    ----------
    values : ndarray, shape (M, T)
        One signal per row, NaN where undefined.
    bins : int
        Columns wanted; ``min(bins, T)`` are made, of as equal a number of frames as can be.

    Returns
    -------
    extremes : ndarray, shape (M, min(bins, T))
        The signed value of largest absolute value in each bin, ignoring NaNs (NaN where a
        bin has no finite value).
    starts : ndarray of int, shape (min(bins, T) + 1,)
        The frame edges of the bins (``starts[-1] == T``).
    """
    n = values.shape[1]
    edges = np.linspace(0, n, min(bins, n) + 1).round().astype(int)
    with np.errstate(invalid="ignore"):
        hi = np.fmax.reduceat(values, edges[:-1], axis=1)
        lo = np.fmin.reduceat(values, edges[:-1], axis=1)
    return np.where(~(np.abs(lo) > np.abs(hi)), hi, lo), edges


def _error_rows(
    series: Mapping[str, pd.DataFrame], methods: Sequence[str], angle: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The frame times and one row of error per method (θ_e − θ_m, else the orientation
    error), NaN-padded to the first method's frames."""
    time_s = series[methods[0]]["time_s"].to_numpy(float)
    err = np.full((len(methods), len(time_s)), np.nan)
    for i, m in enumerate(methods):
        s = series[m]
        e = (s["est_deg"] - s["true_deg"] if angle else s["orientation_err_deg"]).to_numpy(float)
        err[i, : min(len(e), len(time_s))] = e[: len(time_s)]
    return time_s, err


def overview(
    series: Mapping[str, pd.DataFrame], styles: Mapping[str, Style], unit: str, path: Path
) -> str:
    """Draw the error over time of every method of a unit: one row of a colour map per method.

    The angle error θ_e − θ_m where the truth is an angle (a diverging map centred on 0),
    else the orientation error (a sequential map from 0). The whole experiment's methods
    fit one axes, in the plan's order, so they compare at a glance and the figure does not
    grow a panel per method; each column is the signed extreme of its bin
    (:func:`extreme_bins`). Beside it, each row's RMS error over the frames scored.

    Parameters
    ----------
    series : mapping of str to pandas.DataFrame
        Method → the cell's stored series, the same frames for every method.
    styles : mapping of str to Style
        Every method, in the plan's order, and its style (its code labels its row).
    unit : str
        The unit (``trial_id/cluster``), named in the caption.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    from matplotlib.colors import Normalize

    methods = [m for m in styles if m in series]
    angle = all("est_deg" in series[m] for m in methods)
    time_s, err = _error_rows(series, methods, angle)
    shown, edges = extreme_bins(err, OVERVIEW_BINS)
    finite = np.abs(err[np.isfinite(err)])
    # the 99th percentile of |error|: one method's worst frames must not wash out the others
    limit = float(np.percentile(finite, 99)) if finite.size else 1.0
    limit = limit if limit > 0 else 1.0
    norm = Normalize(-limit, limit) if angle else Normalize(0.0, limit)
    fig = plt.figure(figsize=(WIDTH_IN, 0.14 * len(methods) + 1.3), layout="constrained")
    grid = fig.add_gridspec(1, 2, width_ratios=(5, 1))
    ax = fig.add_subplot(grid[0])
    bar_ax = fig.add_subplot(grid[1], sharey=ax)
    step = np.diff(time_s).mean() if len(time_s) > 1 else 1.0
    image = ax.imshow(
        np.ma.masked_invalid(shown),
        aspect="auto",
        interpolation="none",
        cmap="RdBu_r" if angle else "viridis",
        norm=norm,
        extent=(time_s[0], time_s[-1] + step, len(methods) - 0.5, -0.5),
    )
    ax.set_yticks(range(len(methods)), [styles[m].code for m in methods])
    ax.set_xlabel(axis_label("time_s"))
    ax.set_ylabel("method")
    label = ERROR_LABEL if angle else axis_label("orientation_err_deg")
    fig.colorbar(
        image,
        ax=ax,
        location="top",
        extend="both" if angle else "max",
        label=label,
        shrink=0.6,
        aspect=40,
    )
    with np.errstate(invalid="ignore"):
        rms = np.sqrt(np.nanmean(err**2, axis=1))
    for i, m in enumerate(methods):
        bar_ax.plot(rms[i], i, styles[m].marker, color=styles[m].color, ms=3.5)
    bar_ax.set_xlabel("RMS (deg)")
    bar_ax.set_xlim(left=0)
    bar_ax.tick_params(axis="y", labelleft=False)
    save(fig, path)
    what = "angle error θ_e − θ_m" if angle else "orientation error"
    frames = int(np.median(np.diff(edges))) if len(edges) > 1 else 1
    return (
        f"All methods on {unit}: the {what} over time, one row per method (codes: the methods "
        "key; colour: each column "
        f"is the error of largest magnitude in its {frames}-frame bin, the colour scale "
        "clipped at the 99th percentile of |error|), and each method's RMS error (right)."
    )


def measure_by_method(
    cells: pd.DataFrame, measure: str, styles: Mapping[str, Style], path: Path
) -> str:
    """Draw the distribution of one cell measure over trials: one facet per cluster, one box per method.

    The methods are rows (codes on the y axis, mapped in the key), in the plan's order and
    at the same height in every facet, so that a whole experiment's methods stay legible.

    Parameters
    ----------
    cells : pandas.DataFrame
        The cells table; ``ok`` rows with a finite ``measure`` are drawn.
    measure : str
        A measure column of the cells table, e.g. ``"rms_deg"``.
    styles : mapping of str to Style
        Every method and its style.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    ok = cells[(cells["status"] == "ok") & np.isfinite(cells[measure].astype(float))]
    clusters = list(dict.fromkeys(ok["cluster"]))
    ncols = min(len(clusters), 3)
    nrows = -(-len(clusters) // ncols)
    row = {m: i for i, m in enumerate(styles)}
    fig, axes = _grid(nrows, ncols, 0.14 * len(styles) + 0.9)
    for n, (ax, cl) in enumerate(zip(axes.flat, clusters)):
        g = ok[ok["cluster"] == cl]
        methods = [m for m in styles if m in set(g["method"])]
        data = [g.loc[g["method"] == m, measure].astype(float).to_numpy() for m in methods]
        _box_rows(ax, data, [row[m] for m in methods], [styles[m] for m in methods])
        ax.set_yticks(range(len(styles)), [s.code for s in styles.values()])
        ax.set_ylim(len(styles) - 0.5, -0.5)
        ax.tick_params(axis="y", labelleft=n % ncols == 0)
        ax.set(title=f"cluster {cl}", xlabel=axis_label(measure))
        if n % ncols == 0:
            ax.set_ylabel("method")
    for ax in axes.flat[len(clusters) :]:
        ax.set_visible(False)
    save(fig, path)
    return (
        f"{axis_label(measure)} of every cell by method (rows; codes: the methods key), one facet "
        "per cluster (each box: the trials of that cluster; points: the cells)."
    )


def _box_rows(
    ax: plt.Axes, data: Sequence[np.ndarray], rows: Sequence[int], styles: Sequence[Style]
) -> None:
    """Horizontal box plots, one per row, and every value as a point on its row.

    matplotlib's own statistics (:func:`matplotlib.cbook.boxplot_stats`: quartiles, median,
    whiskers at 1.5 IQR) drawn as a handful of collections, not ``Axes.boxplot``'s six
    artists per box and a line per method: with an experiment's 48 methods × 3 facets that
    was 1 000 artists and 2 s a figure. Fliers are not drawn apart (every point is).
    """
    from matplotlib.cbook import boxplot_stats
    from matplotlib.collections import LineCollection, PolyCollection

    half, cap = 0.3, 0.15
    Segment = list[tuple[float, float]]
    boxes: list[Segment] = []
    whiskers: list[Segment] = []
    medians: list[Segment] = []
    for st, row in zip(boxplot_stats(list(data), whis=1.5), rows):
        y = float(row)
        boxes.append(
            [(st["q1"], y - half), (st["q3"], y - half), (st["q3"], y + half), (st["q1"], y + half)]
        )
        medians.append([(st["med"], y - half), (st["med"], y + half)])
        whiskers += [
            [(st["whislo"], y), (st["q1"], y)],
            [(st["q3"], y), (st["whishi"], y)],
            [(st["whislo"], y - cap), (st["whislo"], y + cap)],
            [(st["whishi"], y - cap), (st["whishi"], y + cap)],
        ]
    colors = [s.color for s in styles]
    ax.add_collection(
        PolyCollection(boxes, facecolors=colors, edgecolors="k", linewidths=0.8, alpha=0.55)
    )
    ax.add_collection(LineCollection(whiskers, colors="k", linewidths=0.8))
    ax.add_collection(LineCollection(medians, colors=TRUTH, linewidths=1.2))
    for marker in dict.fromkeys(s.marker for s in styles):  # one scatter per marker shape
        mine = [i for i, s in enumerate(styles) if s.marker == marker]
        xs = np.concatenate([data[i] for i in mine])
        ys = np.concatenate([np.full(len(data[i]), rows[i]) for i in mine])
        edge = [styles[i].color for i in mine for _ in range(len(data[i]))]
        ax.scatter(
            xs, ys, s=2.5**2, marker=marker, facecolors="none", edgecolors=edge, linewidths=1.0
        )
    ax.autoscale_view()


def methods_key(styles: Mapping[str, Style], path: Path) -> str:
    """Draw the key shared by the all-methods figures: each method's code, marker and full label.

    Parameters
    ----------
    styles : mapping of str to Style
        Every method, in the plan's order, and its style.
    path : Path
        Where to save the PNG (the PDF beside it).

    Returns
    -------
    str
        The figure's caption.
    """
    fig = plt.figure(figsize=(WIDTH_IN, 0.2))
    _key(fig, styles, truth=False, lines=False)
    save(fig, path)
    return (
        "Key of the all-methods figures: each method's code, marker and colour, and its full "
        "label (prefilter/estimator with every parameter the experiment wrote)."
    )


def joint_angles(
    time_s: np.ndarray,
    angles: Mapping[str, tuple[np.ndarray, np.ndarray]],
    sequence: str,
    title: str,
    path: Path,
    styles: Mapping[str, Style] | None = None,
) -> str:
    """Draw the true and estimated Cardan angles of a joint: one row per method, one column per angle.

    Parameters
    ----------
    time_s : ndarray, shape (T,)
        Frame times, s.
    angles : mapping of str to tuple of ndarray
        Method → ``(true_deg, est_deg)``, each (T, 3) Cardan angles in degrees
        (:func:`~segpose.report.joints.joint_series`).
    sequence : str
        The Cardan sequence (3 letters), labelling the columns.
    title : str
        The joint and trial, starting the caption.
    path : Path
        Where to save the PNG (the PDF beside it).
    styles : mapping of str to Style, optional
        The methods' styles (default: :func:`method_styles` of ``angles``' methods).

    Returns
    -------
    str
        The figure's caption.
    """
    styles = {m: s for m, s in (styles or method_styles(list(angles))).items() if m in angles}
    fig, axes = _grid(len(styles), 3, 1.2, sharex=True, sharey="col")
    for i, (m, st) in enumerate(styles.items()):
        true, est = angles[m]
        for j in range(3):
            axes[i, j].plot(time_s, true[:, j], color=TRUTH, lw=1.2)
            axes[i, j].plot(time_s, est[:, j], color=st.color, ls="--", lw=0.9)
        axes[i, 0].set_ylabel(f"{st.code} (deg)")
    for j in range(3):
        axes[0, j].set_title(f"{sequence[j]} angle")
        axes[-1, j].set_xlabel(axis_label("time_s"))
    _key(fig, styles)
    save(fig, path)
    return (
        f"{title}: the three Cardan angles ({sequence}) of the joint rotation R_proximalᵀ·R_distal, "
        "true (black, from the bone-pose truth) and from each method's estimated bone poses "
        "(dashed), one row per method."
    )

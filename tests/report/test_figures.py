"""The report's figures: which are drawn, how (small multiples, distinct styles, units), in which files."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from figure_data import swing_series
from matplotlib.collections import PathCollection
from PIL import Image

from segpose.errors import ExperimentError
from segpose.plan import parse_experiment
from segpose.report import figures as F
from segpose.report.figure_sets import default_methods, figure_comparisons

EXPERIMENT = """
[experiment]
name = "figs"
seed = 3

[[dataset]]
plugin = "pendulum"
params = { duration_s = 8.0, seed = [1, 2] }
clusters = ["static", "appendage"]

[[prefilter]]
plugin = "none"
[[prefilter]]
plugin = "kalman"
params = { order = 2, equivalent_cutoff_hz = 6.0 }
[[prefilter]]
plugin = "kalman"
params = { order = 2, equivalent_cutoff_hz = 12.0 }
[[prefilter]]
plugin = "butterworth"
params = { cutoff_hz = 6.0, order = 2 }

[[estimator]]
plugin = "pct"
[[estimator]]
plugin = "svd"
"""


def _plan(report: str = "") -> dict:
    exp = parse_experiment(EXPERIMENT + report, "figs.toml")
    return {
        "prefilters": [
            {"plugin": s.plugin, "label": s.label, "params": s.params} for s in exp.prefilters
        ],
        "estimators": [
            {"plugin": s.plugin, "label": s.label, "params": s.params} for s in exp.estimators
        ],
        "methods": exp.methods,
        "report": exp.report,
    }


def _cells(plan: dict) -> pd.DataFrame:
    rows = [
        {"trial_id": t, "trial": t, "cluster": c, "unit": f"{t}/{c}", "method": m, "status": "ok"}
        for t in ("tr1", "tr2")
        for c in ("static", "appendage")
        for m in plan["methods"]
    ]
    return pd.DataFrame(rows)


def test_default_figures_are_the_first_estimator_with_the_first_of_each_prefilter_plugin() -> None:
    plan = _plan()
    assert default_methods(plan) == [
        "none/pct",
        "kalman[equivalent_cutoff_hz=6]/pct",
        "butterworth/pct",  # 6 Hz, order 2: the defaults, so the identifier shows none
    ]
    comps = figure_comparisons(plan, _cells(plan))
    assert [c["unit"] for c in comps] == ["tr1/static", "tr1/appendage"]
    assert all(c["methods"] == default_methods(plan) for c in comps)
    plan["report"]["clusters"] = ["appendage"]
    assert [c["unit"] for c in figure_comparisons(plan, _cells(plan))] == ["tr1/appendage"]


def test_declared_figures_choose_methods_cluster_trial_and_kinds() -> None:
    plan = _plan(
        """
[report]
figures = [
  { methods = ["none/svd", "kalman[equivalent_cutoff_hz=12]/svd"], cluster = "static", trial = "tr2", kinds = ["angles", "frequencies"] },
  { methods = ["none/pct", "none/svd"] },
]
"""
    )
    comps = figure_comparisons(plan, _cells(plan))
    assert comps[0] == {
        "methods": ["none/svd", "kalman[equivalent_cutoff_hz=12]/svd"],
        "unit": "tr2/static",
        "kinds": ["angles", "frequencies"],
        "title": "",
    }
    assert [c["unit"] for c in comps[1:]] == ["tr1/static", "tr1/appendage"]
    assert len(comps[1]["kinds"]) == 7


@pytest.mark.parametrize(
    ("report", "key", "words"),
    [
        ('figures = [{ methods = ["kalman/pct"] }]', "report.figures[0].methods", "not a method"),
        (
            'figures = [{ methods = ["none/pct"], kinds = ["violin"] }]',
            "report.figures[0].kinds",
            "violin",
        ),
        (
            'figures = [{ methods = ["none/pct"], cluster = 3 }]',
            "report.figures[0].cluster",
            "string",
        ),
        ('figures = [{ cluster = "static" }]', "report.figures[0].methods", "required"),
        (
            'figures = [{ methods = ["none/pct"], colour = "red" }]',
            "report.figures[0].colour",
            "unknown",
        ),
        ('figures = { methods = ["none/pct"] }', "report.figures", "list"),
        ('columns = ["rms_deg", "rms"]', "report.columns", "'rms'"),
        ('tables = { cells = ["rms_deg"] }', "report.tables.cells", "unknown table"),
        (
            'tables = { comparisons = ["significant"] }',
            "report.tables.comparisons",
            "'significant'",
        ),
        ('trial = ""', "report.trial", "non-empty"),
    ],
)
def test_bad_report_options_name_the_key(report: str, key: str, words: str) -> None:
    with pytest.raises(ExperimentError, match=r"figs\.toml") as err:
        parse_experiment(EXPERIMENT + "\n[report]\n" + report + "\n", "figs.toml")
    assert f"figs.toml: {key}:" in str(err.value) and words in str(err.value)


def test_report_columns_are_the_methods_table_columns() -> None:
    plan = _plan('\n[report]\ncolumns = ["method", "rms_deg", "cells"]\n')
    assert plan["report"]["tables"] == {"methods": ["method", "rms_deg", "cells"]}
    assert "columns" not in plan["report"]


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[plt.Figure]:
    """Figures passed to ``save``, kept open for inspection (files still written)."""
    figs: list[plt.Figure] = []

    def keep(fig: plt.Figure, path: Path) -> None:
        fig.savefig(path, dpi=F.DPI)
        fig.savefig(path.with_suffix(".pdf"))
        figs.append(fig)

    monkeypatch.setattr(F, "save", keep)
    yield figs
    plt.close("all")


def _data_lines(ax: plt.Axes) -> list:
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


@pytest.mark.parametrize(
    "kind", ["angles", "amplitudes", "e_percent", "frequencies", "backbone", "pose_errors"]
)
def test_comparison_figures_are_small_multiples_with_distinct_styles(
    kind: str, drawn: list[plt.Figure], tmp_path: Path
) -> None:
    series, apexes = swing_series(3)
    styles = F.method_styles(list(series), {m: m + "[x=1]" for m in series})
    assert len({(s.color, s.marker, s.linestyle) for s in styles.values()}) == 3
    assert len({s.color for s in styles.values()}) == 3
    draw = {
        "angles": lambda p: F.angles(series, apexes, styles, "u", p),
        "amplitudes": lambda p: F.amplitudes(apexes, styles, "u", p),
        "e_percent": lambda p: F.e_percent(apexes, styles, "u", p),
        "frequencies": lambda p: F.frequencies(apexes, styles, "u", p),
        "backbone": lambda p: F.backbones(apexes, styles, "u", p),
        "pose_errors": lambda p: F.pose_errors(series, styles, "u", p),
    }
    caption = draw[kind](tmp_path / f"{kind}.png")
    assert caption and (tmp_path / f"{kind}.pdf").stat().st_size > 0
    (fig,) = drawn
    for ax in fig.axes:
        colors = {ln.get_color() for ln in _data_lines(ax)} - {"k"}
        assert len(colors) <= 1, (kind, ax.get_title(), colors)  # one method per panel
        if ax.get_visible() and _data_lines(ax):
            assert ax.get_ylabel() or ax.get_shared_y_axes().get_siblings(ax)
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any(lab.startswith("A: p0/e[x=1]") for lab in labels)
    xlabels = ({ax.get_xlabel() for ax in fig.axes} | {fig.get_supxlabel()}) - {""}
    assert xlabels and all("(" in x or "number" in x for x in xlabels), xlabels


def test_png_is_300_dpi_and_a_pdf_is_beside_it(tmp_path: Path) -> None:
    series, apexes = swing_series(2)
    F.closeup(series, apexes, F.method_styles(list(series)), "u", tmp_path / "c.png")
    dpi = Image.open(tmp_path / "c.png").info["dpi"]
    assert dpi == pytest.approx((300, 300), abs=0.5)
    assert (tmp_path / "c.pdf").read_bytes().startswith(b"%PDF")


def test_by_method_is_faceted_by_cluster(drawn: list[plt.Figure], tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    cells = pd.DataFrame(
        [
            {
                "status": "ok",
                "cluster": c,
                "method": m,
                "rms_deg": rng.random() * (j + 1),
                "unit": f"t{t}/{c}",
            }
            for j, c in enumerate(("static", "appendage", "all"))
            for m in ("a/x", "b/x", "c/x")
            for t in range(4)
            if not (c == "all" and m == "b/x")  # a method missing from one cluster
        ]
    )
    styles = F.method_styles(["a/x", "b/x", "c/x"])
    F.measure_by_method(cells, "rms_deg", styles, tmp_path / "b.png")
    (fig,) = drawn
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["cluster static", "cluster appendage", "cluster all"]
    for n, (ax, c) in enumerate(zip(axes, ("static", "appendage", "all"))):
        # methods are rows, at the same height in every facet, labelled in the first only
        assert list(ax.get_yticks()) == [0, 1, 2]
        shown = [t.get_text() for t in ax.get_yticklabels() if t.get_visible()]
        assert shown == (["A", "B", "C"] if n == 0 else [])
        assert ax.get_xlabel() == "angle RMS error (°)"
        g = cells[cells.cluster == c]
        points = np.concatenate(
            [
                pc.get_offsets()
                for pc in ax.collections
                if len(pc.get_offsets()) and isinstance(pc, PathCollection)
            ]
        )
        for row, m in enumerate(("a/x", "b/x", "c/x")):
            want = np.sort(g.loc[g.method == m, "rms_deg"].to_numpy())
            assert np.allclose(
                np.sort(points[points[:, 1] == row, 0]), want
            )  # every cell, on its row
            # the box: matplotlib's quartiles of the row's values (the polygon's x extent)
            if len(want):
                (box,) = [
                    p
                    for p in ax.collections[0].get_paths()
                    if np.isclose(p.vertices[:, 1].min() + p.vertices[:, 1].max(), 2 * row)
                ]
                q1, q3 = np.percentile(want, [25, 75])
                assert np.allclose([box.vertices[:, 0].min(), box.vertices[:, 0].max()], [q1, q3])
        top = g["rms_deg"].max()
        assert ax.get_xlim()[1] >= top and ax.get_xlim()[1] < 2 * top + 0.5
    assert not fig.legends  # the key is its own figure (methods_key)


def test_extreme_bins_keep_each_bins_largest_magnitude_with_its_sign() -> None:
    rng = np.random.default_rng(4)
    values = rng.normal(size=(3, 1003))
    values[1, 500] = -40.0  # a single-frame spike must survive the decimation
    values[2, :10] = np.nan
    shown, edges = F.extreme_bins(values, 100)
    assert shown.shape == (3, 100) and edges[0] == 0 and edges[-1] == 1003
    for b in range(100):
        chunk = values[:, edges[b] : edges[b + 1]]
        for r in range(3):
            finite = chunk[r][np.isfinite(chunk[r])]
            if finite.size:
                assert shown[r, b] == finite[np.argmax(np.abs(finite))]
            else:
                assert np.isnan(shown[r, b])
    assert shown[1].min() == -40.0
    # fewer frames than bins: every frame is its own bin
    few, edges = F.extreme_bins(values[:, :7], 100)
    assert np.array_equal(few, values[:, :7], equal_nan=True) and len(edges) == 8


def test_overview_has_one_row_per_method(drawn: list[plt.Figure], tmp_path: Path) -> None:
    series, _ = swing_series(5)
    styles = F.method_styles(list(series))
    F.overview(series, styles, "u", tmp_path / "o.png")
    (fig,) = drawn
    heat = next(ax for ax in fig.axes if ax.get_images())
    (image,) = heat.get_images()
    shown = np.ma.filled(image.get_array(), np.nan)
    err = np.stack([s["est_deg"] - s["true_deg"] for s in series.values()])
    assert shown.shape == (5, min(F.OVERVIEW_BINS, err.shape[1]))
    assert np.allclose(shown, F.extreme_bins(err, F.OVERVIEW_BINS)[0], equal_nan=True)
    assert [t.get_text() for t in heat.get_yticklabels()] == ["A", "B", "C", "D", "E"]
    # the angle error is diverging about 0, clipped at the 99th percentile of |error|
    lo, hi = image.get_clim()
    assert lo == -hi and hi == pytest.approx(np.percentile(np.abs(err), 99))
    rms_ax = next(ax for ax in fig.axes if ax is not heat and ax.get_xlabel() == "RMS (deg)")
    rms = [ln.get_xdata()[0] for ln in rms_ax.get_lines()]
    assert np.allclose(rms, np.sqrt((err**2).mean(axis=1)))
    assert not fig.legends  # the key is its own figure (methods_key)


def test_overview_of_pose_errors_is_sequential_from_zero(
    drawn: list[plt.Figure], tmp_path: Path
) -> None:
    series, _ = swing_series(3)
    for s in series.values():
        del s["est_deg"]
    F.overview(series, F.method_styles(list(series)), "u", tmp_path / "o.png")
    (image,) = next(ax for ax in drawn[0].axes if ax.get_images()).get_images()
    assert image.get_clim()[0] == 0.0


def test_methods_key_maps_every_code_to_its_full_label(
    drawn: list[plt.Figure], tmp_path: Path
) -> None:
    labels = {f"p{i}/e": f"p{i}[cutoff_hz={i}]/e" for i in range(30)}
    styles = F.method_styles(list(labels), labels)
    F.methods_key(styles, tmp_path / "k.png")
    (fig,) = drawn
    (legend,) = fig.legends
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts == [f"{s.code}: {labels[m]}" for m, s in styles.items()]
    assert texts[26].startswith("AA: ")

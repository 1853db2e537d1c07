"""A figure's PNG is its PDF rasterized (report.raster), inside the box matplotlib would crop to.

The references are matplotlib's own: its Agg rendering of the same figure (the PNG must
show the same picture) and ``Figure.get_tightbbox`` (the box ``figures.tight_box`` finds
without measuring every tick again must hold all of it, and little more).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pypdfium2 as pdfium
import pytest
from figure_data import panels_figure, swing_series
from PIL import Image

from segpose.report import figures as F
from segpose.report.raster import POINTS_PER_INCH, rasterize


def _gray(image: Image.Image) -> np.ndarray:
    return np.asarray(image.convert("L"), dtype=float) / 255.0


def test_the_png_is_the_pdf_rasterized_at_300_dpi(tmp_path: Path) -> None:
    path = tmp_path / "f.png"
    F.save(panels_figure("panel θₑ − θₘ", key=True), path)
    pdf = path.with_suffix(".pdf")
    with Image.open(path) as png:
        assert png.mode == "RGB" and png.info["dpi"] == pytest.approx((300, 300), abs=0.5)
        pixels = np.asarray(png)
    document = pdfium.PdfDocument(pdf)
    width_pt, height_pt = document[0].get_size()
    document.close()
    scale = F.DPI / POINTS_PER_INCH
    assert abs(pixels.shape[1] - width_pt * scale) <= 1
    assert abs(pixels.shape[0] - height_pt * scale) <= 1
    # the same PDF gives the same pixels again (the serial and parallel reports' files agree)
    again = rasterize(pdf, tmp_path / "again.png", F.DPI)
    assert np.array_equal(again, pixels)


def test_the_rasterized_png_shows_what_matplotlib_draws(tmp_path: Path) -> None:
    """Against matplotlib's Agg rendering of the same figure, same box, same dpi: the two
    anti-aliasers differ at the edges of lines and glyphs, not in what is drawn."""
    path = tmp_path / "f.png"
    fig = panels_figure("panel θₑ − θₘ", key=True)
    fig.get_layout_engine().execute(fig)
    box = F.tight_box(fig).padded(plt.rcParams["savefig.pad_inches"])
    fig.set_layout_engine("none")
    fig.savefig(tmp_path / "agg.png", dpi=F.DPI, bbox_inches=box)
    fig.savefig(path.with_suffix(".pdf"), bbox_inches=box)
    plt.close(fig)
    rasterize(path.with_suffix(".pdf"), path, F.DPI)
    with Image.open(path) as ours, Image.open(tmp_path / "agg.png") as agg:
        h, w = min(ours.height, agg.height), min(ours.width, agg.width)
        a, b = _gray(ours)[:h, :w], _gray(agg)[:h, :w]
    ink_a, ink_b = a < 0.5, b < 0.5
    assert ink_a.sum() == pytest.approx(ink_b.sum(), rel=0.15)  # as much ink
    # in the same places, at 1/4 of the resolution (the anti-aliasers differ on edges)
    small_a, small_b = _quarter(a), _quarter(b)
    alike = np.corrcoef(small_a.ravel(), small_b.ravel())[0, 1]
    assert alike > 0.9  # 0.93 measured; 0.32 with the Agg image moved by 5 px
    # a page drawn elsewhere fails: the Agg image moved by 5 px (at 1/4) is far less alike
    moved = np.corrcoef(small_a.ravel(), np.roll(small_b, 5, axis=1).ravel())[0, 1]
    assert moved < alike - 0.3


def _quarter(gray: np.ndarray) -> np.ndarray:
    h, w = (gray.shape[0] // 4) * 4, (gray.shape[1] // 4) * 4
    return gray[:h, :w].reshape(h // 4, 4, w // 4, 4).mean(axis=(1, 3))


def _apexes_series() -> tuple[dict, dict, dict]:
    series, apexes = swing_series(4)
    return series, apexes, F.method_styles(list(series), {m: m + "[cutoff_hz=6]" for m in series})


def _cells() -> pd.DataFrame:
    rng = np.random.default_rng(2)
    return pd.DataFrame(
        [
            {
                "status": "ok",
                "cluster": c,
                "method": m,
                "rms_deg": rng.random(),
                "unit": f"t{t}/{c}",
            }
            for c in ("static", "appendage")
            for m in ("p0/e", "p1/e", "p2/e", "p3/e")
            for t in range(3)
        ]
    )


_KINDS: dict[str, Callable[[Path], object]] = {
    "angles": lambda p: F.angles(*_apexes_series(), "u", p),
    "closeup": lambda p: F.closeup(*_apexes_series(), "u", p),
    "amplitudes": lambda p: F.amplitudes(*_apexes_series()[1:], "u", p),
    "e_percent": lambda p: F.e_percent(*_apexes_series()[1:], "u", p),
    "frequencies": lambda p: F.frequencies(*_apexes_series()[1:], "u", p),
    "backbone": lambda p: F.backbones(*_apexes_series()[1:], "u", p),
    "pose_errors": lambda p: F.pose_errors(_apexes_series()[0], _apexes_series()[2], "u", p),
    "overview": lambda p: F.overview(_apexes_series()[0], _apexes_series()[2], "u", p),
    "by_method": lambda p: F.measure_by_method(_cells(), "rms_deg", _apexes_series()[2], p),
    "methods_key": lambda p: F.methods_key(_apexes_series()[2], p),
}


@pytest.mark.parametrize("kind", sorted(_KINDS))
def test_the_tight_box_holds_all_that_is_drawn_and_little_else(
    kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    boxes: list[tuple[np.ndarray, np.ndarray]] = []

    def measure(fig: plt.Figure, path: Path) -> None:
        engine = fig.get_layout_engine()
        if engine is not None:
            engine.execute(fig)
        boxes.append((F.tight_box(fig).get_points(), fig.get_tightbbox().get_points()))
        plt.close(fig)

    monkeypatch.setattr(F, "save", measure)
    _KINDS[kind](tmp_path / f"{kind}.png")
    ((ours, matplotlibs),) = boxes
    hair = 1.0 / POINTS_PER_INCH  # 1 pt
    assert np.all(ours[0] <= matplotlibs[0] + hair) and np.all(ours[1] >= matplotlibs[1] - hair)
    # and at most a margin of 7 pt more (where no tick or label reaches the layout's pad)
    assert np.all(np.abs(ours - matplotlibs) <= 0.1), (ours, matplotlibs)  # inches

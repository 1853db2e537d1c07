"""The figures' cut-down DejaVu Sans: the same pixels as the whole font, TrueType in the PDF."""

from __future__ import annotations

import itertools
import re
import string
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from fontTools.ttLib import TTFont
from matplotlib import font_manager

from segpose.report import figures as F  # noqa: F401  (installs the figures' font)
from segpose.report import fonts

TEXT = "Angle θₑ − θₘ (deg) ±0.5° ▲▼○ Rᵀ µ×√ [cutoff_hz=20]/pct@rest, E% at k=3"


def _pixels(family: list[str], text: str, width_in: float) -> np.ndarray:
    with plt.rc_context({"font.family": family}):
        fig = plt.figure(figsize=(width_in, 0.3), dpi=100)
        fig.text(0.0005, 0.3, text, fontsize=9)
        fig.canvas.draw()
        pixels = np.asarray(fig.canvas.buffer_rgba()).copy()  # type: ignore[attr-defined]
        plt.close(fig)
    return pixels


def _render(family: list[str], text: str, path: Path) -> np.ndarray:
    with plt.rc_context({"font.family": family}):
        fig = plt.figure(figsize=(6, 0.6))
        fig.text(0.01, 0.3, text, fontsize=9)
        fig.savefig(path, dpi=300)
        fig.savefig(path.with_suffix(".pdf"))
        plt.close(fig)
    return plt.imread(path)


def test_the_figures_use_the_cut_down_font_first() -> None:
    assert plt.rcParams["font.family"][0] == fonts.FAMILY
    path = font_manager.findfont(fonts.FAMILY, fallback_to_default=False)
    assert Path(path).name.startswith("DejaVuSans-figures-")


def test_the_cut_down_font_draws_the_same_pixels_as_dejavu_sans(tmp_path: Path) -> None:
    cut = _render([fonts.FAMILY, "sans-serif"], TEXT, tmp_path / "cut.png")
    whole = _render(["DejaVu Sans"], TEXT, tmp_path / "whole.png")
    assert cut.shape == whole.shape and np.array_equal(cut, whole)


def test_every_pair_of_characters_kerns_and_ligates_as_in_dejavu_sans() -> None:
    """The GPOS table is dropped: the "kern" table must give the same kerning, and GSUB the
    same ligatures ("ff", "fi"), for every pair of the characters figures are written in."""
    chars = string.ascii_letters + string.digits + "()[]{}.,;:-_=+/@%&'θμ−°±×–"
    pairs = [a + b for a, b in itertools.product(chars, repeat=2)]
    for i in range(0, len(pairs), 1200):
        line = " ".join(pairs[i : i + 1200])
        cut = _pixels([fonts.FAMILY, "sans-serif"], line, 80)
        whole = _pixels(["DejaVu Sans"], line, 80)
        assert np.array_equal(cut, whole), pairs[i : i + 1200]


def test_a_character_outside_its_blocks_falls_back_to_the_whole_font(tmp_path: Path) -> None:
    text = "Жук " + TEXT  # Cyrillic: not in the blocks kept, in DejaVu Sans
    cut = _render([fonts.FAMILY, "sans-serif"], text, tmp_path / "cut.png")
    whole = _render(["DejaVu Sans"], text, tmp_path / "whole.png")
    assert np.array_equal(cut, whole)
    # both fonts embedded, as TrueType: the cut one and, for Ж, у, к, the whole one
    pdf = (tmp_path / "cut.pdf").read_bytes()
    assert pdf.count(b"/FontFile2") >= 2 and b"/Subtype /Type3" not in pdf


def test_the_pdf_embeds_truetype_not_type3(tmp_path: Path) -> None:
    _render([fonts.FAMILY, "sans-serif"], TEXT, tmp_path / "t.png")
    pdf = (tmp_path / "t.pdf").read_bytes()
    assert b"/Subtype /Type3" not in pdf
    assert b"/CIDFontType2" in pdf and b"/FontFile2" in pdf  # TrueType outlines embedded
    assert set(re.findall(rb"/BaseFont /[A-Z]{6}\+(\w+)", pdf)) == {b"DejaVuSans"}


def test_the_cut_down_font_keeps_its_blocks_and_drops_the_layout_tables() -> None:
    path = fonts.figure_font()
    assert path is not None
    cut, whole = TTFont(path), TTFont(font_manager.findfont("DejaVu Sans"))
    kept = set(cut.getBestCmap())
    wanted = {u for lo, hi in fonts.BLOCKS for u in range(lo, hi + 1)}
    assert kept == wanted & set(whole.getBestCmap())
    assert "GPOS" not in cut and {"GSUB", "kern"} <= set(cut.keys())
    assert cut["maxp"].numGlyphs < whole["maxp"].numGlyphs / 3
    # same advance widths and outlines for what is kept
    cmap_cut, cmap_whole = cut.getBestCmap(), whole.getBestCmap()
    for ch in "Aθ−°▲ᵀ":
        g1, g2 = cmap_cut[ord(ch)], cmap_whole[ord(ch)]
        assert cut["hmtx"][g1] == whole["hmtx"][g2]
        c1 = cut["glyf"][g1].getCoordinates(cut["glyf"])[0]
        c2 = whole["glyf"][g2].getCoordinates(whole["glyf"])[0]
        assert list(c1) == list(c2)


def test_a_font_that_cannot_be_built_leaves_the_whole_font(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import matplotlib

    monkeypatch.setattr(matplotlib, "get_cachedir", lambda: str(tmp_path))

    def refuse(source: str, target: Path) -> None:
        raise OSError("read-only cache")

    monkeypatch.setattr(fonts, "_build", refuse)
    with pytest.warns(UserWarning, match="uncut.*read-only cache"):
        assert fonts.figure_font() is None
    with plt.rc_context():
        plt.rcParams["font.family"] = ["sans-serif"]
        with pytest.warns(UserWarning):
            fonts.use_figure_font()
        assert plt.rcParams["font.family"] == ["sans-serif"]


def test_the_font_is_built_once_into_the_cache(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import matplotlib

    monkeypatch.setattr(matplotlib, "get_cachedir", lambda: str(tmp_path))
    built: list[Path] = []
    real = fonts._build

    def counting(source: str, target: Path) -> None:
        built.append(target)
        real(source, target)

    monkeypatch.setattr(fonts, "_build", counting)
    first = fonts.figure_font()
    second = fonts.figure_font()
    assert first == second and first is not None and first.is_file()
    assert built == [first] and first.parent == tmp_path / "segpose"
    assert not list(first.parent.glob("*.tmp*"))  # the atomic write left no temporary file

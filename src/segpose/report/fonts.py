"""The figures' font: DejaVu Sans cut down to the scripts a figure uses, still TrueType in the PDF.

Every figure's PDF embeds its font as TrueType (``pdf.fonttype`` 42: text stays text, and
manuscript systems such as ScholarOne refuse the Type 3 fonts that matplotlib writes by
default). To embed it, matplotlib subsets the font file with fontTools for each PDF; on
the whole of DejaVu Sans (756 kB, 6 000 glyphs and their positioning table) that takes
about 0.23 s a PDF, a third of a small figure's time. Cut down once to the blocks below
(about 1 200 glyphs, without the GPOS table) the same subsetting takes about 0.04 s.

The cut-down font has the same outlines, metrics, kerning (``kern``), ligatures (GSUB) and
hinting as DejaVu Sans, so figures look the same to the pixel; it is registered as the family
:data:`FAMILY` (DejaVu's licence lets a modified copy be used under another name), ahead
of the sans-serif family in ``font.family``, and a character outside its blocks falls back
to the full DejaVu Sans (matplotlib's per-glyph font fallback). It is built into
matplotlib's cache folder the first time, keyed by the source font and fontTools'
version; if it cannot be built, the figures use DejaVu Sans itself, only slower.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
from pathlib import Path

#: The family name the cut-down font is registered under.
FAMILY = "DejaVu Sans segpose figures"
#: The Unicode blocks kept: Latin (with Latin-1 and Extended-A/B), IPA and spacing modifiers
#: (ᵀ is in Phonetic Extensions), Greek, general punctuation, super- and subscripts,
#: letterlike symbols, number forms, arrows, mathematical operators, miscellaneous
#: technical, box drawing and geometric shapes (the figures' ▲ ▼ ○).
BLOCKS: tuple[tuple[int, int], ...] = (
    (0x0020, 0x02FF),
    (0x0370, 0x03FF),
    (0x1D00, 0x1DBF),
    (0x2000, 0x23FF),
    (0x2500, 0x25FF),
)
_SOURCE = "DejaVu Sans"
#: Changed whenever :func:`_build` changes, so that a font built the old way is rebuilt.
_RECIPE = 3


def _build(source: str, target: Path) -> None:
    """Write the cut-down copy of ``source`` to ``target`` (atomically: another process may
    build the same file at the same time)."""
    from fontTools import subset

    options = subset.Options()
    # GSUB kept with every feature and the glyphs it reaches: matplotlib's text layout
    # applies the ligatures ("ff", "fi"). GPOS dropped (most of the subsetting's time): the
    # "kern" table, kept, gives the same kerning (tests/report/test_fonts.py draws every
    # pair of the figures' characters both ways, pixel for pixel).
    options.layout_features = ["*"]
    options.legacy_kern = True
    options.drop_tables += ["GPOS", "MATH", "FFTM"]
    options.name_IDs = ["*"]
    options.name_languages = ["*"]
    options.glyph_names = True
    options.notdef_outline = True
    font = subset.load_font(source, options)
    subsetter = subset.Subsetter(options)
    subsetter.populate(unicodes=[u for lo, hi in BLOCKS for u in range(lo, hi + 1)])
    subsetter.subset(font)
    names = font["name"]
    for record in list(names.names):
        if record.nameID in (1, 4, 16):  # family, full name, typographic family
            names.setName(FAMILY, record.nameID, record.platformID, record.platEncID, record.langID)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(suffix=".ttf", dir=target.parent)
    os.close(handle)
    try:
        font.save(tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def figure_font() -> Path | None:
    """Build (once) and register the cut-down font; its file, or None if it cannot be had.

    Returns
    -------
    Path or None
        The font file in matplotlib's cache folder, registered with matplotlib's font
        manager as :data:`FAMILY`; None (with a warning) if DejaVu Sans or fontTools is
        missing or the file cannot be written.
    """
    import fontTools
    import matplotlib
    from matplotlib import font_manager

    try:
        source = font_manager.findfont(_SOURCE, fallback_to_default=False)
        st = os.stat(source)
        key = hashlib.sha256(
            f"{source}|{st.st_size}|{st.st_mtime_ns}|{fontTools.version}|{BLOCKS}|{_RECIPE}".encode()
        ).hexdigest()[:16]
        target = Path(matplotlib.get_cachedir()) / "segpose" / f"DejaVuSans-figures-{key}.ttf"
        if not target.is_file():
            _build(source, target)
        font_manager.fontManager.addfont(str(target))
    except Exception as exc:  # a slower figure, never a failed one
        warnings.warn(f"segpose: the figures use DejaVu Sans uncut ({exc})", stacklevel=2)
        return None
    return target


def use_figure_font() -> None:
    """Make the cut-down font the figures' first family, the sans-serif one its fallback.

    ``font.family = [FAMILY, "sans-serif"]``: matplotlib falls back glyph by glyph along
    the family list (a generic family stands for one font only, the first of
    ``font.sans-serif`` found: DejaVu Sans).
    """
    import matplotlib.pyplot as plt

    if figure_font() is not None:
        plt.rcParams["font.family"] = [FAMILY, "sans-serif"]

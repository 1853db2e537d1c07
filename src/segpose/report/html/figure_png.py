"""The page's copy of each static figure: half resolution, 128 colours, base64.

:func:`segpose.report.figures.save` hands the pixels it has just rasterized for the 300 dpi
PNG to :func:`remember`, so that the page does not decode the PNG file again (decoding
is most of the cost of the page's figures). The page takes a figure's remembered copy
only while the file on disk is the one it was made from (same size and modification
time); any other PNG of ``figures/`` is read from its file. Both ways give the same
bytes: a PNG is lossless, so the pixels decoded from the file are the rendered ones.
"""

from __future__ import annotations

import base64
import io
from pathlib import Path
from typing import Any

#: Absolute PNG path → ((size, mtime_ns) of the file, its page copy): filled by
#: :func:`remember` (in the drawing process), emptied by :func:`take`.
_REMEMBERED: dict[str, tuple[tuple[int, int], str]] = {}


def page_png(image: Any) -> str:
    """One figure as the page embeds it, base64.

    Half the PNG's resolution (150 dpi of 300, about 1070 px wide) in a 128-colour
    palette, about a sixth of the file's bytes; the full 300 dpi PNG and the PDF stay in
    ``figures/``.

    Parameters
    ----------
    image : PIL.Image.Image
        The 300 dpi figure (RGBA or RGB).

    Returns
    -------
    str
        The base64 of the reduced PNG.
    """
    from PIL import Image

    small = image.reduce(2).convert("RGB").quantize(128, method=Image.Quantize.FASTOCTREE)
    buf = io.BytesIO()
    small.save(buf, "PNG")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _stamp(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


def remember(path: Path, pixels: Any) -> None:
    """Keep the page copy of the PNG just written at ``path`` from its rendered pixels.

    Parameters
    ----------
    path : Path
        The PNG file, already written.
    pixels : array-like
        Its pixels, ``(height, width, 3 or 4)`` uint8 (RGB or RGBA).
    """
    from PIL import Image

    image = Image.fromarray(pixels)
    with Image.open(path) as written:  # the header only: the pixels must be the file's image
        if written.size != image.size or written.mode != image.mode:
            return
    _REMEMBERED[str(path.resolve())] = (_stamp(path), page_png(image))


def handed_over(path: Path) -> dict[str, tuple[tuple[int, int], str]]:
    """The copy remembered for ``path`` (taken out), to send from a drawing process.

    Parameters
    ----------
    path : Path
        The PNG file.

    Returns
    -------
    dict
        Empty, or ``{absolute path: (stamp, copy)}`` for :func:`receive`.
    """
    key = str(path.resolve())
    return {key: _REMEMBERED.pop(key)} if key in _REMEMBERED else {}


def receive(entries: dict[str, tuple[tuple[int, int], str]]) -> None:
    """Add copies made in a drawing process (:func:`handed_over`) to this process's.

    Parameters
    ----------
    entries : dict
        PNG path → ((size, mtime_ns) of the file when copied, the copy's base64).
    """
    _REMEMBERED.update(entries)


def take(path: Path) -> str:
    """Return the page copy of the PNG at ``path``.

    The remembered copy if the file is unchanged since it was drawn, else one made from the
    file.

    Parameters
    ----------
    path : Path
        A PNG of ``figures/``.

    Returns
    -------
    str
        The base64 of the reduced PNG (:func:`page_png`).
    """
    from PIL import Image

    kept = _REMEMBERED.pop(str(path.resolve()), None)
    if kept is not None and kept[0] == _stamp(path):
        return kept[1]
    with Image.open(path) as im:
        return page_png(im)

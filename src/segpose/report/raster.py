"""A figure's PNG: its PDF rasterized by PDFium (pypdfium2), not drawn a second time.

matplotlib draws a figure once per file it saves, in Python, artist by artist: the
300 dpi PNG cost as much as the PDF beside it (issue 20, item 5: 9.8 s of the demo
report's 28.6 s of figures, serial). PDFium, the PDF engine of Chromium, rasterizes
the finished PDF in C: 0.9 s for the same 27 figures (``/tmp`` profile of
``build_report`` on the demo's output, this machine). The PNG is then the PDF's
picture by construction: the two files of a figure cannot differ in content.

Not thread-safe (PDFium is not): each drawing process rasterizes from one thread.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pypdfium2 as pdfium
from PIL import Image

#: PDF canvas units per inch (PDF 32000-1:2008, 8.3.2.3: the default user unit is 1/72 in).
POINTS_PER_INCH = 72.0


def rasterize(pdf: Path, png: Path, dpi: float) -> np.ndarray:
    """Write the first page of ``pdf`` as an RGB PNG at ``png``, ``dpi`` dots per inch.

    Parameters
    ----------
    pdf : Path
        A one-page PDF (a figure).
    png : Path
        The PNG to write (zlib level 1: 0.08 s against 0.12 s at Pillow's level 6 for a
        figure, the file 13 % larger; the PDF is the publication copy).
    dpi : float
        The resolution, also written in the PNG (``pHYs``).

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
        The pixels written, RGB on white.
    """
    document = pdfium.PdfDocument(pdf)
    try:
        page = document[0]
        bitmap = page.render(scale=dpi / POINTS_PER_INCH, rev_byteorder=True)
        pixels = np.array(bitmap.to_numpy())  # a copy: the bitmap's memory goes with it
    finally:
        document.close()
    Image.fromarray(pixels, "RGB").save(png, compress_level=1, dpi=(dpi, dpi))
    return pixels

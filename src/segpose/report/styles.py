"""How each method is drawn: its colour, marker, line style and short code.

Apart from :mod:`.figures` so that the process that plans the report's figures (which
methods, which styles) need not import matplotlib: only the drawing processes do.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .labels import short_name

#: Okabe & Ito (2008) colours, black (the truth's) left out, yellow last (least contrast).
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">")
LINESTYLES = ("-", "--", "-.", ":")


@dataclass(frozen=True)
class Style:
    """How one method is drawn.

    Parameters
    ----------
    color : str
        Line and marker colour.
    marker : str
        Matplotlib marker.
    linestyle : str
        Matplotlib line style.
    code : str
        The short code shown in panel titles (``"A"``).
    label : str
        The method's full display label, in the key.
    """

    color: str
    marker: str
    linestyle: str
    code: str
    label: str

    @property
    def title(self) -> str:
        """``code: plugin/plugin`` for a panel title (the key gives the parameters)."""
        return f"{self.code}: {short_name(self.label)}"


def method_styles(
    methods: Sequence[str], labels: Mapping[str, str] | None = None
) -> dict[str, Style]:
    """Give each method a distinct colour, marker, line style and code, in the order given.

    Parameters
    ----------
    methods : sequence of str
        The methods of one figure (their order decides their style and code).
    labels : mapping of str to str, optional
        Method → display label (default: the method itself).

    Returns
    -------
    dict of str to Style
        Colour ``i mod 7``, marker ``i mod 9`` and line style ``i mod 4`` of the i-th
        method: no two of the first 252 methods share all three; code A, B, ….
    """
    from .labels import method_codes

    codes = method_codes(methods)
    return {
        m: Style(
            PALETTE[i % len(PALETTE)],
            MARKERS[i % len(MARKERS)],
            LINESTYLES[i % len(LINESTYLES)],
            codes[m],
            (labels or {}).get(m, m),
        )
        for i, m in enumerate(dict.fromkeys(methods))
    }

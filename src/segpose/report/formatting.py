"""Tables as text: Markdown, LaTeX (booktabs, siunitx) and CSV, with one rule for numbers.

Rounding (what every Markdown and LaTeX table shows; the CSV files keep full precision):

- a count (an integer column, or a column named ``n``, ``n_*``, ``df1``, ``df2``,
  ``cells``, ``trials``) as an integer: ``4320``, not ``4320.0``;
- a p-value (``p``, ``p_*``) to 2 significant figures;
- any other number to 3 significant figures, in exponent form below 1e-3 and from 1e5;
- a mean ± SD (:func:`fmt_mean_sd`) with the SD to 2 significant figures and the mean to
  the SD's last decimal place: ``0.3174 ± 0.06623`` → ``0.317 ± 0.066``;
- NaN and inf as "–", booleans as yes/no.

Numeric columns are right-aligned in Markdown (``---:``); in LaTeX they are siunitx ``S``
columns whose ``table-format`` fits their values (decimal points aligned), and mean ± SD
columns are right-aligned ``r`` columns in math mode. LaTeX text is ASCII only: the minus
sign is ``-`` in numbers (typeset by siunitx or math mode) and ``\\textminus`` in text, and
the other non-ASCII characters of labels and captions become LaTeX commands.

Column headers: a measure's column is headed by its label in the catalogue of measures
(:func:`segpose.measures.label`: ``rms_deg`` → "angle RMS error (°)") in Markdown and
LaTeX; the CSV files keep the stored names.
"""

from __future__ import annotations

import math
import re
import unicodedata
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..measures import label

DASH = "–"
#: Column names holding counts, shown as integers.
COUNT_NAMES = frozenset({"n", "df1", "df2", "cells", "trials", "n_frames"})
#: Estimated text width of a LaTeX page, in characters of the body font (article, 10 pt).
PAGE_CHARS = 75
#: Lines of table body on a portrait page (\\small); tables with more rows are split.
PAGE_ROWS = 50
#: At most this many columns (key columns included) in one LaTeX table; wider ones are split.
MAX_TEX_COLUMNS = 8
#: Text columns wider than this many characters wrap in LaTeX (a ``p`` column).
WRAP_CHARS = 26
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$")
_PM = re.compile(r"^(?P<m>[-+]?[0-9.]+(?:e[-+]?\d+)?) ± (?P<s>[0-9.]+(?:e[-+]?\d+)?)$")


def fmt(v: Any) -> str:
    """Return the text of one value in running text (4 significant digits).

    Parameters
    ----------
    v : object
        A value: floats get 4 significant digits (3 in exponent form below 1e-3 or
        from 1e5), NaN and inf "–", booleans yes/no, anything else ``str``.

    Returns
    -------
    str
        The text, e.g. ``"0.7812"``.
    """
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        if not math.isfinite(float(v)):
            return DASH
        a = abs(float(v))
        return f"{v:.3g}" if a and (a < 1e-3 or a >= 1e5) else f"{v:.4g}"
    return str(v)


def fmt_sig(v: float, digits: int = 3) -> str:
    """Return a number rounded to ``digits`` significant figures, without trailing zeros lost.

    Parameters
    ----------
    v : float
        The number.
    digits : int, default 3
        Significant figures.

    Returns
    -------
    str
        ``"–"`` for NaN or inf; exponent form (``"1.2e-05"``) below 1e-3 and from 1e5;
        otherwise fixed-point with exactly ``digits`` significant figures
        (``0.0500`` stays ``"0.0500"``; ``1234.5`` at 3 is ``"1230"``).
    """
    if not math.isfinite(v):
        return DASH
    if v == 0:
        return "0"
    a = abs(v)
    if a < 1e-3 or a >= 1e5:
        return f"{v:.{digits - 1}e}"
    decimals = digits - 1 - math.floor(math.log10(a))
    r = round(v, decimals)
    if r != 0 and math.floor(math.log10(abs(r))) > math.floor(math.log10(a)):
        decimals -= 1  # 9.996 → 10.0, not 10.00
    return f"{r:.{max(decimals, 0)}f}" if decimals > 0 else f"{round(v, decimals):.0f}"


def fmt_mean_sd(mean: float, sd: float) -> str:
    """Return ``mean ± SD`` with the SD to 2 significant figures and the mean to its precision.

    Parameters
    ----------
    mean : float
        The mean.
    sd : float
        The standard deviation (≥ 0).

    Returns
    -------
    str
        E.g. ``fmt_mean_sd(0.3174, 0.06623) == "0.317 ± 0.066"``; the mean alone (3
        significant figures) when the SD is not finite or 0; ``"–"`` when the mean is
        not finite.
    """
    if not math.isfinite(mean):
        return DASH
    if not math.isfinite(sd) or sd <= 0:
        return fmt_sig(mean)
    decimals = 1 - math.floor(math.log10(sd))
    s = round(sd, decimals)
    if math.floor(math.log10(s)) > math.floor(math.log10(sd)):
        decimals -= 1  # 0.0996 → 0.10, not 0.100
        s = round(sd, decimals)
    d = max(decimals, 0)
    return f"{round(mean, decimals):.{d}f} ± {s:.{d}f}"


def is_count(name: str, values: pd.Series) -> bool:
    """Whether a column holds counts (shown as integers).

    Parameters
    ----------
    name : str
        The column's name.
    values : pandas.Series
        Its values.

    Returns
    -------
    bool
        True for an integer column, or a numeric column named as a count (``n``,
        ``n_*``, ``df1``, ``df2``, ``cells``, ``trials``) whose finite values are all
        integral.
    """
    if pd.api.types.is_bool_dtype(values) or not pd.api.types.is_numeric_dtype(values):
        return False
    if pd.api.types.is_integer_dtype(values):
        return True
    v = values.to_numpy(float)
    v = v[np.isfinite(v)]
    named = name in COUNT_NAMES or name.startswith("n_")
    return named and bool(np.all(v == np.round(v)))


def _is_p(name: str) -> bool:
    return name == "p" or name.startswith("p_") or name.startswith("p (")


def _all_text(s: pd.Series, pattern: re.Pattern[str]) -> bool:
    """Whether every value is a string matching ``pattern`` or the dash of a missing value."""
    return bool(len(s)) and bool(
        s.map(lambda v: isinstance(v, str) and (v == DASH or bool(pattern.match(v)))).all()
    )


def column_kinds(df: pd.DataFrame) -> list[str]:
    """Return the kind of each column: ``count``, ``number``, ``p``, ``pm``, ``numtext`` or ``text``.

    Parameters
    ----------
    df : pandas.DataFrame
        The table.

    Returns
    -------
    list of str
        One kind per column: ``pm`` for a text column of :func:`fmt_mean_sd` values
        (or "–"), ``numtext`` for a text column of numbers written as they are to be
        shown (e.g. a paper's values, never rounded), ``count`` / ``p`` / ``number``
        for numeric columns (booleans are ``text``).
    """
    kinds = []
    for c in df.columns:
        s = df[c]
        # (a column of another dtype than object holds no Python bool: not looked at per value)
        if pd.api.types.is_bool_dtype(s) or (
            s.dtype == object and s.map(lambda v: isinstance(v, bool | np.bool_)).all()
        ):
            kinds.append("text")
        elif pd.api.types.is_numeric_dtype(s):
            kinds.append("count" if is_count(str(c), s) else "p" if _is_p(str(c)) else "number")
        elif _all_text(s, _PM):
            kinds.append("pm" if s.map(lambda v: v != DASH).any() else "text")
        elif _all_text(s, _NUMBER) and s.map(lambda v: v != DASH).any():
            kinds.append("numtext")
        else:
            kinds.append("text")
    return kinds


def format_cell(v: Any, kind: str) -> str:
    """Return the text of one value of a column of the given kind (the rounding rule above).

    Parameters
    ----------
    v : object
        The value.
    kind : str
        Its column's kind (:func:`column_kinds`).

    Returns
    -------
    str
        The text shown in Markdown and LaTeX.
    """
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float | np.floating) and not math.isfinite(float(v))):
        return DASH
    if kind == "count" and isinstance(v, int | float | np.integer | np.floating):
        return str(round(float(v)))
    if kind in ("number", "p") and isinstance(v, int | float | np.integer | np.floating):
        if isinstance(v, int | np.integer):
            return str(int(v))
        return fmt_sig(float(v), 2 if kind == "p" else 3)
    return str(v)


def to_markdown(df: pd.DataFrame) -> str:
    """Format ``df`` as a GitHub Markdown table (no index), numeric columns right-aligned.

    Parameters
    ----------
    df : pandas.DataFrame
        The table; values are rounded as the module's rule says.

    Returns
    -------
    str
        The Markdown lines (header, separator, one line per row; ``|`` in cells
        escaped), ending with a newline.
    """
    kinds = column_kinds(df)
    cols = [label(str(c)) for c in df.columns]
    align = ["---:" if k != "text" else "---" for k in kinds]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(align) + "|"]
    for row in df.itertuples(index=False):
        cells = (format_cell(v, k).replace("|", "\\|") for v, k in zip(row, kinds))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: Non-ASCII characters of labels and captions, as LaTeX (text mode).
_TEX_CHARS = {
    "−": r"\textminus{}",
    "–": "--",
    "—": "---",
    "±": r"\ensuremath{\pm}",
    "×": r"\ensuremath{\times}",
    "·": r"\ensuremath{\cdot}",
    "→": r"\ensuremath{\rightarrow}",
    "←": r"\ensuremath{\leftarrow}",
    "≈": r"\ensuremath{\approx}",
    "≤": r"\ensuremath{\leq}",
    "≥": r"\ensuremath{\geq}",
    "≠": r"\ensuremath{\neq}",
    "°": r"\ensuremath{^\circ}",
    "²": r"\ensuremath{^2}",
    "³": r"\ensuremath{^3}",
    "ᵀ": r"\ensuremath{^{\mathsf{T}}}",
    "µ": r"\ensuremath{\mu}",
    "θ": r"\ensuremath{\theta}",
    "ω": r"\ensuremath{\omega}",
    "σ": r"\ensuremath{\sigma}",
    "α": r"\ensuremath{\alpha}",
    "β": r"\ensuremath{\beta}",
    "Δ": r"\ensuremath{\Delta}",
    "○": r"\ensuremath{\circ}",
    "▲": r"\ensuremath{\blacktriangle}",
    "▼": r"\ensuremath{\blacktriangledown}",
    "“": "``",
    "”": "''",
    "‘": "`",
    "’": "'",
}


_TEX_SPECIALS = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
}


def tex_text(s: str) -> str:
    """Escape text for LaTeX and make it ASCII (pdflatex reads no U+2212, θ, ...).

    Parameters
    ----------
    s : str
        The text.

    Returns
    -------
    str
        The LaTeX specials escaped, the characters of ``_TEX_CHARS`` as commands,
        accented letters as their base letter, any other non-ASCII character as ``?``.
    """
    out = []
    for ch in s:
        if ch in _TEX_SPECIALS:
            out.append(_TEX_SPECIALS[ch])
        elif ord(ch) < 128:
            out.append(ch)
        elif ch in _TEX_CHARS:
            out.append(_TEX_CHARS[ch])
        elif unicodedata.combining(ch):
            continue  # an accent on the previous character (ω̄ → ω)
        else:
            base = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
            out.append(base or "?")
    return "".join(out)


def _siunitx_format(texts: Sequence[str]) -> str:
    """The ``table-format`` fitting numbers as written (sign, digits, decimals, exponent)."""
    sign = ints = decs = exp = 0
    exp_sign = False
    for t in texts:
        m = re.fullmatch(r"([-+]?)(\d*)(?:\.(\d*))?(?:e([-+]?)(\d+))?", t)
        if not m:
            continue
        sign |= bool(m.group(1))
        ints, decs = max(ints, len(m.group(2))), max(decs, len(m.group(3) or ""))
        if m.group(5):
            exp, exp_sign = (
                max(exp, len(m.group(5).lstrip("0") or "0")),
                exp_sign or m.group(4) == "-",
            )
    spec = (
        f"{'-' if sign else ''}{max(ints, 1)}.{decs}"
        if decs
        else f"{'-' if sign else ''}{max(ints, 1)}"
    )
    if exp:
        spec += f"e{'-' if exp_sign else ''}{exp}"
    return spec


_S_KINDS = ("count", "number", "p", "numtext")


def _tex_cell(text: str, kind: str, wrap: bool = False) -> str:
    if text == DASH:
        return "{--}" if kind in _S_KINDS else "--"
    if wrap:  # labels have no spaces: let them break after , / [ =
        return re.sub(
            r"([,/\[=])", r"\1\\allowbreak{}", tex_text(text).replace("\\_", "\\_\\allowbreak{}")
        )
    if kind in _S_KINDS:
        return (
            text
            if re.fullmatch(r"[-+]?\d*\.?\d*(e[-+]?\d+)?", text)
            else "{" + tex_text(text) + "}"
        )
    if kind == "pm":
        m = _PM.match(text)
        return rf"${m['m']} \pm {m['s']}$" if m else tex_text(text)
    return tex_text(text)


def _tex_widths(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[int]:
    """Each column's widest cell, in characters."""
    widths = [len(h) for h in header]
    for row in body:
        widths = [max(w, len(c)) for w, c in zip(widths, row)]
    return widths


def row_chunks(first: Sequence[Any], size: int) -> list[list[int]]:
    """Cut row indices into chunks of at most ``size``, preferably where ``first`` changes.

    Parameters
    ----------
    first : sequence
        The first key column's values (e.g. the trial/cluster of each row).
    size : int
        Most rows of a chunk (≥ 1).

    Returns
    -------
    list of list of int
        Consecutive row indices; runs of equal ``first`` values stay together unless
        a run alone is longer than ``size``.
    """
    runs: list[list[int]] = []
    for i, v in enumerate(first):
        if runs and first[runs[-1][0]] == v:
            runs[-1].append(i)
        else:
            runs.append([i])
    chunks: list[list[int]] = []
    for run in runs:
        for j in range(0, len(run), size):
            piece = run[j : j + size]
            if chunks and len(chunks[-1]) + len(piece) <= size:
                chunks[-1].extend(piece)
            else:
                chunks.append(list(piece))
    return chunks or [[]]


def _tex_tables(df: pd.DataFrame) -> list[tuple[list[str], bool]]:
    """The tabulars of one column group (booktabs, siunitx), cut by rows to fit a page.

    Each is ``(lines, landscape)``: resized (``\\resizebox``) or turned only when too wide.
    """
    kinds = column_kinds(df)
    texts = [[format_cell(v, k) for v, k in zip(row, kinds)] for row in df.itertuples(index=False)]
    heads = [label(str(c)) for c in df.columns]
    widths = _tex_widths(heads, texts)
    wrap = [k == "text" and w > WRAP_CHARS for k, w in zip(kinds, widths)]
    spec = []
    for j, k in enumerate(kinds):
        if wrap[j]:
            spec.append(rf">{{\raggedright\arraybackslash}}p{{{0.55 * WRAP_CHARS:.1f}em}}")
        elif k in _S_KINDS:
            spec.append(f"S[table-format={_siunitx_format([r[j] for r in texts])}]")
        else:
            spec.append("r" if k == "pm" else "l")
    header = [
        "{" + tex_text(h) + "}" if k in _S_KINDS else tex_text(h) for h, k in zip(heads, kinds)
    ]
    body = [
        " & ".join(_tex_cell(t, k, w) for t, k, w in zip(r, kinds, wrap)) + r" \\" for r in texts
    ]
    width = sum(min(w, WRAP_CHARS) if f else w for w, f in zip(widths, wrap)) + 2.4 * len(widths)
    landscape = width > 1.15 * PAGE_CHARS  # a landscape page is about 1.45 page widths wide
    lines_per_row = 2 if any(wrap) else 1  # a wrapped label mostly takes two lines
    budget = max((PAGE_ROWS * 2 // 3 if landscape else PAGE_ROWS) // lines_per_row, 1)
    out = []
    for rows in row_chunks(list(df.iloc[:, 0]) if len(df) else [], budget):
        tabular = [
            rf"\begin{{tabular}}{{{''.join(spec)}}}",
            r"\toprule",
            " & ".join(header) + r" \\",
            r"\midrule",
            *(body[i] for i in rows),
            r"\bottomrule",
            r"\end{tabular}",
        ]
        if width > PAGE_CHARS * (1.45 if landscape else 1.0):
            tabular = [r"\resizebox{\linewidth}{!}{%", *tabular, "}"]
        out.append((tabular, landscape))
    return out


def _tex_environment(
    tabular: list[str], landscape: bool, caption: str, label: str, continued: bool = False
) -> str:
    lines = [r"\begin{table}[htbp]", r"\centering", r"\small"]
    if continued:  # the caption package: a later part keeps the first part's number
        lines.append(r"\ContinuedFloat")
    if caption:
        lines.append(rf"\caption{{{tex_text(caption)}}}")
    if label:
        lines.append(rf"\label{{{label}}}")
    lines += [*tabular, r"\end{table}"]
    if landscape:
        lines = [r"\begin{landscape}", *lines, r"\end{landscape}"]
    return "\n".join(lines)


def column_groups(
    columns: Sequence[str], keys: Sequence[str], max_columns: int = MAX_TEX_COLUMNS
) -> list[list[str]]:
    """Split a table's columns into groups of at most ``max_columns``, each with the keys.

    Parameters
    ----------
    columns : sequence of str
        The table's columns, in order.
    keys : sequence of str
        The columns that identify a row (repeated in every group), e.g.
        ``("trial/cluster", "method")``; those missing from ``columns`` are ignored.
    max_columns : int, default :data:`MAX_TEX_COLUMNS`
        Most columns of one group, keys included.

    Returns
    -------
    list of list of str
        One group when everything fits; otherwise the non-key columns cut in order into
        balanced groups.
    """
    key = [c for c in keys if c in columns]
    rest = [c for c in columns if c not in key]
    room = max(max_columns - len(key), 1)
    if len(columns) <= max_columns or not rest:
        return [list(columns)]
    n = math.ceil(len(rest) / room)
    size = math.ceil(len(rest) / n)
    return [key + rest[i : i + size] for i in range(0, len(rest), size)]


def to_latex(df: pd.DataFrame, caption: str = "", label: str = "", keys: Sequence[str] = ()) -> str:
    """Format ``df`` as LaTeX ``table`` environments (booktabs, siunitx), text made ASCII.

    Parameters
    ----------
    df : pandas.DataFrame
        The table (values rounded as the module's rule says, no index).
    caption : str, default ""
        The table's caption, without a number (LaTeX numbers it); none if empty.
    label : str, default ""
        The ``\\label`` (e.g. ``tab:methods``); none if empty.
    keys : sequence of str, default ()
        Columns identifying a row; when given and the table has more than
        :data:`MAX_TEX_COLUMNS` columns it is split into several tables (see
        :func:`column_groups`), each repeating the keys. Any table taller than a page
        (:data:`PAGE_ROWS` lines) is also cut by rows (:func:`row_chunks`, at changes of
        its first column). The parts are captioned "(part i of n)", labelled
        ``<label>-i`` after the first, and keep the first part's number
        (``\\ContinuedFloat``, the caption package).

    Returns
    -------
    str
        The ``table`` environment(s), ending with a newline. Needs the packages
        booktabs, siunitx, caption (split tables), graphicx (``\\resizebox``, only where a table is wider
        than the page), pdflscape (``landscape``, only where much wider) and array
        (``>{\\raggedright}p{…}``: text columns wider than :data:`WRAP_CHARS`
        characters wrap at ``,``, ``/``, ``[``, ``=`` and ``_``).
    """
    groups = column_groups([str(c) for c in df.columns], keys) if keys else [list(df.columns)]
    tabulars = [t for cols in groups for t in _tex_tables(df[cols])]
    parts = []
    for i, (tabular, landscape) in enumerate(tabulars):
        cap, lab = caption, label
        if len(tabulars) > 1:
            cap = f"{caption.rstrip('.')} (part {i + 1} of {len(tabulars)})." if caption else ""
            lab = f"{label}-{i + 1}" if label and i else label
        parts.append(_tex_environment(tabular, landscape, cap, lab, continued=i > 0))
    return "\n\n".join(parts) + "\n"


#: The preamble of a document that compiles every table of ``tables/`` (``tables.tex``).
TEX_PREAMBLE = (
    r"\documentclass{article}",
    r"\usepackage[T1]{fontenc}",
    r"\usepackage[margin=2.5cm]{geometry}",
    r"\usepackage{array}",
    r"\usepackage{caption}",
    r"\usepackage{booktabs}",
    r"\usepackage{siunitx}",
    r"\usepackage{graphicx}",
    r"\usepackage{pdflscape}",
    r"\usepackage{amssymb}",
)


def write_tex_document(folder: Path, names: Sequence[str]) -> Path:
    """Write ``tables.tex``: a document that ``\\input``s every table written in ``folder``.

    Parameters
    ----------
    folder : Path
        The tables folder.
    names : sequence of str
        The tables' stems (``methods`` → ``\\input{methods.tex}``).

    Returns
    -------
    Path
        The document, compiled with ``pdflatex tables.tex`` in ``folder``.
    """
    lines = [*TEX_PREAMBLE, r"\begin{document}", *(rf"\input{{{n}.tex}}" for n in names)]
    path = folder / "tables.tex"
    path.write_text("\n".join([*lines, r"\end{document}", ""]), encoding="utf-8")
    return path


def write_tables(
    df: pd.DataFrame,
    folder: Path,
    name: str,
    caption: str,
    number: int | None = None,
    keys: Sequence[str] = (),
) -> None:
    """Write ``name.md``, ``name.tex`` and ``name.csv`` in ``folder``.

    Parameters
    ----------
    df : pandas.DataFrame
        The table.
    folder : Path
        The folder to write into (must exist).
    name : str
        The files' stem; the LaTeX label is ``tab:<name>``.
    caption : str
        The caption, without a number: above the Markdown table (after "Table N."
        when ``number`` is given) and in the LaTeX ``\\caption``.
    number : int, optional
        The table's number in the Markdown report.
    keys : sequence of str, default ()
        Row-identifying columns repeated when LaTeX splits a wide table (:func:`to_latex`).
    """
    md_caption = f"Table {number}. {caption}" if number is not None else caption
    (folder / f"{name}.md").write_text(f"{md_caption}\n\n" + to_markdown(df), encoding="utf-8")
    (folder / f"{name}.tex").write_text(
        to_latex(df, caption, f"tab:{name}", keys=keys), encoding="utf-8"
    )
    df.to_csv(folder / f"{name}.csv", index=False)

"""Tables for people: plain terminal, CSV, Markdown and LaTeX booktabs.

A table is a list of row dicts and a list of :class:`Column`. Fractions are shown as
percentages when the column says so (JSON always keeps plain fractions).

A paper table (``vlrc-eval table``) also passes ``marks`` (row index, column key) -> "best" |
"second" (bold / underlined in LaTeX, bold / italic in Markdown), a ``subheader`` (one cell per
column, the unit and arrow: a second header row in LaTeX, appended to the header elsewhere) and
``footnotes`` (lines under the table).
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    kind: str = "float"  # "float" | "pct" | "int" | "str"
    digits: int = 3
    wrap: int = 0  # terminal table: wrap longer text onto lines of this many characters


def signed_points(fraction: float, digits: int = 1) -> str:
    """A difference of fractions in percentage points with its sign, as printed: "+1.2",
    "-3.0", and "0.0" (never "-0.0" or "+0.0") when it rounds to zero."""
    value = round(100.0 * fraction, digits)
    if value == 0:
        return f"{0.0:.{digits}f}"
    return f"{value:+.{digits}f}"


def _unsigned_zero(text: str) -> str:
    """"-0.00" -> "0.00": a value that rounds to zero is printed without a sign."""
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def _cell(value: Any, col: Column) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and not math.isfinite(value):
        return "-"
    if col.kind == "str":
        return str(value)
    if col.kind == "int":
        return str(int(value))
    if col.kind == "pct":
        return _unsigned_zero(f"{100.0 * float(value):.{max(col.digits - 2, 1)}f}")
    return _unsigned_zero(f"{float(value):.{col.digits}f}")


def cell_text(value: Any, col: Column) -> str:
    """One value as the tables print it ("-" for undefined)."""
    return _cell(value, col)


def _grid(rows: Sequence[dict], columns: Sequence[Column]) -> list[list[str]]:
    return [[_cell(row.get(c.key), c) for c in columns] for row in rows]


def _headers(columns: Sequence[Column], subheader: Sequence[str] | None = None) -> list[str]:
    if subheader is not None:  # the subheader carries the unit
        return [" ".join(f"{c.header} {s}".split()) for c, s in zip(columns, subheader)]
    return [c.header + (" %" if c.kind == "pct" else "") for c in columns]


MARKUP = {"markdown": {"best": "**{}**", "second": "_{}_"},
          "latex": {"best": r"\textbf{{{}}}", "second": r"\underline{{{}}}"}}


def render_table(rows: Sequence[dict], columns: Sequence[Column], fmt: str = "table",
                 title: str | None = None,
                 marks: Mapping[tuple[int, str], str] | None = None,
                 subheader: Sequence[str] | None = None,
                 footnotes: Sequence[str] = ()) -> str:
    """Render rows as ``fmt`` in {"table", "csv", "markdown", "latex"}.

    marks: (row index, column key) -> "best" | "second", drawn in markdown and latex only.
    subheader: one cell per column (unit and arrow); footnotes: lines under the table
    (markdown, latex, table).
    """
    if fmt == "latex" and subheader is not None:
        headers = [c.header for c in columns]
    else:
        headers = _headers(columns, subheader)
    grid = _grid(rows, columns)
    markup = MARKUP.get(fmt)
    if marks and markup:
        for (i, key), mark in marks.items():
            j = next(k for k, c in enumerate(columns) if c.key == key)
            grid[i][j] = markup[mark].format(grid[i][j])
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([c.key for c in columns])
        for row in rows:
            writer.writerow(["" if row.get(c.key) is None else row.get(c.key) for c in columns])
        return buf.getvalue()
    if fmt == "markdown":
        lines = ["| " + " | ".join(headers) + " |",
                 "|" + "|".join(":---" if c.kind == "str" else "---:" for c in columns) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in grid]
        lines += [""] + [f"{note}  " for note in footnotes] if footnotes else []
        return "\n".join(lines) + "\n"
    if fmt == "latex":
        spec = "".join("l" if c.kind == "str" else "r" for c in columns)
        lines = [r"\begin{tabular}{" + spec + "}", r"\toprule",
                 " & ".join(latex_escape(h) for h in headers) + r" \\"]
        if subheader is not None:
            lines.append(" & ".join(latex_escape(h) for h in subheader) + r" \\")
        lines.append(r"\midrule")
        marked = set(marks or {}) if markup else set()
        keys = [c.key for c in columns]
        lines += [" & ".join(x if (i, keys[j]) in marked else latex_escape(x)
                             for j, x in enumerate(r)) + r" \\" for i, r in enumerate(grid)]
        lines += [r"\bottomrule", r"\end{tabular}"]
        lines += [r"\par\footnotesize " + latex_escape(n) for n in footnotes]
        return "\n".join(lines) + "\n"
    if any(c.wrap for c in columns):  # one table row may take several lines
        import textwrap

        lines_of = [[textwrap.wrap(x, c.wrap) or [""] if c.wrap else [x]
                     for x, c in zip(r, columns)] for r in grid]
        grid = [[cell[k] if k < len(cell) else "" for cell in row]
                for row in lines_of for k in range(max(len(cell) for cell in row))]
    widths = [max(len(h), *(len(r[i]) for r in grid)) if grid else len(h)
              for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) if col.kind == "str" else c.rjust(w)
                         for c, w, col in zip(cells, widths, columns)).rstrip()

    out = []
    if title:
        out.append(title)
    out.append(line(headers))
    out.append("  ".join("-" * w for w in widths))
    out += [line(r) for r in grid]
    out += list(footnotes)
    return "\n".join(out) + "\n"


LATEX_CHARS = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#",
               "$": r"\$", "{": r"\{", "}": r"\}", "↑": r"$\uparrow$", "↓": r"$\downarrow$",
               "δ": r"$\delta$"}


def latex_escape(text: str) -> str:
    """Text for a LaTeX cell: the special characters escaped, arrows and delta as math."""
    return "".join(LATEX_CHARS.get(ch, ch) for ch in text)

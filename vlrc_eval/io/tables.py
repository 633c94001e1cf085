"""Tables for people: plain terminal, CSV, Markdown and LaTeX booktabs.

A table is a list of row dicts and a list of :class:`Column`. Fractions are shown as
percentages when the column says so (JSON always keeps plain fractions).
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Any, Sequence


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    kind: str = "float"  # "float" | "pct" | "int" | "str"
    digits: int = 3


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
        return f"{100.0 * float(value):.{max(col.digits - 2, 1)}f}"
    return f"{float(value):.{col.digits}f}"


def _grid(rows: Sequence[dict], columns: Sequence[Column]) -> list[list[str]]:
    return [[_cell(row.get(c.key), c) for c in columns] for row in rows]


def _headers(columns: Sequence[Column]) -> list[str]:
    return [c.header + (" %" if c.kind == "pct" else "") for c in columns]


def render_table(rows: Sequence[dict], columns: Sequence[Column], fmt: str = "table",
                 title: str | None = None) -> str:
    """Render rows as ``fmt`` in {"table", "csv", "markdown", "latex"}."""
    headers = _headers(columns)
    grid = _grid(rows, columns)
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
        return "\n".join(lines) + "\n"
    if fmt == "latex":
        def esc(text: str) -> str:
            for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                         ("#", r"\#"), ("$", r"\$")):
                text = text.replace(a, b)
            return text
        spec = "".join("l" if c.kind == "str" else "r" for c in columns)
        lines = [r"\begin{tabular}{" + spec + "}", r"\toprule",
                 " & ".join(esc(h) for h in headers) + r" \\", r"\midrule"]
        lines += [" & ".join(esc(x) for x in r) + r" \\" for r in grid]
        lines += [r"\bottomrule", r"\end{tabular}"]
        return "\n".join(lines) + "\n"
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
    return "\n".join(out) + "\n"

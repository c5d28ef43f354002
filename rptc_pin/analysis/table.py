"""Tables whose columns never run together: widths from the content, long names elided with a legend.

The CLI's run table and report.md's tables are built here. A cell longer than its column's
``max_width`` is elided to ``head…`` plus a footnote mark (``[1]``), and the legend under the
table gives each mark's full text. Columns are separated by at least two spaces in text and by
``|`` in Markdown, so two neighbouring cells never read as one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Column", "escape_markdown", "markdown_table", "text_table"]


@dataclass(frozen=True, kw_only=True)
class Column:
    """One column: its header, ``"<"`` (left) or ``">"`` (right) alignment, and the longest cell
    [characters] shown whole (None: no limit); longer cells are elided and footnoted."""

    header: str
    align: str = "<"
    max_width: int | None = None


def _elide(rows: Sequence[Sequence[str]], columns: Sequence[Column]) -> tuple[list[list[str]], list[str]]:
    """The rows with every over-long cell elided and marked, and the legend lines (one per distinct text)."""
    marks: dict[str, str] = {}
    out = []
    for row in rows:
        cells = []
        for cell, col in zip(row, columns, strict=True):
            cell = str(cell)
            if col.max_width is not None and len(cell) > col.max_width:
                mark = marks.setdefault(cell, f"[{len(marks) + 1}]")
                keep = max(1, col.max_width - len(mark) - 1)
                cell = cell[:keep] + "…" + mark
            cells.append(cell)
        out.append(cells)
    legend = [f"{mark} {text}" for text, mark in marks.items()]
    return out, legend


def text_table(columns: Sequence[Column], rows: Sequence[Sequence[str]], *, gap: int = 2) -> list[str]:
    """The table as text lines: header, rule, rows, then the legend of elided cells (if any)."""
    body, legend = _elide(rows, columns)
    widths = [max([len(c.header)] + [len(r[i]) for r in body]) for i, c in enumerate(columns)]
    sep = " " * gap

    def line(cells: Sequence[str]) -> str:
        return sep.join(f"{cell:{col.align}{w}}" for cell, col, w in zip(cells, columns, widths, strict=True)).rstrip()

    hdr = line([c.header for c in columns])
    out = [hdr, "-" * len(hdr), *(line(r) for r in body)]
    return out + legend


def escape_markdown(text: object) -> str:
    """Text from a user (a label, a joint name, a description) as plain Markdown text: raw HTML
    and Markdown syntax escaped, ``|`` (a table cell's end) and line breaks neutralised."""
    s = " ".join(str(text).split())  # newlines and tabs: one space
    s = s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    for ch in ("\\", "`", "*", "[", "]", "|", "#", "!"):
        s = s.replace(ch, "\\" + ch)
    return s.replace("\\\\", "\\\\", 1) if False else s


def markdown_table(columns: Sequence[Column], rows: Sequence[Sequence[str]]) -> list[str]:
    """The table as Markdown lines (``|`` between cells, so they never run together, whatever
    their width); elided cells are footnoted in a legend after a blank line. Cells are Markdown
    already (escape user text with :func:`escape_markdown` first)."""
    body, legend = _elide(rows, columns)

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(cells) + " |"

    out = [line([c.header for c in columns]), "|" + "---|" * len(columns), *(line(r) for r in body)]
    if legend:
        out += ["", *(f"{x}  " for x in legend)]
    return out

"""Plain-text tables for the command-line tools: one layout for run summaries, benches and metrics."""

from __future__ import annotations


def format_table(columns, rows, label_width: int | None = None, width: int = 10, indent: str = "",
                 units=None) -> str:
    """``columns``: header strings; ``units``: optionally one unit string per column, printed on a
    second header line; ``rows``: ``(label, cells)`` with cells already formatted as strings (None
    shows as ``-``), or ``(label, text)`` for a remark printed after the label. Labels
    left-aligned, cells right-aligned."""
    rows = [(str(label), cells if isinstance(cells, str) else ["-" if c is None else str(c) for c in cells])
            for label, cells in rows]
    lw = label_width if label_width is not None else max([len(r[0]) for r in rows] + [0]) + 2
    heads = [list(columns)] + ([list(units)] if units is not None else [])
    cells = [c for _, row in rows if not isinstance(row, str) for c in row]
    w = max([width] + [len(c) + 2 for head in heads for c in head] + [len(c) + 2 for c in cells])
    lines = [indent + " " * lw + "".join(f"{c:>{w}}" for c in head) for head in heads]
    for label, row in rows:
        if isinstance(row, str):
            lines.append(indent + f"{label:<{lw}}" + row)
        else:
            lines.append(indent + f"{label:<{lw}}" + "".join(f"{c:>{w}}" for c in row))
    return "\n".join(lines)

"""Plain-text tables for the command-line tools: one layout for run summaries, benches and metrics."""

from __future__ import annotations


def format_table(columns, rows, label_width: int | None = None, width: int = 10, indent: str = "") -> str:
    """``columns``: header strings; ``rows``: ``(label, [cell, ...])`` with cells already formatted
    as strings (None shows as ``-``). Labels left-aligned, cells right-aligned."""
    rows = [(str(label), ["-" if c is None else str(c) for c in cells]) for label, cells in rows]
    lw = label_width if label_width is not None else max([len(r[0]) for r in rows] + [0]) + 2
    w = max([width] + [len(c) + 2 for c in columns] + [len(c) + 2 for _, cells in rows for c in cells])
    lines = [indent + " " * lw + "".join(f"{c:>{w}}" for c in columns)]
    lines += [indent + f"{label:<{lw}}" + "".join(f"{c:>{w}}" for c in cells) for label, cells in rows]
    return "\n".join(lines)

"""Plain-text tables for the CLI."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from linkadapt.analysis import fmt


def fmt_value(v: Any) -> str:
    """A CLI table cell (scientific notation below 1e-3)."""
    return fmt(v, sci_below=1e-3, missing="none")


def key_value_table(d: Mapping[str, Any], title: str | None = None) -> str:
    width = max((len(k) for k in d), default=0)
    lines = [title] if title else []
    lines += [f"  {k.ljust(width)}  {fmt_value(v)}" for k, v in d.items()]
    return "\n".join(lines)


def table(rows: list[Mapping[str, Any]], columns: list[str]) -> str:
    cells = [[fmt_value(r.get(c, "")) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    head = "  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True)) for row in cells]
    return "\n".join([head, sep, *body])

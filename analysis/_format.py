"""The one number formatter of every table the toolkit writes (CLI, REPORT.md, judge, docs)."""

from __future__ import annotations

import math

import numpy as np


def fmt(value: object, digits: int = 4, *, decimals: int | None = None, missing: str = "-",
        sci_below: float | None = None) -> str:
    """``value`` as table text.

    None, NaN and ±inf give ``missing``; booleans "yes"/"no"; integers themselves. A float gets
    ``decimals`` fixed decimals when given, else ``digits`` significant digits (an integral
    value below 1e9 prints as an integer), and scientific notation with ``digits − 1`` decimals
    when its magnitude is below ``sci_below`` (zero excepted).
    """
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if value is None or type(value).__name__ == "NAType":  # pandas' NA (an Int64 gap)
        return missing
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if not math.isfinite(v):
            return missing
        if decimals is not None:
            return f"{v:.{decimals}f}"
        if v == 0.0:
            return "0"
        if sci_below is not None and abs(v) < sci_below:
            return f"{v:.{digits - 1}e}"
        if v.is_integer() and abs(v) < 1e9:
            return str(int(v))
        return f"{v:.{digits}g}"
    return str(value)

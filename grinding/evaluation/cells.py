"""A report's table cell: the one way the studies' markdown tables show a value."""

import math


def Cell(value, digits: int = 1) -> str:
    """``value`` as a table cell: to ``digits`` decimals, "—" for missing or non-finite, yes/no."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return "—" if value in (None, "") else str(value)
    return f"{x:.{digits}f}" if math.isfinite(x) else "—"

"""How notebooks print: one formatter, fixed precision, so stored outputs never drift.

``setup()`` is called once at the top of every notebook: it fixes NumPy and pandas
print options and the figure style. ``fmt`` formats one number with its unit.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from imubio import figures

#: Significant digits of every printed number.
DIGITS = 5


def setup() -> None:
    """Fix print options (NumPy, pandas) and the figure style for a notebook."""
    np.set_printoptions(precision=DIGITS, suppress=True, floatmode="maxprec", linewidth=100)
    pd.set_option("display.float_format", lambda v: f"{v:.{DIGITS}g}")
    pd.set_option("display.width", 120)
    pd.set_option("display.max_columns", 20)
    figures.apply_style()


def fmt(value: float, unit: str = "", digits: int = DIGITS) -> str:
    """One number with its unit, at fixed significant digits.

    Examples
    --------
    >>> fmt(0.000123456, "rad")
    '0.00012346 rad'
    >>> fmt(12.0, "°/s")
    '12 °/s'
    """
    text = f"{value:.{digits}g}"
    return f"{text} {unit}".rstrip()

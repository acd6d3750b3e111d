"""How the book and the command line write a number: one helper, three significant figures.

- :func:`sig`: a number to three significant figures, written out (no exponent from 0.001 up,
  thousands separated): ``20006.8 -> "20,000"``, ``89.43 -> "89.4"``, ``0.00794 -> "0.00794"``;
- :func:`mean_std`: ``mean ± std`` of values, both through :func:`sig`;
- :func:`styled`: a table (DataFrame) for the page: every float cell through :func:`sig`, the
  index hidden.

Every table and every glued sentence of the book writes its measured numbers with these, so
that one rule holds everywhere (the paper comparison table keeps the paper's printed digits for
the paper's own numbers). Counts (seeds, runs, cells) are integers and written as they are.
"""

from __future__ import annotations

import math
from typing import Iterable

DIGITS = 3
"""Significant figures of every measured number the book writes."""
NO_BREAK = "\u00a0"
"""Written after ``±``, so that a table cell breaks before ``± std``, never after the sign."""


def sig(value, digits: int = DIGITS) -> str:
    """``value`` to ``digits`` significant figures, written out: no exponent for a size of 0.001
    or more, thousands separated by commas, trailing zeros kept (``0.5 -> "0.500"``); below
    0.001 in size as ``3.10e-07``; ``"-"`` for NaN and None, ``"inf"``/``"-inf"`` for infinities.
    Integers (``int``) below ``10 ** digits`` are written whole."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    value_f = float(value)
    if value_f != value_f:
        return "-"
    if math.isinf(value_f):
        return "inf" if value_f > 0 else "-inf"
    if value_f == 0:
        return "0"
    if isinstance(value, int) and abs(value) < 10 ** digits:
        return str(value)
    exponent = int(math.floor(math.log10(abs(value_f))))
    if exponent < -3:
        return f"{value_f:.{digits - 1}e}"
    rounded = round(value_f, digits - 1 - exponent)
    if rounded != 0 and int(math.floor(math.log10(abs(rounded)))) > exponent:
        exponent += 1  # 999.6 rounds up to 1000: one decimal fewer
    decimals = max(digits - 1 - exponent, 0)
    return f"{rounded:,.{decimals}f}"


def signed(value, digits: int = DIGITS) -> str:
    """:func:`sig` with a sign in front of a positive value too (a difference: ``+436``)."""
    text = sig(value, digits)
    positive = value is not None and float(value) > 0
    return "+" + text if positive else text


def mean_std(values: Iterable[float], digits: int = DIGITS) -> str:
    """``mean ± std`` (population std) of the finite ``values``, through :func:`sig`; ``"-"``
    when there are none, the mean alone for one value."""
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not finite:
        return "-"
    mean = sum(finite) / len(finite)
    if len(finite) == 1:
        return sig(mean, digits)
    std = math.sqrt(sum((v - mean) ** 2 for v in finite) / len(finite))
    return f"{sig(mean, digits)} ±{NO_BREAK}{sig(std, digits)}"


def styled(frame, digits: int = DIGITS, index: bool = False):
    """``frame`` (a DataFrame) as a Styler for the page: every float cell through :func:`sig`,
    other cells as they are, the index hidden unless ``index``."""
    from numbers import Real

    def fmt(x):
        if isinstance(x, bool) or not isinstance(x, Real):
            return x
        return sig(x, digits)

    style = frame.style.format(fmt)
    return style if index else style.hide(axis="index")

"""Numbers from the panel, checked: Viser casts what a client sends to a widget's type but checks no range."""

from __future__ import annotations

import math
from typing import Union

#: Largest magnitude accepted from a panel number (the model schema's bound).
MAX_MAGNITUDE = 1e12

Number = Union[float, tuple[float, ...]]


class InputError(ValueError):
    """A value from the panel that the explorer does not accept (its message names the field)."""


def number(value: object, label: str, lo: float = -MAX_MAGNITUDE, hi: float = MAX_MAGNITUDE) -> Number:
    """``value`` (a number or a tuple of numbers from the panel) checked finite and within [lo, hi].

    Every number a callback reads from a widget goes through here; the error names the panel field.
    """
    values = value if isinstance(value, (tuple, list)) else (value,)
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{label}: not a number ({v!r})") from None
        if not math.isfinite(x) or not lo <= x <= hi:
            raise InputError(f"{label}: must be a finite number between {lo:g} and {hi:g}, got {v!r}")
        out.append(x)
    return tuple(out) if isinstance(value, (tuple, list)) else out[0]


def round_up(x: float) -> float:
    """The smallest of 1, 2, 2.5 or 5 times a power of ten that is at least ``x`` (> 0): a slider's
    range that ends at a round number.

    >>> round_up(4.99005), round_up(0.0312), round_up(1.0), round_up(7.2)
    (5.0, 0.05, 1.0, 10.0)
    """
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    power = 10.0 ** math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        value = float(f"{m * power:.12g}")
        if value >= x * (1 - 1e-12):
            return value
    return float(f"{10.0 * power:.12g}")  # pragma: no cover - 10 x power always fits

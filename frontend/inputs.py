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

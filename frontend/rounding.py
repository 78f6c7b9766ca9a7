"""The one rule by which numbers leave the explorer in text (links, downloaded JSON and CSV): at the
precision the panel shows them, never with rounding noise.

**The rule** (:func:`shown_values`): the numbers of one vector (a link's ``y``, a contact's position, a
CSV column) are rounded to :data:`DIGITS` significant digits *of the vector's largest magnitude* (a
scalar: of itself), and −0 becomes 0.  So ``1.9999999999999998`` (a basis change's rounding noise on 2)
is written ``2``, ``-50.000000000000014`` is ``-50``, and an entry that is rounding noise next to the
others (``1e-17`` beside ``50``) is ``0``; twelve digits are far more than any field, slider, plot or
table shows (3 to 4), and far fewer than the 15.9 a float carries, so a float's last bits (and the
engine's basis changes, a few ulps times a condition number) never reach a link.
:func:`number_text` writes the shortest text that reads back as the rounded number (``2``, not ``2.0``).

A **model file** (:func:`clean_json`) keeps what is not noise: a number is written rounded when it is
within rounding noise (:data:`NOISE_DIGITS` significant digits) of its 12-digit rounding, and exactly
otherwise, so a preset's √3/2 (−0.8660254037844386) stays as it is while −50.000000000000014 is −50.

Both are fixed points: written, read back and written again, a vector gives the same text (the
rounded numbers round to themselves, and the largest one keeps its decimal exponent).
"""

from __future__ import annotations

import json
import math
from typing import Any, Iterable

#: Significant digits (of a vector's largest magnitude) a number keeps in links and downloads.
DIGITS = 12
#: A model file's number within this many significant digits of its 12-digit rounding is that rounding.
NOISE_DIGITS = 15


def _places(largest: float, digits: int) -> int:
    """Decimal places that keep ``digits`` significant digits of ``largest`` (> 0), counted after
    rounding it (9.99999999999995 rounds to 10: one place fewer)."""
    exponent = int(f"{largest:.{digits - 1}e}".split("e")[1])
    return digits - 1 - exponent


def shown_values(values: Iterable[float], digits: int = DIGITS) -> tuple[float, ...]:
    """``values`` rounded by the module's rule: :data:`DIGITS` significant digits of the largest
    magnitude, −0 as 0 (non-finite numbers are kept as they are: nothing here writes them).

    >>> shown_values([-3.0, 1.9999999999999998, -3.0])
    (-3.0, 2.0, -3.0)
    >>> shown_values([50.0, -0.0, 1e-17, -50.000000000000014])
    (50.0, 0.0, 0.0, -50.0)
    >>> shown_values([1e-7, 3.0]), shown_values([0.1 + 0.2])
    ((1e-07, 3.0), (0.3,))
    """
    values = [float(v) for v in values]
    finite = [abs(v) for v in values if math.isfinite(v)]
    largest = max(finite, default=0.0)
    if largest == 0.0:
        return tuple(0.0 if v == 0 else v for v in values)
    places = _places(largest, digits)
    return tuple(round(v, places) + 0.0 if math.isfinite(v) else v for v in values)


def shown_value(x: float) -> float:
    """One number by the module's rule (:data:`DIGITS` significant digits, −0 as 0)."""
    return shown_values([x])[0]


def number_text(x: float) -> str:
    """The shortest text that reads back as ``x`` (already rounded: :func:`shown_values`), without a
    trailing ``.0``; 0 for ±0.

    >>> [number_text(v) for v in (2.0, -0.0, -0.25, 1e-07, 1e16, 123456.5)]
    ['2', '0', '-0.25', '1e-07', '1e+16', '123456.5']
    """
    x = float(x)
    if x == 0:
        return "0"
    text = repr(x)
    return text[:-2] if text.endswith(".0") else text


def vector_text(values: Iterable[float], sep: str = ",") -> str:
    """``values`` rounded (:func:`shown_values`) and written (:func:`number_text`), joined by ``sep``."""
    return sep.join(number_text(v) for v in shown_values(values))


def file_values(values: Iterable[float]) -> tuple[float, ...]:
    """A model file's numbers: each within rounding noise (:data:`NOISE_DIGITS`) of its 12-digit
    rounding (:func:`shown_values`) is that rounding, every other is kept exactly; −0 as 0.

    >>> file_values([-50.000000000000014, 1e-17, -0.8660254037844386])
    (-50.0, 0.0, -0.8660254037844386)
    """
    values = [float(v) for v in values]
    rounded, noise = shown_values(values), shown_values(values, NOISE_DIGITS)
    return tuple(r if r == n else v + 0.0 for v, r, n in zip(values, rounded, noise))


def clean_json(value: Any) -> Any:
    """A JSON value (a model) with its numbers as :func:`file_values` writes them: a list of numbers as
    one vector, every other number by itself; integers, booleans, strings and structure unchanged.

    >>> clean_json({"position": [-50.000000000000014, 1e-17, -0.0], "mass": 0.30000000000000004, "fixed": True})
    {'position': [-50.0, 0.0, 0.0], 'mass': 0.3, 'fixed': True}
    """
    if isinstance(value, dict):
        return {k: clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if value and all(_is_number(v) for v in value):
            rounded = file_values(value)
            return [v if isinstance(v, int) else r for v, r in zip(value, rounded)]
        return [clean_json(v) for v in value]
    if _is_number(value) and isinstance(value, float):
        return file_values([value])[0]
    return value


def json_bytes(value: Any) -> bytes:
    """A downloaded JSON file (a model): indented UTF-8 JSON of :func:`clean_json` of ``value``."""
    return json.dumps(clean_json(value), indent=2, ensure_ascii=False).encode("utf-8")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)

"""The Dynamics tab's plots and their CSV file: one quantity per chart and axis, each with its unit,
with signed tick labels, and the same series as text.

Pure Python over a :class:`~grasp_explorer.frontend.session.Session` and its transient (no viser):
:func:`charts` splits the series by quantity (contact normal forces; the object's translations and
its rotations; the joints' rotations and, when the model has prismatic joints, their translations);
:func:`axis_ticks` chooses a y axis's range, ticks and their labels (uPlot's own labels are drawn in
a fixed 50 px strip that cut off the minus sign of "-0.025": here the labels are written in Python,
with a true minus sign "−", and the strip is made wide enough for the widest, :func:`axis_size`);
:func:`series_csv` writes the time and every plotted series, with unit-bearing headers, bounded by
:data:`MAX_CSV_CELLS`.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from .rounding import number_text, shown_values
from .units import Units, joint_types, with_unit

#: A true minus sign (U+2212) for tick labels: as wide as a digit, and not lost as a hyphen.
MINUS = "−"
#: At most this many numbers in a CSV file (time included): a longer transient is thinned to every
#: k-th sample (the last one kept), and the panel says so.
MAX_CSV_CELLS = 400_000
#: The part of a tick step an axis's range extends beyond its first and last ticks.
TICK_MARGIN = 0.2
#: Nice tick steps (times a power of ten).
_STEPS = (1.0, 2.0, 2.5, 5.0, 10.0)
#: CSS pixels per character of a tick label at uPlot's 12 px axis font (the widest glyphs, digits and
#: "−", are about 6.7 px), and for the tick and the gap beside the labels.
CHAR_PX, AXIS_PAD_PX = 7.5, 22.0


@dataclass(frozen=True)
class Chart:
    """One chart: a title, the unit of its y axis (every series in it has that unit), its series' names
    and columns (one per series, one entry per sample)."""

    title: str
    quantity: str
    unit: str
    labels: tuple[str, ...]
    columns: tuple[np.ndarray, ...]

    @property
    def axis_label(self) -> str:
        return with_unit(self.quantity, self.unit)


def charts(session, run) -> list[Chart]:
    """The transient ``run``'s charts (see the module docstring); a chart without series is left out."""
    units = Units.of(session.system.units)
    tr = run.transient
    out = [Chart(with_unit("Contact normal forces", units.force), "normal force", units.force,
                 tuple(f"{n} f_n" for n in session.contact_names()),
                 tuple(np.asarray(run.normal_forces[:, i], float) for i in range(run.normal_forces.shape[1])))]
    motion = units.object_motion(session.planar)
    for what, unit in (("translation", units.length), ("rotation", "rad")):
        idx = [i for i, (_, u) in enumerate(motion) if (u == "rad") == (what == "rotation")
               and i < tr.du.shape[1]]
        if idx:
            out.append(Chart(with_unit(f"Object {what} Δu", unit), f"Δu {what}", unit,
                             tuple(motion[i][0] for i in idx), tuple(np.asarray(tr.du[:, i], float) for i in idx)))
    types = joint_types(session.drawn_model)
    for kind, unit in (("revolute", "rad"), ("prismatic", units.length)):
        idx = [i for i, t in enumerate(types) if t == kind and i < tr.dq.shape[1]]
        if idx:
            what = "rotation" if kind == "revolute" else "translation"
            names = [j["name"] for j in session.drawn_model.get("joints", [])]
            out.append(Chart(with_unit(f"Joint {what} Δq", unit), f"Δq {what}", unit,
                             tuple(f"Δq {names[i]}" for i in idx), tuple(np.asarray(tr.dq[:, i], float) for i in idx)))
    return [c for c in out if c.columns]


def _nice_step(raw: float) -> float:
    power = 10.0 ** math.floor(math.log10(raw))
    for m in _STEPS:
        if m * power >= raw * (1 - 1e-9):
            return float(f"{m * power:.12g}")
    return float(f"{10 * power:.12g}")  # pragma: no cover - 10 x power always fits


def tick_text(value: float, step: float) -> str:
    """A tick label: as many decimals as the step needs (a plain number while the step is at least
    1e-4 and the value below 1e6, else powers of ten), a true minus sign, never "−0".

    >>> [tick_text(v, 0.025) for v in (-0.05, -0.025, 0.0, 0.025)]
    ['−0.050', '−0.025', '0', '0.025']
    >>> tick_text(-2e-5, 1e-5), tick_text(3e6, 1e6)
    ('−2e−5', '3e6')
    """
    if abs(value) < 1e-9 * step:
        return "0"
    if step >= 1e-4 and abs(value) < 1e6:
        decimals = max(0, -math.floor(math.log10(step) + 1e-9))
        if round(step * 10 ** decimals, 6) % 1:  # 2.5 x 10^k: one more decimal
            decimals += 1
        text = f"{value:.{decimals}f}"
    else:
        mantissa, exponent = f"{value:.3e}".split("e")
        mantissa = mantissa.rstrip("0").rstrip(".")
        text = f"{mantissa}e{int(exponent)}"
    return text.replace("-", MINUS)


def axis_ticks(columns, target: int = 5) -> tuple[float, float, tuple[float, ...], tuple[str, ...]]:
    """A y axis for ``columns``: (lo, hi, ticks, labels).  The ticks hold every finite value, about
    ``target`` of them by a nice step (1, 2, 2.5 or 5 times a power of ten); the axis's range (lo, hi)
    is the first and last tick widened by :data:`TICK_MARGIN` of a step, so that their labels are not
    cut at the plot's edge.

    >>> lo, hi, ticks, labels = axis_ticks([np.array([-0.043, 0.041])])
    >>> ticks, labels
    ((-0.05, -0.025, 0.0, 0.025, 0.05), ('−0.050', '−0.025', '0', '0.025', '0.050'))
    >>> lo < ticks[0] and hi > ticks[-1]
    True
    """
    values = np.concatenate([np.asarray(c, float).ravel() for c in columns]) if len(columns) else np.zeros(0)
    values = values[np.isfinite(values)]
    lo, hi = (float(values.min()), float(values.max())) if values.size else (0.0, 0.0)
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi)) or hi == lo:  # a constant: a band around it
        half = max(abs(lo), 1.0) * 0.5 if lo == 0 else abs(lo) * 0.5
        lo, hi = lo - half, hi + half
    step = _nice_step((hi - lo) / max(target - 1, 1))
    first, last = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    ticks = tuple(float(f"{k * step:.12g}") + 0.0 for k in range(first, last + 1))
    margin = TICK_MARGIN * step
    return ticks[0] - margin, ticks[-1] + margin, ticks, tuple(tick_text(v, step) for v in ticks)


def axis_size(labels) -> float:
    """The CSS pixels a y axis needs for ``labels`` beside its ticks (uPlot's default is 50)."""
    return AXIS_PAD_PX + CHAR_PX * max((len(s) for s in labels), default=1)


def csv_cell(text: str) -> str:
    """A header cell from a model's names: one line, and not a spreadsheet formula (a leading ``= + - @``
    gets a ``'``)."""
    text = " ".join(str(text).split())
    return "'" + text if text[:1] in ("=", "+", "-", "@") else text


def series_csv(session, run) -> tuple[bytes, int, int]:
    """The CSV of ``run``: a header row (``time (s)``, then each chart's series as ``name (unit)``) and
    one row per sample, each column's numbers rounded as links are
    (:func:`~grasp_explorer.frontend.rounding.shown_values`).  Returns (bytes, rows written, every k-th
    sample): at most :data:`MAX_CSV_CELLS` numbers."""
    tr = run.transient
    header, columns = ["time (s)"], [np.asarray(tr.time, float)]
    for chart in charts(session, run):
        for label, col in zip(chart.labels, chart.columns):
            header.append(csv_cell(with_unit(label, chart.unit)))
            columns.append(col)
    n = columns[0].size
    every = max(1, math.ceil(n * len(columns) / MAX_CSV_CELLS))
    rows = list(range(0, n, every))
    if rows and rows[-1] != n - 1:
        rows.append(n - 1)
    texts = [[number_text(v) for v in shown_values(col[rows])] for col in columns]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    for k in range(len(rows)):
        writer.writerow([col[k] for col in texts])
    return out.getvalue().encode("utf-8"), len(rows), every

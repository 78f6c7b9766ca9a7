"""A sweep's result table in the explorer: reading an uploaded table, and colouring its points.

A table written by ``grasp-explorer sweep`` (:class:`grasp_explorer.sweeps.SweepTable`,
Parquet or CSV) is checked by :func:`read_table`.  :func:`colouring` gives every point a
colour by an output column: integer columns such as ``e`` get one colour per value,
booleans two, other numbers eight bins of a scale; grey: the point failed, or has no value.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np

from grasp_explorer.engine.errors import MAX_JSON_DEPTH, ModelError, error_text, json_depth
from grasp_explorer.engine.sweep import Sweep, setting_columns

from .inputs import InputError
from .text import md_text
from .uploads import nested_upload_text

if TYPE_CHECKING:  # pragma: no cover
    from grasp_explorer.sweeps import SweepTable

#: Most points a table may have in the explorer (each is a sphere in the scene).
MAX_POINTS = 20_000
#: Most cells (rows × columns) of an uploaded Parquet table (counted before it is decoded).
MAX_CELLS = 4_000_000
#: Colour bins of a continuous column.
BINS = 8
#: Integer columns with at most this many distinct values get one colour per value.
MAX_CATEGORIES = 12
GREY = (150, 150, 150)
#: Viridis (matplotlib's, at 0, 0.1, ..., 1): ordered, readable for colour-blind eyes.
VIRIDIS = np.array([(68, 1, 84), (72, 36, 117), (65, 68, 135), (53, 95, 141), (42, 120, 142), (33, 145, 140),
                    (34, 168, 132), (68, 191, 112), (122, 209, 81), (189, 223, 38), (253, 231, 37)], float)
#: The part of the scale used: its palest yellow is hard to see on the white panel.
SCALE_END = 0.9


def scale_colour(x: float) -> tuple[int, int, int]:
    """The colour at ``x`` in [0, 1] of the scale (viridis from 0 to SCALE_END)."""
    u = min(max(float(x), 0.0), 1.0) * SCALE_END * (len(VIRIDIS) - 1)
    i = min(int(u), len(VIRIDIS) - 2)
    c = VIRIDIS[i] + (u - i) * (VIRIDIS[i + 1] - VIRIDIS[i])
    return tuple(int(round(v)) for v in c)


def hex_colour(c: Sequence[float]) -> str:
    """``#rrggbb`` of an RGB colour."""
    return "#%02x%02x%02x" % tuple(int(v) for v in c)


def _swatch(c: Sequence[float], text: str = "") -> str:
    return f"<span style='color:{hex_colour(c)}; font-size:1.25em'>■</span>{(' ' + text) if text else ''}"


def _points(k: int) -> str:
    return f"{k} point" + ("" if k == 1 else "s")


def format_value(v: object) -> str:
    """A table value for the panel (booleans as true/false, floats to 4 digits)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.4g}"


# --------------------------------------------------------------------------------- the table
def describe_parameter(p: Any) -> str:
    """One sweep parameter in words."""
    def values(q: Any) -> str:
        if q.values is not None:
            return "values " + ", ".join(format_value(v) for v in q.values[:8]) + (" …" if len(q.values) > 8 else "")
        return f"[{format_value(q.range.min)}, {format_value(q.range.max)}]" + (" (log)" if q.range.scale == "log" else "")
    if p.kind == "contact_surface":
        return f"contact **{md_text(p.contact)}** over the object's surface"
    if p.kind == "contact_path":
        return f"contact **{md_text(p.contact)}** along a path of {len(p.points)} points"
    if p.kind == "joint_stiffness":
        return f"stiffness of {', '.join(md_text(j) for j in p.joints)}: {values(p)}"
    if p.kind == "friction":
        which = ", ".join(md_text(c) for c in p.contacts) if p.contacts else "every contact"
        return f"friction of {which}: {values(p)}"
    return f"load {md_text(p.component)}: {values(p)}"


def is_number(v: object) -> bool:
    """Whether a table value is a number (a boolean counts)."""
    return isinstance(v, (bool, int, float, np.integer, np.floating)) and not isinstance(v, str)


def colour_columns(table: "SweepTable", spec: Sweep) -> list[str]:
    """Output columns that can colour the points: numbers or booleans, with at least one value."""
    skip = set(setting_columns(spec)) | {"point", "error"}
    out = []
    for c in table.columns:
        if c in skip:
            continue
        vals = [r.get(c) for r in table.rows if r.get(c) is not None]
        if vals and all(is_number(v) for v in vals):
            out.append(c)
    return out


def read_table(data: bytes, name: str) -> "SweepTable":
    """The sweep table in an uploaded file, checked; :class:`InputError` says what is wrong."""
    from grasp_explorer.sweeps import SweepTable

    what = f"{name}: not a sweep table written by grasp-explorer sweep (.parquet or .csv)"
    if not data:
        raise InputError(f"{name}: the file is empty")
    if data[:4] == b"PAR1":
        try:  # count the rows before decoding them: a small Parquet file can hold very many
            import pyarrow.parquet as pq

            meta = pq.ParquetFile(io.BytesIO(data)).metadata
            rows, cells = meta.num_rows, meta.num_rows * meta.num_columns
        except Exception as exc:  # noqa: BLE001 - any unreadable file gets the same message
            raise InputError(f"{what}: {exc}") from None
        if rows > MAX_POINTS:
            raise InputError(f"{name}: {rows} points, more than the {MAX_POINTS} the explorer draws")
        if cells > MAX_CELLS:
            raise InputError(f"{name}: {cells} cells, more than the {MAX_CELLS} the explorer reads")
    try:
        table = SweepTable.read(data)
    except RecursionError:  # its sweep's JSON nests beyond the decoder's limit
        raise InputError(nested_upload_text(name)) from None
    except Exception as exc:  # noqa: BLE001 - a file from anywhere: whatever breaks, say so
        text = str(exc)
        prefix = "not a grasp-explorer sweep table "
        msg = text[len(prefix):].strip("()") if text.startswith(prefix) else f"{type(exc).__name__}: {exc}"
        raise InputError(f"{what}: {msg}") from None
    if json_depth(table.sweep, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:  # before anything copies or compares it
        raise InputError(nested_upload_text(name))
    try:
        spec = table.spec
        if not isinstance(table.sweep.get("base", {}).get("model"), dict):
            raise ValueError("its sweep has no base model")
    except ModelError as exc:
        raise InputError(f"{name}: its sweep is not valid: {error_text(exc)}") from None
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"{what}: {type(exc).__name__}: {exc}") from None
    if not table.rows:
        raise InputError(f"{name}: the table has no points")
    if len(table.rows) > MAX_POINTS:
        raise InputError(f"{name}: {len(table.rows)} points, more than the {MAX_POINTS} the explorer draws")
    missing = [c for c in setting_columns(spec) if c not in table.columns]
    if missing:
        raise InputError(f"{name}: the table lacks the setting column(s) {', '.join(missing)}")
    for c in setting_columns(spec):
        if not all(is_number(r.get(c)) and math.isfinite(float(r[c])) for r in table.rows):
            raise InputError(f"{name}: column {c} has values that are not finite numbers")
    return table


# ------------------------------------------------------------------------------------ colours
@dataclass
class Colouring:
    """The colour of every row for one column, and its legend (markdown)."""

    column: str
    colours: np.ndarray  # (rows, 3) uint8
    legend: str


def colouring(rows: list[dict], column: Optional[str]) -> Colouring:
    """The colours of ``rows`` by ``column`` (None: every row grey) and their legend."""
    n = len(rows)
    colours = np.tile(np.array(GREY, np.uint8), (n, 1))
    failed = [bool(r.get("error")) for r in rows]
    n_failed = sum(failed)
    if column is None:
        return Colouring("", colours, _swatch(GREY, f"no output column to colour by ({_points(n)})"))
    vals = [r.get(column) for r in rows]
    name = md_text(column)  # a column of an uploaded file: shown, never Markdown
    good = [not f and is_number(v) and math.isfinite(float(v)) for f, v in zip(failed, vals)]
    idx = [i for i in range(n) if good[i]]
    lines = []
    present = [vals[i] for i in idx]
    if present and all(isinstance(v, (bool, np.bool_)) for v in present):
        for value, x in ((False, 0.0), (True, 1.0)):
            c = scale_colour(x)
            k = sum(1 for i in idx if bool(vals[i]) is value)
            for i in idx:
                if bool(vals[i]) is value:
                    colours[i] = c
            lines.append(_swatch(c, f"{name} = {format_value(value)} ({_points(k)})"))
    elif present and all(isinstance(v, (int, np.integer)) for v in present) and \
            len(set(present)) <= MAX_CATEGORIES:
        distinct = sorted(set(int(v) for v in present))
        for j, value in enumerate(distinct):
            c = scale_colour(j / (len(distinct) - 1) if len(distinct) > 1 else 0.5)
            k = 0
            for i in idx:
                if int(vals[i]) == value:
                    colours[i] = c
                    k += 1
            lines.append(_swatch(c, f"{name} = {value} ({_points(k)})"))
    elif present:
        x = np.array([float(vals[i]) for i in idx])
        lo, hi = float(x.min()), float(x.max())
        if hi - lo <= 1e-12 * max(1.0, abs(lo), abs(hi)):
            c = scale_colour(0.5)
            colours[idx] = c
            spread = f" (to within {hi - lo:.1g})" if hi > lo else ""
            lines.append(_swatch(c, f"{name} = {format_value(lo)} at every point{spread} ({_points(len(idx))})"))
        else:
            # Enough digits to tell the bin edges apart when the range is narrow for its magnitude.
            digits = 4 + min(6, max(0, math.ceil(math.log10(max(abs(lo), abs(hi)) / (hi - lo)))))
            edges = np.linspace(lo, hi, BINS + 1)
            b = np.clip(((x - lo) / (hi - lo) * BINS).astype(int), 0, BINS - 1)
            bins = [scale_colour((j + 0.5) / BINS) for j in range(BINS)]
            for i, bj in zip(idx, b):
                colours[i] = bins[bj]
            lines.append(f"{name}: min **{lo:.{digits}g}** " + "".join(_swatch(c) for c in bins)
                         + f" **{hi:.{digits}g}** max")
            rows_of = "\n".join(f"- {_swatch(c, f'{edges[j]:.{digits}g} … {edges[j + 1]:.{digits}g}')} "
                                 f"({_points(int(np.sum(b == j)))})" for j, c in enumerate(bins))
            lines.append(f"<details><summary>the {BINS} bins</summary>\n\n{rows_of}\n\n</details>")
    else:
        lines.append(f"{name}: no point has a value")
    if n_failed:
        lines.append(_swatch(GREY, f"error: the point could not be decomposed ({_points(n_failed)})"))
    no_value = n - n_failed - len(idx)
    if no_value:
        lines.append(_swatch(GREY, f"no value ({_points(no_value)})"))
    return Colouring(column, colours, "  \n".join(lines))


def sphere_mesh(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a small icosphere (a sweep point)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    return m.vertices.astype(np.float32), m.faces.astype(np.uint32)

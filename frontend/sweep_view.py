"""The explorer's *Sweep* tab: a sweep's result table on the object; a click loads that grasp.

A table written by ``grasp-explorer sweep`` (:class:`grasp_explorer.sweeps.SweepTable`,
Parquet or CSV) is uploaded in the tab.  When the sweep places a contact
(``contact_path`` / ``contact_surface``), every point is a small sphere where
that contact sits, coloured by an output column ("Colour by"; integer columns
such as ``e`` get one colour per value, booleans two, other numbers eight bins
of a scale; grey: the point failed, or has no value).  Points that share a
placement (other parameters vary too) are stacked outward along the normal,
in table order.  Clicking a sphere — or entering its number and pressing
*Load point* — loads that point's model (:meth:`SweepTable.model_of`) as an
edit of the tab's session (undoable).  A sweep without a contact parameter is
drawn as a uPlot chart of the chosen column against its first setting.

The overlay is part of the tab's scene: :class:`~grasp_explorer.frontend.explorer.Tab`
calls :meth:`SweepView.draw_scene` after every full redraw (which resets the
scene), so it survives edits.  Loading a preset or a model JSON unloads the
sweep (its points belong to the sweep's model); after an undo back to a model
with another object the points are hidden until a point is loaded again.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from grasp_explorer.sweeps import SweepTable

    from .explorer import Tab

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
NO_SWEEP = "(no sweep loaded)"


def scale_colour(x: float) -> tuple[int, int, int]:
    """The colour at ``x`` in [0, 1] of the scale (viridis from 0 to SCALE_END)."""
    u = min(max(float(x), 0.0), 1.0) * SCALE_END * (len(VIRIDIS) - 1)
    i = min(int(u), len(VIRIDIS) - 2)
    c = VIRIDIS[i] + (u - i) * (VIRIDIS[i + 1] - VIRIDIS[i])
    return tuple(int(round(v)) for v in c)


def _hex(c) -> str:
    return "#%02x%02x%02x" % tuple(int(v) for v in c)


def _swatch(c, text: str = "") -> str:
    return f"<span style='color:{_hex(c)}; font-size:1.25em'>■</span>{(' ' + text) if text else ''}"


def _points(k: int) -> str:
    return f"{k} point" + ("" if k == 1 else "s")


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.4g}"


# --------------------------------------------------------------------------------- the table
def setting_columns(spec) -> list[str]:
    """The names of a sweep's setting columns (as :func:`grasp_explorer.engine.sweep.plan` makes them)."""
    cols = []
    for p in spec.parameters:
        if p.kind in ("contact_path", "contact_surface"):
            cols += ([f"{p.contact}.s"] if p.kind == "contact_path" else []) + [
                f"{p.contact}.{a}" for a in ("x", "y", "z", "nx", "ny", "nz")]
        elif p.kind == "joint_stiffness":
            cols.append(f"stiffness.{'+'.join(p.joints)}")
        elif p.kind == "friction":
            cols.append(f"friction.{'+'.join(p.contacts) if p.contacts else 'all'}")
        else:
            cols.append(f"load.{p.component}")
    return cols


def scalar_setting_columns(spec) -> list[str]:
    """Setting columns other than a contact's position and normal (a path's ``s`` included)."""
    return [c for c in setting_columns(spec) if not any(
        c.startswith(f"{p.contact}.") and not c.endswith(".s")
        for p in spec.parameters if p.kind in ("contact_path", "contact_surface"))]


def describe_parameter(p) -> str:
    def values(q) -> str:
        if q.values is not None:
            return "values " + ", ".join(_fmt(v) for v in q.values[:8]) + (" …" if len(q.values) > 8 else "")
        return f"[{_fmt(q.range.min)}, {_fmt(q.range.max)}]" + (" (log)" if q.range.scale == "log" else "")
    if p.kind == "contact_surface":
        return f"contact **{p.contact}** over the object's surface"
    if p.kind == "contact_path":
        return f"contact **{p.contact}** along a path of {len(p.points)} points"
    if p.kind == "joint_stiffness":
        return f"stiffness of {', '.join(p.joints)}: {values(p)}"
    if p.kind == "friction":
        return f"friction of {', '.join(p.contacts) if p.contacts else 'every contact'}: {values(p)}"
    return f"load {p.component}: {values(p)}"


def _is_number(v) -> bool:
    return isinstance(v, (bool, int, float, np.integer, np.floating)) and not isinstance(v, str)


def colour_columns(table: "SweepTable", spec) -> list[str]:
    """Output columns that can colour the points: numbers or booleans, with at least one value."""
    skip = set(setting_columns(spec)) | {"point", "error"}
    out = []
    for c in table.columns:
        if c in skip:
            continue
        vals = [r.get(c) for r in table.rows if r.get(c) is not None]
        if vals and all(_is_number(v) for v in vals):
            out.append(c)
    return out


def read_table(data: bytes, name: str) -> "SweepTable":
    """The sweep table in an uploaded file, checked; :class:`InputError` says what is wrong."""
    from grasp_explorer.engine import ModelError
    from grasp_explorer.sweeps import SweepTable

    from .explorer import InputError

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
    except Exception as exc:  # noqa: BLE001 - a file from anywhere: whatever breaks, say so
        text = str(exc)
        prefix = "not a grasp-explorer sweep table "
        msg = text[len(prefix):].strip("()") if text.startswith(prefix) else f"{type(exc).__name__}: {exc}"
        raise InputError(f"{what}: {msg}") from None
    try:
        spec = table.spec
        if not isinstance(table.sweep.get("base", {}).get("model"), dict):
            raise ValueError("its sweep has no base model")
    except ModelError as exc:
        raise InputError(f"{name}: its sweep is not valid: " + "; ".join(
            f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors)) from None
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
        if not all(_is_number(r.get(c)) and math.isfinite(float(r[c])) for r in table.rows):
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
    n = len(rows)
    colours = np.tile(np.array(GREY, np.uint8), (n, 1))
    failed = [bool(r.get("error")) for r in rows]
    n_failed = sum(failed)
    if column is None:
        return Colouring("", colours, _swatch(GREY, f"no output column to colour by ({_points(n)})"))
    vals = [r.get(column) for r in rows]
    good = [not f and _is_number(v) and math.isfinite(float(v)) for f, v in zip(failed, vals)]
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
            lines.append(_swatch(c, f"{column} = {_fmt(value)} ({_points(k)})"))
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
            lines.append(_swatch(c, f"{column} = {value} ({_points(k)})"))
    elif present:
        x = np.array([float(vals[i]) for i in idx])
        lo, hi = float(x.min()), float(x.max())
        if hi - lo <= 1e-12 * max(1.0, abs(lo), abs(hi)):
            c = scale_colour(0.5)
            colours[idx] = c
            spread = f" (to within {hi - lo:.1g})" if hi > lo else ""
            lines.append(_swatch(c, f"{column} = {_fmt(lo)} at every point{spread} ({_points(len(idx))})"))
        else:
            # Enough digits to tell the bin edges apart when the range is narrow for its magnitude.
            digits = 4 + min(6, max(0, math.ceil(math.log10(max(abs(lo), abs(hi)) / (hi - lo)))))
            edges = np.linspace(lo, hi, BINS + 1)
            b = np.clip(((x - lo) / (hi - lo) * BINS).astype(int), 0, BINS - 1)
            bins = [scale_colour((j + 0.5) / BINS) for j in range(BINS)]
            for i, bj in zip(idx, b):
                colours[i] = bins[bj]
            lines.append(f"{column}: min **{lo:.{digits}g}** " + "".join(_swatch(c) for c in bins)
                         + f" **{hi:.{digits}g}** max")
            rows_of = "\n".join(f"- {_swatch(c, f'{edges[j]:.{digits}g} … {edges[j + 1]:.{digits}g}')} "
                                 f"({_points(int(np.sum(b == j)))})" for j, c in enumerate(bins))
            lines.append(f"<details><summary>the {BINS} bins</summary>\n\n{rows_of}\n\n</details>")
    else:
        lines.append(f"{column}: no point has a value")
    if n_failed:
        lines.append(_swatch(GREY, f"error: the point could not be decomposed ({_points(n_failed)})"))
    no_value = n - n_failed - len(idx)
    if no_value:
        lines.append(_swatch(GREY, f"no value ({_points(no_value)})"))
    return Colouring(column, colours, "  \n".join(lines))


def sphere_mesh(radius: float):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    return m.vertices.astype(np.float32), m.faces.astype(np.uint32)


# ---------------------------------------------------------------------------------- the view
class SweepView:
    """The Sweep tab of one :class:`~grasp_explorer.frontend.explorer.Tab` (build it inside the tab's container)."""

    NODE = "/world/sweep/points"

    def __init__(self, tab: "Tab") -> None:
        self.tab = tab
        gui = tab.client.gui
        self.table: Optional["SweepTable"] = None
        self.spec = None
        self.name = ""
        self.contact: Optional[str] = None  # the contact the sweep places (None: no contact parameter)
        self.colour: Optional[Colouring] = None
        self.loaded: Optional[int] = None  # row index of the point last loaded
        self.hidden_reason: Optional[str] = None
        self.points = None  # the batched-mesh handle
        self.drawn_rows: list[int] = []  # instance index -> row index
        self.chart = None
        self.options: list[str] = []
        self.index_of: dict[int, int] = {}  # point number -> row index
        self.numbers: list[int] = []  # row index -> point number
        self._syncing = False
        gui.add_markdown(
            "Results of a parameter sweep (`grasp-explorer sweep … --out results.parquet`, or `.csv`). "
            "When the sweep moves a contact, every point is a small sphere where that contact sits on the "
            "object, **coloured by the column chosen below** (the legend gives the values; grey: the point "
            "failed or has no value). **Click a sphere to load that grasp** (or enter its number and press "
            "*Load point*); *Undo* on the Build tab steps back.")
        self.upload = gui.add_upload_button("Upload sweep results", mime_type=".parquet,.csv")
        self.upload.on_upload(tab._guarded(lambda _: self._uploaded()))
        self.summary_md = gui.add_markdown("No sweep loaded.")
        self.colour_by = gui.add_dropdown("Colour by", [NO_SWEEP], initial_value=NO_SWEEP, disabled=True)
        self.colour_by.on_update(tab._guarded(lambda _: self._colour_changed()))
        self.legend_md = gui.add_markdown("")
        self.point_in = gui.add_number("Point", 0, min=0, step=1, disabled=True)
        self.load_btn = gui.add_button("Load point", disabled=True)
        self.load_btn.on_click(tab._guarded(lambda _: self.load_point(self._point_index())))
        self.chart_folder = gui.add_folder("Chart", visible=False)

    # ------------------------------------------------------------------ loading
    def _uploaded(self) -> None:
        f = self.upload.value
        self.load_table(read_table(f.content, f.name), f.name)

    def load_table(self, table: "SweepTable", name: str) -> None:
        """Show ``table``; first load its base model if the tab's model is another one."""
        from grasp_explorer.presets import preset_ids, preset_path

        from .explorer import InputError

        tab = self.tab
        spec = table.spec
        contact = next((p.contact for p in spec.parameters if p.kind in ("contact_path", "contact_surface")), None)
        base = table.base_model
        if contact is not None and contact not in [c.get("name") for c in base.get("contacts") or []]:
            raise InputError(f"{name}: the sweep places contact {contact!r}, which its base model lacks")
        with tab.lock:
            if tab.session.model != base:
                pid = table.sweep["base"].get("preset")
                if pid not in preset_ids() or json.loads(preset_path(pid).read_text(encoding="utf-8")) != base:
                    pid = None
                self.clear()
                tab._do(lambda: tab.session.load_model_dict(base, preset=pid), camera=True)
                if tab.session.model != base:
                    raise InputError(f"{name}: the sweep's base model cannot be loaded"
                                     + (f": {tab.session.error}" if tab.session.error else ""))
            self.table, self.spec, self.name, self.contact = table, spec, name, contact
            self.loaded = None
            points = [r.get("point") for r in table.rows]
            if not (all(isinstance(v, int) and not isinstance(v, bool) for v in points)
                    and len(set(points)) == len(points)):
                points = list(range(len(points)))  # not numbered as run_sweep numbers them: by position
            self.numbers = points  # row index -> point number
            self.index_of = {v: i for i, v in enumerate(points)}
            options = self.options = colour_columns(table, spec)
            self._syncing = True
            try:
                self.colour_by.options = options or ["(no output column)"]
                self.colour_by.value = "e" if "e" in options else (options or ["(no output column)"])[0]
                self.colour_by.disabled = not options
                self.point_in.max = max(self.index_of)
                self.point_in.value = min(self.index_of)
                self.point_in.disabled = False
                self.load_btn.disabled = False
            finally:
                self._syncing = False
            self._recolour()

    def clear(self) -> None:
        """Unload the sweep (its points, chart and summary)."""
        with self.tab.lock:
            self.table = self.spec = self.contact = self.colour = self.loaded = None
            self.drawn_rows = []
            self._remove_points()
            self._remove_chart()
            self._syncing = True
            try:
                self.colour_by.options = [NO_SWEEP]
                self.colour_by.disabled = True
                self.point_in.disabled = True
                self.load_btn.disabled = True
            finally:
                self._syncing = False
            self.summary_md.content = "No sweep loaded."
            self.legend_md.content = ""

    # ---------------------------------------------------------------- colouring
    def _colour_changed(self) -> None:
        if self._syncing or self.table is None:
            return
        with self.tab.lock:
            self._recolour()

    def _recolour(self) -> None:
        column = self.colour_by.value if self.colour_by.value in self.options else None
        self.colour = colouring(self.table.rows, column)
        self.legend_md.content = self.colour.legend
        with self.tab.client.atomic():
            self.draw_scene()
            self._draw_chart()

    def _summarise(self) -> None:
        t, spec = self.table, self.spec
        n_err = sum(1 for r in t.rows if r.get("error"))
        samp = spec.sampling
        how = "a grid: every combination" if samp.method == "grid" else \
            f"{samp.samples} random samples, seed {samp.seed}"
        lines = [f"**{spec.name}** ({self.name}): **{len(t.rows)} points** ({how}), "
                 f"**{n_err} with errors**",
                 "parameters: " + "; ".join(describe_parameter(p) for p in spec.parameters),
                 "base: " + (f"preset {t.sweep['base']['preset']}" if t.sweep["base"].get("preset")
                             else f"model {t.base_model.get('name', '(unnamed)')!r}")]
        if self.contact is not None:
            placements = len({tuple(round(float(r[f"{self.contact}.{a}"]), 9) for a in "xyz") for r in t.rows})
            if placements < len(t.rows):
                lines.append(f"{placements} placements of {self.contact}: the points of one placement are "
                             "stacked outward along its normal, in table order")
        if self.hidden_reason:
            lines.append(f"*The points are hidden: {self.hidden_reason}.*")
        current = self.tab.session.model
        if self.loaded is not None:
            r = t.rows[self.loaded]
            col = self.colour.column if self.colour else ""
            value = (f"error: {r['error']}" if r.get("error") else
                     f"{col} = {_fmt(r[col])}" if col and _is_number(r.get(col)) else f"{col}: no value")
            lines.append(f"**Loaded point {self.numbers[self.loaded]}** — {value}")
            shown = current == t.model_of(self.loaded)
        else:
            lines.append("Click a point (or use *Load point*) to load its grasp.")
            shown = current == t.base_model
        if not shown:
            lines.append("*The model shown has changed since (an edit or an undo): the colours are the sweep's "
                         "results, not the current model's.*")
        self.summary_md.content = "  \n".join(lines)

    # -------------------------------------------------------------------- scene
    def _remove_points(self) -> None:
        node, self.points = self.points, None
        if node is not None and not getattr(node._impl, "removed", False):  # not gone with a scene reset
            node.remove()

    def draw_scene(self) -> None:
        """Draw the points (after a full redraw reset the scene, or for a new colouring)."""
        self._draw_points()
        if self.table is not None:
            self._summarise()

    def _draw_points(self) -> None:
        tab = self.tab
        self.hidden_reason = None
        if self.table is None or self.contact is None or self.colour is None:
            self._remove_points()
            return
        s = tab.session
        if s.model.get("object") != self.table.base_model.get("object"):
            self.hidden_reason = "the current model's object is not the sweep's (load a point to return)"
        elif self.contact not in s.contact_names():
            self.hidden_reason = f"the current model has no contact {self.contact} (load a point to return)"
        if self.hidden_reason:
            self._remove_points()
            return
        rows = self.table.rows
        c = self.contact
        pos = np.array([[float(r[f"{c}.{a}"]) for a in "xyz"] for r in rows]) * tab.k
        nrm = np.array([[float(r[f"{c}.n{a}"]) for a in "xyz"] for r in rows])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        radius = self._radius(pos)
        # Outward (the normals point into the object); the points of one placement stack up.
        keys = [tuple(np.round(p / max(radius, 1e-12), 3)) for p in pos]
        seen: dict = {}
        centres = np.empty_like(pos)
        for i, key in enumerate(keys):
            k = seen.get(key, 0)
            seen[key] = k + 1
            centres[i] = pos[i] - (0.6 + 2.1 * k) * radius * nrm[i]
        verts, faces = sphere_mesh(radius)
        self.drawn_rows = list(range(len(rows)))
        n = len(rows)
        scales = np.ones(n, np.float32)
        if self.loaded is not None and self.loaded < n:  # the point last loaded is drawn larger
            scales[self.loaded] = 1.8
            centres[self.loaded] -= 0.8 * radius * nrm[self.loaded]
        self.points = tab.client.scene.add_batched_meshes_simple(
            self.NODE, verts, faces, batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (n, 1)),
            batched_positions=centres.astype(np.float32), batched_scales=scales,
            batched_colors=self.colour.colours, lod="off", material="toon3", cast_shadow=False,
            receive_shadow=False)
        self.points.on_click(tab._guarded(self._clicked))

    @staticmethod
    def _radius(pos: np.ndarray) -> float:
        """A sphere radius about a third of the typical spacing of the placements (display units)."""
        from scipy.spatial import cKDTree

        distinct = np.unique(np.round(pos, 9), axis=0)
        if len(distinct) < 2:
            return 0.04
        d, _ = cKDTree(distinct).query(distinct, k=2)
        return float(np.clip(0.35 * np.median(d[:, 1]), 0.008, 0.045))

    def _clicked(self, event) -> None:
        i = event.instance_index
        if i is None or not 0 <= int(i) < len(self.drawn_rows):
            return
        self.load_point(self.drawn_rows[int(i)])

    # ------------------------------------------------------------------- points
    def _point_index(self) -> int:
        from .explorer import InputError, number

        if self.table is None:
            raise InputError("Point: no sweep loaded")
        v = number(self.point_in.value, "Point", min(self.index_of), max(self.index_of))
        if v != int(v) or int(v) not in self.index_of:
            raise InputError(f"Point: no point {v:g} in the sweep")
        return self.index_of[int(v)]

    def load_point(self, index: int) -> None:
        """Load the grasp of row ``index`` (an undoable edit; the camera stays)."""
        tab = self.tab
        with tab.lock:
            if self.table is None or not 0 <= index < len(self.table.rows):
                return
            table = self.table
            model = table.model_of(index)
            previous, self.loaded = self.loaded, index  # the redraw of the edit draws it larger
            tab._do(lambda: tab.session.load_model_dict(model), camera=False)
            if tab.session.model != model:  # refused (the message is shown): nothing was redrawn
                self.loaded = previous
            else:
                self._syncing = True
                try:
                    self.point_in.value = self.numbers[index]
                finally:
                    self._syncing = False
            self._summarise()

    # -------------------------------------------------------------------- chart
    def _remove_chart(self) -> None:
        if self.chart is not None:
            self.chart.remove()
            self.chart = None
        self.chart_folder.visible = False

    def _draw_chart(self) -> None:
        """A sweep without a contact parameter: the colour column against the first setting."""
        from viser import uplot

        self._remove_chart()
        if self.table is None or self.contact is not None or not self.colour or not self.colour.column:
            return
        xs = scalar_setting_columns(self.spec)
        if not xs:
            return
        xcol, ycol = xs[0], self.colour.column
        pts = sorted((float(r[xcol]), float(r[ycol])) for r in self.table.rows
                     if not r.get("error") and _is_number(r.get(ycol)) and math.isfinite(float(r[ycol])))
        if not pts:
            return
        x, y = np.array(pts).T
        unique_x = len(np.unique(x)) == len(x)
        series = (uplot.Series(label=xcol),
                  uplot.Series(label=ycol, stroke=_hex(scale_colour(0.35)), width=2 if unique_x else 0,
                               points={"show": True, "size": 7, "fill": _hex(scale_colour(0.35))}))
        with self.chart_folder:
            self.chart = self.tab.client.gui.add_uplot(
                (x, y), series, title=f"{ycol} against {xcol}", aspect=1.4,
                scales={"x": uplot.Scale(time=False)}, axes=(uplot.Axis(label=xcol), uplot.Axis()))
        self.chart_folder.visible = True

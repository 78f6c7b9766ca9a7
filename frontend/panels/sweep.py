"""The *Sweep* tab: a sweep's result table on the object; a click loads that grasp.

A table written by ``grasp-explorer sweep`` is uploaded in the tab (checked and coloured by
:mod:`grasp_explorer.frontend.sweep_table`).  When the sweep places a contact
(``contact_path`` / ``contact_surface``), every point is a small sphere where that contact
sits, coloured by an output column ("Colour by").  Points that share a placement (other
parameters vary too) are stacked outward along the normal, in table order.  Clicking a
sphere — or entering its number and pressing *Load point* — loads that point's model
(:meth:`SweepTable.model_of`) as an edit of the tab's session (undoable).  A sweep without a
contact parameter is drawn as a uPlot chart of the chosen column against its first setting.

The overlay is part of the tab's scene: the tab calls :meth:`SweepPanel.draw_scene` after
every full redraw (which resets the scene), so it survives edits.  Loading a preset or a
model JSON unloads the sweep (its points belong to the sweep's model); after an undo back to
a model with another object the points are hidden until a point is loaded again.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Optional

import numpy as np
import viser

from grasp_explorer.engine.sweep import Sweep, contact_columns, scalar_setting_columns
from grasp_explorer.presets import preset_ids, read_preset

from ..inputs import InputError, number
from ..sweep_table import (Colouring, colour_columns, colouring, describe_parameter, format_value, hex_colour,
                           is_number, read_table, scale_colour, sphere_mesh)
from ..text import MAX_MESSAGE, md_text, plain_text
from .base import Quiet, TabContext

if TYPE_CHECKING:  # pragma: no cover
    from grasp_explorer.sweeps import SweepTable

NO_SWEEP = "(no sweep loaded)"


class SweepPanel:
    """The Sweep tab of one tab (build it inside the tab's container)."""

    NODE = "/world/sweep/points"

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        gui = ctx.client.gui
        self.table: Optional["SweepTable"] = None
        self.spec: Optional[Sweep] = None
        self.name = ""
        self.contact: Optional[str] = None  # the contact the sweep places (None: no contact parameter)
        self.colour: Optional[Colouring] = None
        self.loaded: Optional[int] = None  # row index of the point last loaded
        self.hidden_reason: Optional[str] = None
        self.points: Optional[viser.BatchedMeshHandle] = None
        self.drawn_rows: list[int] = []  # instance index -> row index
        self.chart: Optional[viser.GuiUplotHandle] = None
        self.options: list[str] = []
        self.index_of: dict[int, int] = {}  # point number -> row index
        self.numbers: list[int] = []  # row index -> point number
        self.quiet = Quiet()
        gui.add_markdown(
            "Results of a parameter sweep (`grasp-explorer sweep … --out results.parquet`, or `.csv`). "
            "When the sweep moves a contact, every point is a small sphere where that contact sits on the "
            "object, **coloured by the column chosen below** (the legend gives the values; grey: the point "
            "failed or has no value). **Click a sphere to load that grasp** (or enter its number and press "
            "*Load point*); *Undo* on the Build tab steps back.")
        self.upload = gui.add_upload_button("Upload sweep results", mime_type=".parquet,.csv")
        self.upload.on_upload(ctx.guarded(lambda _: self.uploaded()))
        self.summary_md = gui.add_markdown("No sweep loaded.")
        self.colour_by = gui.add_dropdown("Colour by", [NO_SWEEP], initial_value=NO_SWEEP, disabled=True)
        self.colour_by.on_update(ctx.guarded(lambda _: self._colour_changed()))
        self.legend_md = gui.add_markdown("")
        self.point_in = gui.add_number("Point", 0, min=0, step=1, disabled=True)
        self.load_button = gui.add_button("Load point", disabled=True)
        self.load_button.on_click(ctx.guarded(lambda _: self.load_point(self._point_index())))
        self.chart_folder = gui.add_folder("Chart", visible=False)

    # ------------------------------------------------------------------ loading
    def uploaded(self) -> None:
        """A table was uploaded: check it and show it."""
        f = self.upload.value
        self.load_table(read_table(f.content, f.name), f.name)

    def load_table(self, table: "SweepTable", name: str) -> None:
        """Show ``table``; first load its base model if the tab's model is another one."""
        ctx = self.ctx
        spec = table.spec
        contact = next((p.contact for p in spec.parameters if p.kind in ("contact_path", "contact_surface")), None)
        base = table.base_model
        if contact is not None and contact not in [c.get("name") for c in base.get("contacts") or []]:
            raise InputError(f"{name}: the sweep places contact {contact!r}, which its base model lacks")
        with ctx.lock:
            if ctx.session.model != base:
                pid = table.sweep["base"].get("preset")
                if pid not in preset_ids() or read_preset(pid) != base:
                    pid = None
                self.clear()
                ctx.do(lambda: ctx.session.load_model_dict(base, preset=pid), camera=True)
                if ctx.session.model != base:
                    raise InputError(f"{name}: the sweep's base model cannot be loaded"
                                     + (f": {ctx.session.error}" if ctx.session.error else ""))
            self.table, self.spec, self.name, self.contact = table, spec, name, contact
            self.loaded = None
            points = [r.get("point") for r in table.rows]
            if not (all(isinstance(v, int) and not isinstance(v, bool) for v in points)
                    and len(set(points)) == len(points)):
                points = list(range(len(points)))  # not numbered as run_sweep numbers them: by position
            self.numbers = points  # row index -> point number
            self.index_of = {v: i for i, v in enumerate(points)}
            options = self.options = colour_columns(table, spec)
            with self.quiet():
                self.colour_by.options = options or ["(no output column)"]
                self.colour_by.value = "e" if "e" in options else (options or ["(no output column)"])[0]
                self.colour_by.disabled = not options
                self.point_in.max = max(self.index_of)
                self.point_in.value = min(self.index_of)
                self.point_in.disabled = False
                self.load_button.disabled = False
            self._recolour()

    def clear(self) -> None:
        """Unload the sweep (its points, chart and summary)."""
        with self.ctx.lock:
            self.table = self.spec = self.contact = self.colour = self.loaded = None
            self.drawn_rows = []
            self._remove_points()
            self._remove_chart()
            with self.quiet():
                self.colour_by.options = [NO_SWEEP]
                self.colour_by.disabled = True
                self.point_in.disabled = True
                self.load_button.disabled = True
            self.summary_md.content = "No sweep loaded."
            self.legend_md.content = ""

    # ---------------------------------------------------------------- colouring
    def _colour_changed(self) -> None:
        if self.quiet.on or self.table is None:
            return
        with self.ctx.lock:
            self._recolour()

    def _recolour(self) -> None:
        column = self.colour_by.value if self.colour_by.value in self.options else None
        self.colour = colouring(self.table.rows, column)
        self.legend_md.content = self.colour.legend
        with self.ctx.client.atomic():
            self.draw_scene()
            self._draw_chart()

    def _summarise(self) -> None:
        t, spec = self.table, self.spec
        n_err = sum(1 for r in t.rows if r.get("error"))
        samp = spec.sampling
        how = "a grid: every combination" if samp.method == "grid" else \
            f"{samp.samples} random samples, seed {samp.seed}"
        lines = [f"**{md_text(spec.name)}** ({md_text(self.name)}): **{len(t.rows)} points** ({how}), "
                 f"**{n_err} with errors**",
                 "parameters: " + "; ".join(describe_parameter(p) for p in spec.parameters),
                 "base: " + (f"preset {md_text(t.sweep['base']['preset'])}" if t.sweep["base"].get("preset")
                             else f"model {md_text(repr(t.base_model.get('name', '(unnamed)')))}")]
        if self.contact is not None:
            placements = len({tuple(round(float(r[f"{self.contact}.{a}"]), 9) for a in "xyz") for r in t.rows})
            if placements < len(t.rows):
                lines.append(f"{placements} placements of {md_text(self.contact)}: the points of one placement are "
                             "stacked outward along its normal, in table order")
        if self.hidden_reason:
            lines.append(f"*The points are hidden: {self.hidden_reason}.*")
        current = self.ctx.session.model
        if self.loaded is not None:
            r = t.rows[self.loaded]
            col = self.colour.column if self.colour else ""
            value = (f"error: {md_text(r['error'], MAX_MESSAGE)}" if r.get("error") else
                     f"{md_text(col)} = {format_value(r[col])}" if col and is_number(r.get(col))
                     else f"{md_text(col)}: no value")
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
        ctx = self.ctx
        self.hidden_reason = None
        if self.table is None or self.contact is None or self.colour is None:
            self._remove_points()
            return
        s = ctx.session
        if s.model.get("object") != self.table.base_model.get("object"):
            self.hidden_reason = "the current model's object is not the sweep's (load a point to return)"
        elif self.contact not in s.contact_names():
            self.hidden_reason = f"the current model has no contact {md_text(self.contact)} (load a point to return)"
        if self.hidden_reason:
            self._remove_points()
            return
        rows = self.table.rows
        cols = contact_columns(self.contact)
        pos = np.array([[float(r[name]) for name in cols.position] for r in rows]) * ctx.scene.k
        nrm = np.array([[float(r[name]) for name in cols.normal] for r in rows])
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
        self.points = ctx.client.scene.add_batched_meshes_simple(
            self.NODE, verts, faces, batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (n, 1)),
            batched_positions=centres.astype(np.float32), batched_scales=scales,
            batched_colors=self.colour.colours, lod="off", material="toon3", cast_shadow=False,
            receive_shadow=False)
        self.points.on_click(ctx.guarded(self._clicked))

    @staticmethod
    def _radius(pos: np.ndarray) -> float:
        """A sphere radius about a third of the typical spacing of the placements (display units)."""
        from scipy.spatial import cKDTree

        distinct = np.unique(np.round(pos, 9), axis=0)
        if len(distinct) < 2:
            return 0.04
        d, _ = cKDTree(distinct).query(distinct, k=2)
        return float(np.clip(0.35 * np.median(d[:, 1]), 0.008, 0.045))

    def _clicked(self, event: viser.SceneNodePointerEvent) -> None:
        i = event.instance_index
        if i is None or not 0 <= int(i) < len(self.drawn_rows):
            return
        self.load_point(self.drawn_rows[int(i)])

    # ------------------------------------------------------------------- points
    def _point_index(self) -> int:
        if self.table is None:
            raise InputError("Point: no sweep loaded")
        v = number(self.point_in.value, "Point", min(self.index_of), max(self.index_of))
        if v != int(v) or int(v) not in self.index_of:
            raise InputError(f"Point: no point {v:g} in the sweep")
        return self.index_of[int(v)]

    def load_point(self, index: int) -> None:
        """Load the grasp of row ``index`` (an undoable edit; the camera stays)."""
        ctx = self.ctx
        with ctx.lock:
            if self.table is None or not 0 <= index < len(self.table.rows):
                return
            table = self.table
            model = table.model_of(index)
            previous, self.loaded = self.loaded, index  # the redraw of the edit draws it larger
            ctx.do(lambda: ctx.session.load_model_dict(model), camera=False)
            if ctx.session.model != model:  # refused (the message is shown): nothing was redrawn
                self.loaded = previous
            else:
                with self.quiet():
                    self.point_in.value = self.numbers[index]
            self._summarise()

    # -------------------------------------------------------------------- chart
    def _remove_chart(self) -> None:
        if self.chart is not None:
            self.chart.remove()
            self.chart: Optional[viser.GuiUplotHandle] = None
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
                     if not r.get("error") and is_number(r.get(ycol)) and math.isfinite(float(r[ycol])))
        if not pts:
            return
        x, y = np.array(pts).T
        unique_x = len(np.unique(x)) == len(x)
        series = (uplot.Series(label=plain_text(xcol)),
                  uplot.Series(label=plain_text(ycol), stroke=hex_colour(scale_colour(0.35)),
                               width=2 if unique_x else 0,
                               points={"show": True, "size": 7, "fill": hex_colour(scale_colour(0.35))}))
        with self.chart_folder:
            self.chart = self.ctx.client.gui.add_uplot(
                (x, y), series, title=plain_text(f"{ycol} against {xcol}"), aspect=1.4,
                scales={"x": uplot.Scale(time=False)}, axes=(uplot.Axis(label=plain_text(xcol)), uplot.Axis()))
        self.chart_folder.visible = True

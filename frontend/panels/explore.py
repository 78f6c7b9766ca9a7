"""The *Explore* tab: the lesson, the y and z sliders, the external wrench, which arrows to draw and the contact-force table.

It writes the tab's view state (:class:`~grasp_explorer.frontend.view_state.ViewState`): the arrows
chosen (``arrows``) and the basis the sliders show (``coordinates``); the tab reads them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Optional, Union

import numpy as np
import viser

from grasp_explorer.engine.contacts import zero_small
from grasp_explorer.engine.paper_basis import coordinate_units

from ..inputs import InputError, number, round_up
from ..scene import FORCE_COLORS
from ..view_state import CONE_STATES, FAMILIES, Arrows, ContactRow, basis_choices
from ..text import md_attr, md_lesson, md_text, plain_text
from ..units import Units, values_with_units
from .base import Quiet, TabContext

#: Sliders shown per basis (y, z): a 200-contact model has hundreds of preloads, and as many sliders
#: would take seconds to build and no one could use them; the others keep their values (links set them).
MAX_SLIDERS = 30

def swatch(key: str) -> str:
    """A square in the scene's colour of ``key`` (an arrow family or a cone state, style.FORCE_COLORS)."""
    r, g, b = FORCE_COLORS[key]
    return f"<span style='color:#{r:02x}{g:02x}{b:02x}'>■</span>"


#: What the arrows' and cones' colours mean (the scene's scheme: no two share a hue).
LEGEND = (
    "Arrows are forces on the object at their contact: a push ends there, a pull starts there.  \n"
    "Length = a short stub + a part proportional to |force| (a small force still shows as an arrow; "
    "longer is larger; each picture is scaled to its largest force unless *View ▸ Fixed arrow scale* is "
    "on; the table gives the values).  \n"
    + " · ".join(f"{swatch(key)} {text}" for key, text in (
        ("t", "total t = t_p + E y + P z"), ("t_p", "load share t_p"), ("E", "E basis"), ("P", "P basis"),
        ("A", "optimum over ker G (Optimise tab)")))
    + "; contact torques: thin, in their family's colour.  \ncones: "
    + ", ".join(f"{swatch(key)} {text}" for key, text in CONE_STATES))


class ExplorePanel:
    """The Explore tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self.quiet = Quiet()
        self.sliders: list[Union[viser.GuiSliderHandle, viser.GuiMarkdownHandle]] = []
        gui = ctx.client.gui
        self.lesson_folder = gui.add_folder("Lesson", expand_by_default=True)
        with self.lesson_folder:
            self.lesson_md = gui.add_markdown("")
        self.y_folder = gui.add_folder("Active internal forces y")
        with self.y_folder:
            self.basis_in = gui.add_dropdown(
                "Basis", ["engine", "paper"], initial_value="engine", visible=False,
                hint="The basis the y (and z) sliders use. engine: the decomposition's orthonormal E, each column "
                     "anchored to one contact component (y_k has that component's unit). paper: the columns the "
                     "paper prints (the model's paper_basis), so the paper's y can be typed in as printed; "
                     "switching keeps the contact forces t.")
            self.basis_in.on_update(ctx.guarded(lambda _: self._basis_changed()))
        self.z_folder = gui.add_folder("Preload forces z", expand_by_default=False)
        with gui.add_folder("External wrench w", expand_by_default=False):
            self.force_in = gui.add_vector3("Force (fx, fy, fz)", (0.0, 0.0, 0.0), step=0.001)
            self.moment_in = gui.add_vector3("Moment (mx, my, mz)", (0.0, 0.0, 0.0), step=0.001)
            self.force_in.on_update(ctx.guarded(lambda _: self.wrench_changed()))
            self.moment_in.on_update(ctx.guarded(lambda _: self.wrench_changed()))
        with gui.add_folder("Arrows"):
            self.show = {}
            for key, label in FAMILIES:
                self.show[key] = gui.add_checkbox(f"Show {label}", initial_value=key in ("t",))
                self.show[key].on_update(ctx.guarded(lambda _: self._arrows_changed()))
            self.basis_pick = gui.add_dropdown("Basis vector", ["all"], initial_value="all")
            self.basis_pick.on_update(ctx.guarded(lambda _: self._arrows_changed()))
            self.gain = gui.add_slider("Arrow scale", min=0.1, max=5.0, step=0.1, initial_value=1.0)
            self.gain.on_update(ctx.guarded(lambda _: self._arrows_changed()))
            self.legend_md = gui.add_markdown(LEGEND)
        self.table_md = gui.add_markdown("")

    # ------------------------------------------------------------- callbacks
    def basis(self, kind: str = "y") -> str:
        """The basis the ``kind`` sliders show: "paper" when chosen and the model's printed basis is usable."""
        s = self.ctx.session
        return "paper" if self.ctx.view_state.coordinates == "paper" and s.paper_basis_usable_for(kind) else "engine"

    def _basis_changed(self) -> None:
        if self.quiet.on:
            return
        choice = self.basis_in.value
        if choice not in ("engine", "paper"):
            raise InputError(f"Basis: must be 'engine' or 'paper', not {choice!r}")
        with self.ctx.lock:
            self.ctx.view_state.coordinates = choice  # the physical state (y, z, t) stays
            self.rebuild_sliders()
            self.ctx.redraw_forces()

    def set_slider(self, kind: str, k: int, value: object) -> None:
        """Slider ``k`` (from 0) of ``kind`` ("y" or "z") moved to ``value`` (in the basis shown)."""
        value = float(number(value, f"{kind}{k + 1}"))
        ctx = self.ctx
        with ctx.lock:
            s = ctx.session
            basis = self.basis(kind)
            if basis == "engine":
                vec = s.y if kind == "y" else s.z
                if k < vec.size:
                    vec[k] = value
            else:
                vec = s.y_in(basis) if kind == "y" else s.z_in(basis)
                if k < vec.size:
                    vec[k] = value
                    (s.set_y_in if kind == "y" else s.set_z_in)(basis, vec)
            self._show_coordinates()
            ctx.redraw_forces()

    def wrench_changed(self) -> None:
        """The external-wrench fields changed."""
        if self.quiet.on:
            return
        ctx = self.ctx
        with ctx.lock:
            ctx.session.set_wrench(number(self.force_in.value, "Force"), number(self.moment_in.value, "Moment"))
            ctx.redraw_forces()

    def _arrows_changed(self) -> None:
        if self.quiet.on:
            return
        with self.ctx.lock:
            self.ctx.view_state.arrows = self.arrows()
            self.ctx.redraw_forces()

    def arrows(self) -> Arrows:
        """The arrows chosen (the arrow scale checked)."""
        return replace(self.ctx.view_state.arrows, shown=frozenset(key for key, box in self.show.items() if box.value),
                       basis=self.basis_pick.value, gain=float(number(self.gain.value, "Arrow scale", 0.1, 5.0)))

    def show_arrows(self, arrows: Arrows) -> None:
        """The Arrows folder shows ``arrows`` (the tab's view state set from elsewhere: a presenter)."""
        with self.quiet():
            for key, box in self.show.items():
                if bool(box.value) != (key in arrows.shown):
                    box.value = key in arrows.shown
            if self.basis_pick.value != arrows.basis and arrows.basis in self.basis_pick.options:
                self.basis_pick.value = arrows.basis
            if float(self.gain.value) != arrows.gain:
                self.gain.value = arrows.gain

    # ---------------------------------------------------------------- redraw
    def refresh(self) -> None:
        """The tab shows a new system: its lesson, its basis vectors and its wrench."""
        s = self.ctx.session
        self.lesson_md.content = lesson_markdown(s.model)
        with self.quiet():
            self.basis_in.visible = s.paper_basis_usable
            self.basis_in.value = self.basis("y")
            basis = basis_choices(s.dims["e"], s.dims["p"])
            self.basis_pick.options = basis
            if self.basis_pick.value not in basis:
                self.basis_pick.value = "all"
                view = self.ctx.view_state
                view.arrows = replace(view.arrows, basis="all")
            units = Units.of(s.system.units)
            for field, label in ((self.force_in, f"Force (fx, fy, fz) ({units.force})"),
                                 (self.moment_in, f"Moment (mx, my, mz) ({units.torque})")):
                if field.label != plain_text(label):
                    field.label = plain_text(label)
            w = s.spatial(s.system.wrench if s.wrench is None else s.wrench)
            self.force_in.value = tuple(float(v) for v in w[:3])
            self.moment_in.value = tuple(float(v) for v in w[3:6])

    def rebuild_sliders(self) -> None:
        """One slider per y and z, over a range that holds the load share and the current values."""
        for handle in self.sliders:
            handle.remove()
        self.sliders = []
        ctx = self.ctx
        s = ctx.session
        dec = s.decomposition
        force_span = max(5.0 * float(np.abs(dec.t_p).max(initial=0.0)), 1.0)
        for kind, folder, which in (("y", self.y_folder, "E"), ("z", self.z_folder, "P")):
            basis = self.basis(kind)
            vec = s.y_in(basis) if kind == "y" else s.z_in(basis)
            if basis == "paper":  # a printed column may be long: the range holds the same forces
                printed = getattr(dec.paper_basis, which)
                columns = np.asarray(printed.columns, float)
                shortest = float(np.linalg.norm(columns, axis=0).min(initial=1.0))
                units, names = printed.units, [f"paper {which}{k + 1}" for k in range(vec.size)]
                span = round_up(max(force_span / max(shortest, 1e-300), 1.2 * float(np.abs(vec).max(initial=0.0))))
            else:
                columns = dec.E if which == "E" else dec.P
                units, names = coordinate_units(dec, which), dec.basis_labels(which)
                span = round_up(max(force_span, 1.2 * float(np.abs(s.y).max(initial=0.0)),
                                    1.2 * float(np.abs(s.z).max(initial=0.0))))
            with folder:
                if vec.size == 0:
                    self.sliders.append(ctx.client.gui.add_markdown(
                        "none: " + ("the joints cannot change any internal force" if kind == "y"
                                    else "every internal force is active")))
                for k in range(min(vec.size, MAX_SLIDERS)):
                    unit = units[k] if k < len(units) else ""
                    label = plain_text(f"{kind}{k + 1} ({names[k]}{', ' + unit if unit else ''})")
                    sl = ctx.client.gui.add_slider(label, min=-span, max=span, step=span / 1000,
                                                   initial_value=zero_small(float(vec[k]), span),
                                                   hint=plain_text(self._slider_hint(kind, which, k, basis, columns,
                                                                                     unit), limit=0))
                    sl.on_update(ctx.guarded(lambda ev, kind=kind, k=k: self.set_slider(kind, k, ev.target.value)))
                    self.sliders.append(sl)
                if vec.size > MAX_SLIDERS:
                    self.sliders.append(ctx.client.gui.add_markdown(
                        f"{kind}{MAX_SLIDERS + 1} … {kind}{vec.size}: not shown as sliders (at most "
                        f"{MAX_SLIDERS} per basis; set them with a link's `{kind}=` or the REST API)"))
                if kind == "y" and s.paper_basis_usable:
                    self.coordinates_md = ctx.client.gui.add_markdown("")
                    self.sliders.append(self.coordinates_md)
        self._show_coordinates()

    def _slider_hint(self, kind: str, which: str, k: int, basis: str, columns: np.ndarray, unit: str) -> str:
        """The tooltip of slider ``k``: what the coordinate is and its unit."""
        s = self.ctx.session
        what = "active internal force (eq. 25: the joints can change it)" if which == "E" else \
            "preload (eq. 27: no joint command changes it)"
        col = columns[:, k] if k < columns.shape[1] else np.zeros(0)
        if basis == "paper":
            entries = _grouped(col, s.system.layout, max(float(np.abs(col).max(initial=0.0)), 1e-300))
            why = ("it acts on torques only, so its entries are pure numbers and" if "·" in unit else
                   "its force entries are pure numbers, so")
            return (f"{kind}{k + 1}: coordinate along column {k + 1} of {which} as the paper prints it, {entries}; "
                    f"t = t_p + E y + P z. {why.capitalize()} {kind}{k + 1} is in {unit or 'the unit of t'}.")
        dec = s.decomposition
        anchor = dec.basis_labels(which)[k]
        kind_of = dec.layout[(dec.E_pivots if which == "E" else dec.P_pivots)[k]]["kind"]
        return (f"{kind}{k + 1}: coordinate of the {what} along column {k + 1} of the engine's {which} "
                f"(unit length, anchored to {anchor}: a {kind_of} component, so {kind}{k + 1} is in "
                f"{unit or 'its unit'}); t = t_p + E y + P z.")

    def _show_coordinates(self) -> None:
        """The line under the y sliders: y (and z) in both bases when the model prints one."""
        md = getattr(self, "coordinates_md", None)
        s = self.ctx.session
        if md is None or not any(h is md for h in self.sliders) or not s.paper_basis_usable:
            return
        units = s.decomposition.paper_basis.E.units
        y_paper = s.y_in("paper")
        scale = max(float(np.abs(y_paper).max(initial=0.0)), float(np.abs(s.y).max(initial=0.0)), 1e-300)
        unit = units[0] if units and len(set(units)) == 1 else ""
        engine = values_with_units([f"{zero_small(v, scale) + 0.0:.4g}" for v in s.y],
                                   coordinate_units(s.decomposition, "E"))
        md.content = (f"y in the paper's basis = ({', '.join(f'{zero_small(v, scale) + 0.0:.4g}' for v in y_paper)})"
                      f"{' ' + md_text(unit) if unit else ''}; in the engine's = {md_text(engine, 0)}")

    def show_table(self, rows: list[ContactRow], t: Optional[np.ndarray] = None) -> None:
        """The contact-force table (and, with ``t``, its components in the model's order of t)."""
        units = self.ctx.session.system.units
        f, length = md_text(units["force"]), md_text(units["length"])
        lines = [f"**Contact forces** ({f}; torsion about the normal {f}·{length}; margin: angle to the cone, "
                 "rad)", "",
                 "| contact | model | normal | tangential | torsion | margin | ok |", "|---|---|---|---|---|---|---|"]
        scale = max((max(abs(r.normal_force), abs(r.tangential_force)) for r in rows), default=0.0)
        for r in rows:  # rounding noise (below the rank tolerance of the largest force) is shown as 0
            lines.append(f"| {md_text(r.name)} | {md_text(r.model)} | {zero_small(r.normal_force, scale):.4g} | "
                         f"{zero_small(r.tangential_force, scale):.4g} | {zero_small(r.torque, scale):.3g} | "
                         f"{zero_small(r.margin, 1.0):.3g} | {swatch(r.state)} {'✓' if r.inside else '✗'} |")
        if t is not None:
            layout = self.ctx.session.system.layout
            t = np.asarray(t, float)
            tscale = float(np.abs(t).max(initial=0.0))
            order = " ".join(f"{e['contact']}.{e['component']}" for e in layout)
            lines += ["", f"<span title='components in the model&#39;s order: {md_attr(order, limit=0)}'>"
                          f"**t** = {_grouped(t, layout, tscale)}</span>"]
        self.table_md.content = "\n".join(lines)

    # ----------------------------------------------------------------- draft
    def show_draft(self, line: str) -> None:
        """A draft (no contacts yet): the lesson, no sliders, no table (no other model's numbers)."""
        gui = self.ctx.client.gui
        self.lesson_md.content = lesson_markdown(self.ctx.session.model)
        for handle in self.sliders:
            handle.remove()
        self.sliders = []
        for folder in (self.y_folder, self.z_folder):
            with folder:
                self.sliders.append(gui.add_markdown("none yet: the model has no contacts"))
        self.table_md.content = f"**Contact forces:** none yet. {line}"

    def end_draft(self) -> None:
        """The model decomposes again (:meth:`refresh` and :meth:`rebuild_sliders` draw it)."""


def lesson_markdown(model: dict) -> str:
    """The Lesson folder's Markdown: the model's lesson (:func:`~grasp_explorer.frontend.text.md_lesson`:
    its emphasis, code and lists, no HTML, links or images), or a line saying it has none."""
    lesson = model.get("lesson")
    return md_lesson(lesson) if isinstance(lesson, str) and lesson.strip() else "(this model has no lesson)"


def _grouped(v: np.ndarray, layout: list, scale: float) -> str:
    """``v`` (one entry per component of t) as the paper prints it: groups of one contact's forces, then
    the torques, separated by │; rounding noise (below 1e-9 of ``scale``) as 0."""
    groups: list[list[str]] = []
    previous = None
    for x, e in zip(v, layout):
        key = (e["contact"], e["kind"]) if e.get("kind") == "force" else ("torques", e.get("kind"))
        if key != previous:
            groups.append([])
            previous = key
        groups[-1].append(f"{zero_small(float(x), scale) + 0.0:.3g}")
    return "(" + " │ ".join(" ".join(g) for g in groups) + ")"

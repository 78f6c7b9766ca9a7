"""The *Explore* tab: the lesson, the y and z sliders, the external wrench, which arrows to draw and the contact-force table."""

from __future__ import annotations

from typing import Union

import numpy as np
import viser

from grasp_explorer.engine.contacts import zero_small

from ..inputs import number, round_up
from ..scene import FAMILIES, Arrows
from ..session import ContactRow
from .base import Quiet, TabContext

LEGEND = (
    "Arrows are forces on the object at their contact: a push ends there, a pull starts there.  \n"
    "Length = a short stub + a part proportional to |force| (a small force still shows as an arrow; "
    "longer is larger; the table gives the values).  \n"
    "<span style='color:#dc2828'>■</span> total t = t_p + E y + P z · "
    "<span style='color:#285adc'>■</span> load share t_p · "
    "<span style='color:#14a03c'>■</span> E basis · <span style='color:#c87800'>■</span> P basis · "
    "<span style='color:#9628be'>■</span> contact torques (thin) · "
    "<span style='color:#00bed2'>■</span> optimum over ker G (Optimise tab) · cones: "
    "<span style='color:#28be46'>■</span> inside, <span style='color:#e13232'>■</span> outside / pulling")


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
    def set_slider(self, kind: str, k: int, value: object) -> None:
        """Slider ``k`` (from 0) of ``kind`` ("y" or "z") moved to ``value``."""
        value = float(number(value, f"{kind}{k + 1}"))
        ctx = self.ctx
        with ctx.lock:
            vec = ctx.session.y if kind == "y" else ctx.session.z
            if k < vec.size:
                vec[k] = value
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
        if not self.quiet.on:
            self.ctx.redraw_forces()

    def arrows(self) -> Arrows:
        """The arrows chosen (the arrow scale checked)."""
        return Arrows(shown=frozenset(key for key, box in self.show.items() if box.value),
                      basis=self.basis_pick.value, gain=float(number(self.gain.value, "Arrow scale", 0.1, 5.0)))

    # ---------------------------------------------------------------- redraw
    def refresh(self) -> None:
        """The tab shows a new system: its lesson, its basis vectors and its wrench."""
        s = self.ctx.session
        self.lesson_md.content = s.model.get("lesson") or "(this model has no lesson)"
        with self.quiet():
            basis = ["all"] + [f"E{k + 1}" for k in range(s.dims["e"])] + [f"P{k + 1}" for k in range(s.dims["p"])]
            self.basis_pick.options = basis
            if self.basis_pick.value not in basis:
                self.basis_pick.value = "all"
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
        span = round_up(max(5.0 * float(np.abs(dec.t_p).max(initial=0.0)), 1.0,
                            1.2 * float(np.abs(s.y).max(initial=0.0)), 1.2 * float(np.abs(s.z).max(initial=0.0))))
        for kind, folder, vec, labels in (("y", self.y_folder, s.y, dec.basis_labels("E")),
                                          ("z", self.z_folder, s.z, dec.basis_labels("P"))):
            with folder:
                if vec.size == 0:
                    self.sliders.append(ctx.client.gui.add_markdown(
                        "none: " + ("the joints cannot change any internal force" if kind == "y"
                                    else "every internal force is active")))
                for k in range(vec.size):
                    sl = ctx.client.gui.add_slider(f"{kind}{k + 1} ({labels[k]})", min=-span, max=span,
                                                   step=span / 1000, initial_value=float(vec[k]))
                    sl.on_update(ctx.guarded(lambda ev, kind=kind, k=k: self.set_slider(kind, k, ev.target.value)))
                    self.sliders.append(sl)

    def show_table(self, rows: list[ContactRow]) -> None:
        """The contact-force table."""
        units = self.ctx.session.system.units
        f, length = units["force"], units["length"]
        lines = [f"**Contact forces** ({f}; torsion about the normal {f}·{length}; margin: angle to the cone, "
                 "rad)", "",
                 "| contact | model | normal | tangential | torsion | margin | ok |", "|---|---|---|---|---|---|---|"]
        scale = max((max(abs(r.normal_force), abs(r.tangential_force)) for r in rows), default=0.0)
        for r in rows:  # rounding noise (below the rank tolerance of the largest force) is shown as 0
            lines.append(f"| {r.name} | {r.model} | {zero_small(r.normal_force, scale):.4g} | "
                         f"{zero_small(r.tangential_force, scale):.4g} | {zero_small(r.torque, scale):.3g} | "
                         f"{zero_small(r.margin, 1.0):.3g} | {'✓' if r.inside else '✗'} |")
        self.table_md.content = "\n".join(lines)

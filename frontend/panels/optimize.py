"""The *Optimise* tab (Bicchi 1993, §6): sets y to the active internal force that keeps every contact
in its friction cone at least cost, optionally compared with the optimum over all of ker G (written
into the tab's view state, ``compare_t``, drawn in thin green arrows until the next edit)."""

from __future__ import annotations

import numpy as np

from grasp_explorer.engine.contacts import force_scale, zero_small
from grasp_explorer.engine.errors import error_text
from grasp_explorer.engine.paper_basis import coordinate_units

from ..compute import LIMITS, ComputeRefused, optimize_model
from ..inputs import number
from ..text import MAX_MESSAGE, md_text, plain_text
from ..units import Units, joint_types, values_with_units
from .base import DraftHold, TabContext


class OptimizePanel:
    """The Optimise tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self._draft = DraftHold()
        gui = ctx.client.gui
        self.objective = gui.add_dropdown("Objective", ["torque", "min_squeeze", "max_margin"], initial_value="torque")
        self.cone = gui.add_dropdown("Friction cone", ["pyramid", "exact"], initial_value="pyramid")
        self.facets = gui.add_slider("Pyramid facets", min=3, max=64, step=1, initial_value=8)
        self.f_min = gui.add_number("Minimum normal force (N)", 0.0, min=0.0, step=0.01)
        self.compare = gui.add_checkbox("Compare with the optimum over ker G (A)", initial_value=False)
        self.button = gui.add_button("Optimise y")
        self.button.on_click(ctx.guarded(lambda _: self.solve()))
        self.result_md = gui.add_markdown("Sets the y sliders to the active internal force that keeps every "
                                          "contact compressive and inside its friction cone at least cost "
                                          "(§6). *torque*: V = τᵀτ; *min_squeeze*: least normal forces; "
                                          "*max_margin*: the largest common margin.")

    def solve(self) -> None:
        """Optimise y with the panel's settings; the sliders and arrows show the optimum."""
        from grasp_explorer.engine import ModelError
        from grasp_explorer.engine.optimize import contacts_on_the_edge, optimize

        ctx = self.ctx
        with ctx.lock:
            s = ctx.session
            kwargs = dict(objective=self.objective.value, cone=self.cone.value,
                          facets=int(number(self.facets.value, "Pyramid facets", 3, 64)),
                          f_min=number(self.f_min.value, "Minimum normal force", 0.0),
                          z=s.z, wrench=s.wrench)
            try:
                if ctx.compute.in_process(s.dims["t"]):
                    res = optimize(s.system, s.decomposition, **kwargs)
                    over_a = optimize(s.system, s.decomposition, space="A", **kwargs) if self.compare.value else None
                else:  # a large model: in a worker, under the server's bounds (its deadline, a heavy slot)
                    res, over_a = ctx.bounded("the optimum", optimize_model, s.model, LIMITS, kwargs,
                                              bool(self.compare.value), ask="fewer pyramid facets, or no comparison")
            except ModelError as exc:
                ctx.show_error(error_text(exc))
                return
            except ComputeRefused as exc:
                ctx.show_error(str(exc), edit=False)
                return
            ctx.show_error(None)
            ctx.view_state.compare_t = None if over_a is None else np.asarray(over_a.t, float)
            q = res.quality
            bad = ", ".join(md_text(name) for name in sorted({v["contact"] for v in res.violated})) or "none"
            y_scale = force_scale(res.y)
            cost = zero_small(res.cost, max(abs(res.cost), force_scale(res.t) ** 2))
            unloaded, on_surface = contacts_on_the_edge(res.contacts) if res.feasible else ([], [])
            verdict = ("Feasible only on the edge" if unloaded or on_surface else "Feasible") if res.feasible \
                else "Infeasible"
            units = Units.of(s.system.units)
            cost_text = f"cost = {cost:.4g} {md_text(units.cost(res.objective, joint_types(s.drawn_model)))}"
            y_text = values_with_units([f"{zero_small(v, y_scale) + 0.0:.4g}" for v in res.y],
                                       coordinate_units(s.decomposition, "E"))
            lines = [f"**{verdict}** — {md_text(res.objective)}, "
                     f"{md_text(res.cone)} cone" + (f" ({res.facets} facets)" if res.cone == "pyramid" else "")
                     + f", solver {md_text(res.solver)}",
                     f"{cost_text}; least friction margin = {zero_small(q['friction_margin'], 1.0):.3g} rad"
                     if q.get("friction_margin") is not None else cost_text,
                     f"y = {md_text(y_text, 0)} (the engine's basis)",
                     f"contacts that cannot be satisfied: {bad}",
                     f"quality: σ_min(G) = {q['sigma_min_G']:.3g} (G as the model gives it: 1 in its force rows, "
                     f"{md_text(units.length)} in its moment rows), isotropy σ_min/σ_max = {q['isotropy_G']:.3g} "
                     f"(a ratio), Ferrari–Canny ε = {q['ferrari_canny_epsilon']:.3g} per unit normal force "
                     f"({md_text(q['ferrari_canny_note'], MAX_MESSAGE)})"]
            if over_a is not None:
                lines.append(f"over ker G: cost {over_a.cost:.4g} {md_text(units.cost(res.objective, joint_types(s.drawn_model)))}, "
                             + ("realisable by the joints" if over_a.realisable else
                                f"**not realisable** (needs preload of norm {np.linalg.norm(over_a.outside_E):.3g} {md_text(units.force)}) "
                                "— thin green arrows"))
            lines += [f"- {md_text(w, MAX_MESSAGE)}" for w in res.warnings]
            self.result_md.content = "  \n".join(lines)
            ctx.set_y(np.array(res.y, dtype=float))

    def refresh(self) -> None:
        """A new system: the minimum normal force's label names its force unit."""
        label = plain_text(f"Minimum normal force ({Units.of(self.ctx.session.system.units).force})")
        if self.f_min.label != label:
            self.f_min.label = label

    # ----------------------------------------------------------------- draft
    def show_draft(self, line: str) -> None:
        """A draft (no contacts yet): nothing to optimise; *Optimise y* waits for a contact."""
        self.result_md.content = line
        self.ctx.view_state.compare_t = None
        self._draft.hold(self.button)

    def end_draft(self) -> None:
        self._draft.release()

"""The force arrows of one picture, drawn from a :class:`~grasp_explorer.frontend.view_state.ForceFrame`
given to it (this room reads no session): the contact forces t (Bicchi 1993 eq. 31), the load share
t_p = −G_K^R w, the basis vectors of E and P (the active and preload internal forces, eqs. 25 and 27)
chosen on the Explore tab, the torques of the contacts that transmit a moment, the optimum over ker G
to compare with, the basis vectors' and magnitudes' labels, and the friction cones coloured by the
frame's contact rows.

Every arrow is at least :data:`~grasp_explorer.frontend.scene.style.ARROW_STUB` long, and longer means
larger; where it is drawn is :mod:`~grasp_explorer.frontend.scene.arrows`' rule.  The arrows of a family
are one node whose points are updated in place (an animation draws them every frame).
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np

from grasp_explorer.engine.linalg import first_minimum

from ..view_state import FAMILIES, Arrows, ForceFrame
from .arrows import ArrowRule, force_arrows
from .mechanism import Mechanism
from .nodes import NodeSet, alive, points_shape, shown, update_points, world_position
from .style import COLORS, SceneStyle, basis_color

#: One family's arrows to draw: per vector, (t-like vector, length per force unit, colour, tag).
Vectors = list[tuple[np.ndarray, float, tuple[int, int, int], str]]
#: The arrow nodes, one per family and one per family's torques, and the comparison's.
ARROW_FAMILIES = ("t_p", "t", "E", "P", "torque_t_p", "torque_t", "torque_E", "torque_P", "A")


def arrow_unit(style: SceneStyle, arrows: Arrows, peak: float) -> float:
    """Display length per force unit beyond an arrow's stub: ``1 / arrows.scale`` with a fixed scale,
    else such that the largest force ``peak`` is drawn ``arrow_full × gain`` long."""
    if arrows.scale is not None:
        return 1.0 / arrows.scale
    L = style.arrow_full * arrows.gain  # display length of the largest force
    return max(L - style.arrow_stub, 0.5 * L) / peak


class Forces:
    """The arrows and force labels of the current drawing."""

    def __init__(self, nodes: NodeSet, style: SceneStyle) -> None:
        self.nodes, self.style = nodes, style
        self.arrow_nodes: dict[str, Any] = {}
        self.labels: dict[str, Any] = {}  # the basis vectors' and magnitudes' labels, by key
        self._basis_cache: Optional[tuple] = None
        self._moments: Optional[tuple] = None
        #: The force units per scene unit of the last picture's arrows (None: none drawn yet).
        self.scale: Optional[float] = None

    def reset(self) -> None:
        """A new drawing: no arrow node and no force label yet."""
        self.arrow_nodes = {family: None for family in ARROW_FAMILIES}
        self.labels = {}

    def draw(self, frame: ForceFrame, arrows: Arrows, mech: Mechanism, rule: ArrowRule, at: np.ndarray,
             on: Callable[[str], bool], force_unit: str, peak: Optional[float] = None) -> None:
        """The arrows of ``frame`` at the contacts drawn at ``at`` (display units), at ``arrows.scale``
        (a fixed scale) or else scaled to ``peak`` (default: the largest of t and t_p); ``frame.compare_t`` in thinner green arrows; the cones coloured
        by ``frame.rows``; ``on(group)``: whether a label group is shown."""
        t = np.asarray(frame.t, float)
        if peak is None:
            peak = max(float(np.abs(t).max(initial=0.0)), float(np.abs(frame.t_p).max(initial=0.0)), 1e-12)
        unit = arrow_unit(self.style, arrows, peak)
        self.scale = 1.0 / unit
        fam = {"t": [(t, unit, COLORS["t"], "t")], "t_p": [(frame.t_p, unit, COLORS["t_p"], "t_p")]}
        wanted: dict[str, tuple[str, np.ndarray]] = {}
        magnitudes = on("magnitudes")  # their texts are only needed when shown
        mags = magnitudes or any(key.startswith("mag/") for key in self.labels)  # labels to keep up
        if self._moments is None or self._moments[0] is not mech.M:  # no contact transmits a moment: no torques
            self._moments = (mech.M, bool(np.any(mech.M)))
        for key, _label in FAMILIES:
            vectors = (fam[key] if key in fam else self._basis_arrows(key, arrows, mech)) if key in arrows.shown else []
            self._family(key, vectors, mech, rule, at, wanted, mags, magnitudes, force_unit)
        self._compare(frame, mech, rule, at, unit, peak)
        if wanted or self.labels:
            self._set_labels(wanted, on)
        self._color_cones(frame, mech)

    def _family(self, key: str, vectors: Vectors, mech: Mechanism, rule: ArrowRule, at: np.ndarray,
                wanted: dict[str, tuple[str, np.ndarray]], mags: bool, magnitudes: bool, force_unit: str) -> None:
        """The arrows (and torques) of one family's ``vectors``; the labels they want go into ``wanted``."""
        force_pts, force_cols, torque_pts, torque_cols = [], [], [], []  # arrays of arrows (n, 2, 3), per vector
        for vec, gain, color, tag in vectors:
            F = mech.F @ vec  # (contacts, 3): the force at each
            fls = np.sqrt(np.einsum("ij,ij->i", F, F))
            scale_ref = float(np.abs(vec).max(initial=0.0)) or 1.0
            best, best_len = None, 0.0
            drawn = np.flatnonzero(fls > 1e-9 * scale_ref)
            if drawn.size:
                fl = fls[drawn]
                tails, tips, outers = force_arrows(rule, mech.normals, drawn, at[drawn], F[drawn] / fl[:, None],
                                                   self.style.arrow_stub + gain * fl, key == "t_p")
                force_pts.append(np.stack([tails, tips], axis=1))
                force_cols.extend([color] * drawn.size)
                lengths = gain * fl
                longest = first_minimum(-lengths, 1e-9 * float(lengths.max()))  # first of the tied
                if lengths[longest] > best_len * (1.0 + 1e-9):  # a tie keeps the earlier family
                    best, best_len = outers[longest], float(lengths[longest])
                if key == "t" and mags:
                    for i, f, outer in zip(drawn.tolist(), fl.tolist(), outers):
                        wanted[f"mag/{mech.contacts[i]['name']}"] = (f"{f:.3g} {force_unit}" if magnitudes else "", outer)
            if key in ("E", "P") and best is not None:
                wanted[f"basis/{tag}"] = (tag, best)
            if self._moments[1]:
                twists = self._torques(vec, gain, scale_ref, mech, at)
                torque_pts += twists
                torque_cols += [color] * sum(len(tw) for tw in twists)
        torques = np.concatenate(torque_pts) if torque_pts else []
        self._set_arrows(key, np.concatenate(force_pts) if force_pts else [], force_cols, self.style.shafts[key])
        self._set_arrows(f"torque_{key}", torques, torque_cols, self.style.thin_shaft)

    def _torques(self, vec: np.ndarray, gain: float, scale_ref: float, mech: Mechanism, at: np.ndarray) -> list:
        """The moments of ``vec`` at the contacts that transmit one, as arrows from the contact spheres."""
        Mo = mech.M @ vec
        mls = np.sqrt(np.einsum("ij,ij->i", Mo, Mo))
        twist = np.flatnonzero((mls > 1e-9 * scale_ref) & (gain * mls * mech.k > 1e-4))
        if not twist.size:
            return []
        base = at[twist] + self.style.sphere_radius * Mo[twist] / mls[twist, None]
        return [np.stack([base, base + gain * Mo[twist] * mech.k], axis=1)]

    def _compare(self, frame: ForceFrame, mech: Mechanism, rule: ArrowRule, at: np.ndarray, unit: float,
                 peak: float) -> None:
        """The optimum over ker G (``frame.compare_t``) in thin green arrows, batched as the families."""
        compare_t, pts = frame.compare_t, []
        if compare_t is not None and np.shape(compare_t) == np.shape(frame.t):
            F = np.einsum("nij,j->ni", mech.F, np.asarray(compare_t, float))
            fls = np.sqrt(np.einsum("ij,ij->i", F, F))
            drawn = np.flatnonzero(fls > 1e-12 * peak)
            if drawn.size:
                fl = fls[drawn]
                tails, tips, _ = force_arrows(rule, mech.normals, drawn, at[drawn], F[drawn] / fl[:, None],
                                              self.style.arrow_stub + unit * fl, False)
                pts = np.stack([tails, tips], axis=1)
        self._set_arrows("A", pts, [COLORS["A"]] * len(pts), self.style.thin_shaft)

    def _color_cones(self, frame: ForceFrame, mech: Mechanism) -> None:
        """Each friction cone in the colour of its state (:attr:`ContactRow.state`: inside, on the
        boundary, outside, pulling)."""
        for i, c in enumerate(mech.contacts):
            h = mech.cone_handles.get(c["name"])
            if h is not None:
                color = COLORS[frame.rows[i].state]
                if tuple(h.color) != color:
                    h.color = color

    def _basis_arrows(self, key: str, arrows: Arrows, mech: Mechanism) -> Vectors:
        """The basis vectors of family ``key`` ("E" or "P") that ``arrows`` shows, each with its arrow scale
        (its largest contact force drawn ``basis_top`` × the arrow scale long), colour and tag; computed
        once per decomposition and choice (an animation draws them every frame)."""
        dec = mech.source.decomposition
        cache_key = (key, arrows.basis, arrows.gain)
        cache = self._basis_cache
        if cache is None or cache[0] is not dec or cache[1] is not mech.F:
            cache = self._basis_cache = (dec, mech.F, {})
        out = cache[2].get(cache_key)
        if out is None:
            M = np.asarray(dec.E if key == "E" else dec.P)
            out = cache[2][cache_key] = []
            top = self.style.basis_top * arrows.gain
            for j in range(M.shape[1]):
                if arrows.basis in ("all", f"{key}{j + 1}"):
                    vec = M[:, j]
                    fmax = float(np.linalg.norm(mech.F @ vec, axis=1).max(initial=0.0))
                    out.append((vec, max(top - self.style.arrow_stub, 0.5 * top) / max(fmax, 1e-12),
                                basis_color(key, j, M.shape[1]), f"{key}{j + 1}"))
        return out

    def _set_arrows(self, family: str, pts: Any, colors: list, shaft: float) -> None:
        """The arrows of ``family`` (``pts``: (n, 2, 3), an array or a list; ``colors``: n RGB tuples):
        their points updated in place, sent only when they changed (a new node when their number changes)."""
        name = f"/world/forces/{family}" if not family.startswith("torque_") else f"/world/torques/{family[7:]}"
        h = self.arrow_nodes.get(family)
        if not alive(h):
            h = None
        if len(pts) == 0:
            if h is not None:
                h.visible = False
            return
        arr = np.asarray(pts, dtype=np.float32)
        if arr is pts:  # the message keeps its own copy
            arr = arr.copy()
        if h is not None and points_shape(h) == arr.shape:
            update_points(h, arr, colors)
            h.visible = True
            return
        h = self.arrow_nodes[family] = self.nodes.add("arrows", name, arr, np.asarray(colors, dtype=np.uint8),
                                                      shaft_radius=shaft, head_radius=self.style.head_radius * shaft,
                                                      head_length=self.style.head_length * shaft)
        h._drawn_colors = list(colors)

    def _set_labels(self, wanted: dict[str, tuple[str, np.ndarray]], on: Callable[[str], bool]) -> None:
        """Labels of the basis vectors (E1, P2, …) at their longest arrow's tail, and optional magnitudes of t."""
        st = self.style
        for key, (text, pos) in wanted.items():
            group = "magnitudes" if key.startswith("mag/") else "forces"
            visible = on(group)
            h = self.labels.get(key)
            if not alive(h):
                if not visible:
                    continue
                h = self.nodes.add("label", f"/world/force_labels/{key}", text, position=tuple(pos),
                                   font_screen_scale=st.label_scale * (st.magnitude_scale if group == "magnitudes" else 1.0),
                                   anchor="center-center")
                self.labels[key] = h
            h._wanted = True
            if visible:
                h.position = tuple(pos)
                if h.text != text:
                    h.text = text
            h.visible = visible
        for key, h in self.labels.items():
            if key not in wanted and alive(h):
                h._wanted = False
                h.visible = False

    def set_visible(self, group: str, on: bool) -> None:
        """Show or hide the force labels of ``group`` ("forces" or "magnitudes")."""
        for key, h in self.labels.items():
            if (key.startswith("mag/") == (group == "magnitudes")) and alive(h):
                h.visible = bool(on) and getattr(h, "_wanted", True)

    def label_points(self, client: Any) -> list[tuple[str, str, np.ndarray]]:
        """The force labels shown now, as ``(group, text, world position)``."""
        return [("magnitudes" if key.startswith("mag/") else "forces", h.text, world_position(client, h))
                for key, h in self.labels.items() if shown(h) and h.text]

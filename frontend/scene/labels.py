"""The scene's labels: where each goes (:func:`place_labels`, pure numpy on screen coordinates), the label
nodes of the contacts, joints, links and fixed links laid out on the fitted view (:class:`Labels`), leader
lines to labels that had to go far, and the labels' world positions for a figure.

A label's node is a child of its element's link frame (or of no frame), whose pose is the identity at rest,
so that a label moves with its link; see :func:`resend_labels` for why new labels' positions are sent twice.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np

from grasp_explorer.engine.linalg import first_minimum

from .arrows import ArrowRule, force_arrow
from .camera import Projector
from .mechanism import Mechanism
from .nodes import NodeSet, alive, resend_position, shown, world_position
from .style import COLORS, COST_TIE, EXACT_PUSH_LABELS, LABEL_ORDER, LABEL_RESEND_S, LEADER_PX, SceneStyle

#: The cost of a label box no nearer its own element than another of its kind (all but forbidden), and
#: by how many pixels its own must be nearer.
WRONG_ELEMENT = 400.0
NEARER_PX = 2.0
#: The same for a label far enough to get a leader line (the line names its element).
LEADER_WRONG = 20.0
#: The 16 directions and the rings (pixels beyond an element's glyph) a label's candidate places are on.
_ANGLES = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
_DIRS = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], 1)
_RINGS = np.array([6.0, 18.0, 34.0, 54.0, 80.0, 112.0, 150.0, 200.0, 260.0, 330.0, 420.0])


@dataclass
class LabelSpot:
    """A label the scene drew: its group, its element's name, its text and where it is (display units, at rest)."""

    group: str
    element: str
    text: str
    anchor: np.ndarray  # the element's point the label belongs to
    position: np.ndarray  # where the label is drawn (near the anchor)
    handle: Any = None


def _unit_2(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


class _Placement:
    """One run of :func:`place_labels`: its inputs and the boxes' centres ``out`` as they are placed."""

    def __init__(self, anchors: np.ndarray, halves: np.ndarray, radii: np.ndarray, shown: np.ndarray,
                 obstacles: list[tuple[np.ndarray, float, float]], centre: np.ndarray, bounds: np.ndarray,
                 leader: float, kinds: Optional[np.ndarray] = None) -> None:
        n = len(anchors)
        self.anchors, self.halves, self.radii, self.shown = anchors, halves, radii, shown
        self.kinds = np.zeros(n, int) if kinds is None else np.asarray(kinds)
        self.centre, self.leader = centre, leader
        self.lo, self.hi = bounds
        self.out = anchors.copy()
        self.obs_p = np.array([o[0] for o in obstacles]).reshape(-1, 2)
        self.obs_r = np.array([o[1] for o in obstacles])
        self.obs_w = np.array([o[2] for o in obstacles])
        self.own = np.zeros((n, len(obstacles)), bool)
        for a in range(n):  # an element's own glyph is obstacle ``a`` (the first n obstacles are the glyphs)
            if a < len(obstacles):
                self.own[a, a] = True

    def candidates(self, a: int) -> np.ndarray:
        """Label ``a``'s candidate centres: rings of 16 directions around its element, nearest first."""
        h = self.halves[a]
        support = np.abs(_DIRS) @ h
        ring = _RINGS if self.shown[a] else _RINGS[:4]  # a hidden label: near its element, clear of the shown ones
        c = self.anchors[a] + (_DIRS[None] * (ring[:, None, None] + self.radii[a] + support[None, :, None])).reshape(-1, 2)
        return np.clip(c, self.lo + h, self.hi - h)

    def cheap_costs(self, a: int, c: np.ndarray, placed: list[int]) -> np.ndarray:
        """The cheap terms of each candidate's cost: overlapping a placed box (all but forbidden), the
        distance from the element (a leader beyond ``leader``) and facing the picture's centre."""
        h, anchor = self.halves[a], self.anchors[a]
        total = np.zeros(len(c))
        if placed:
            pc, ph = self.out[placed], self.halves[placed]
            over = (h[None, None] + ph[None] + 4.0) - np.abs(c[:, None] - pc[None])  # (M, P, 2)
            hit = (over[..., 0] > 0) & (over[..., 1] > 0)
            total += (1e3 + np.where(hit, over[..., 0] * over[..., 1], 0.0).sum(1) * 0.1) * hit.any(1)
        gap = np.linalg.norm(np.maximum(np.abs(c - anchor) - h, 0.0), axis=1)
        total += 0.05 * gap + 2.0 * (gap > self.leader)
        kin = np.flatnonzero(self.kinds == self.kinds[a])
        kin = kin[np.linalg.norm(self.anchors[kin] - anchor, axis=1) > NEARER_PX]  # (elements at one place: none nearer)
        if kin.size:  # a box nearer another element of its kind than its own would name the wrong one
            other = np.linalg.norm(np.maximum(np.abs(c[:, None] - self.anchors[kin][None]) - h, 0.0), axis=2).min(1)
            # (a label that gets a leader line to its element names it by the line: less forbidden)
            total += np.where(gap > self.leader, LEADER_WRONG, WRONG_ELEMENT) * (other <= gap + NEARER_PX)
        away = anchor - self.centre
        if np.linalg.norm(away) > 1e-6:
            total += 0.6 * (1.0 - (c - anchor) @ _unit_2(away) / np.maximum(np.linalg.norm(c - anchor, axis=1), 1e-9))
        return total

    def best(self, a: int, c: np.ndarray, placed: list[int]) -> np.ndarray:
        """The candidate of least cost: the cheap terms for all, then the obstacles' (never negative) in
        chunks, cheapest first, until no chunk can do better.  Ties (costs within COST_TIE of the least: a
        symmetric picture) go to the first candidate in the candidates' own order, never to rounding."""
        h, total = self.halves[a], self.cheap_costs(a, c, placed)
        if not self.shown[a]:  # a hidden label: near its element, clear of the other labels (obstacles not weighed)
            return c[first_minimum(total, COST_TIE)]
        # Only the obstacles within reach of some candidate's box.
        near = np.all((self.obs_p >= c.min(0) - h - self.obs_r[:, None])
                      & (self.obs_p <= c.max(0) + h + self.obs_r[:, None]), axis=1)
        op, orad = self.obs_p[near], self.obs_r[near]
        w = np.where(self.own[a], 2.0 * self.obs_w, self.obs_w)[near]
        rank = np.argsort(total, kind="stable")
        cost = np.full(len(c), np.inf)
        found_cost = np.inf
        for start in range(0, len(rank), 16):
            chunk = rank[start:start + 16]
            if total[chunk[0]] > found_cost + COST_TIE:
                break
            extra = np.zeros(len(chunk))
            if len(op):
                reach = np.abs(c[chunk, None] - op[None]) - h  # (m, K, 2)
                inside = (reach[..., 0] < orad) & (reach[..., 1] < orad)
                extra = inside @ w
            cost[chunk] = total[chunk] + extra
            found_cost = min(found_cost, float(cost[chunk].min()))
        return c[first_minimum(cost, COST_TIE)]

    def greedy(self, order: list[int]) -> None:
        """Each label in ``order`` placed among those placed before it, then each shown one again among
        all the others."""
        shown = self.shown
        placed: list[int] = []
        for a in order:
            self.out[a] = self.best(a, self.candidates(a), [b for b in placed if shown[b] or not shown[a]])
            placed.append(a)
        for a in order:
            if shown[a]:
                self.out[a] = self.best(a, self.candidates(a), [b for b in order if b != a and shown[b]])

    def _overlapping(self, vis: list[int]) -> list[tuple[int, int]]:
        """The pairs of shown labels the push-apart pass checks."""
        if len(vis) <= EXACT_PUSH_LABELS:
            return [(a, b) for i, a in enumerate(vis) for b in vis[i + 1:]]
        vis_arr = np.array(vis, int)  # many labels: only the pairs that overlap as the pass starts
        d_all = np.abs(self.out[vis_arr][None] - self.out[vis_arr][:, None])
        h_all = self.halves[vis_arr][None] + self.halves[vis_arr][:, None] + 4.0
        hit = np.triu(np.all(h_all - d_all > 0, axis=2), 1)
        return [(vis[i], vis[j]) for i, j in zip(*np.nonzero(hit))]

    def push_apart(self, vis: list[int]) -> None:
        """What still overlaps: pushed apart, kept inside the bounds."""
        out, halves = self.out, self.halves
        for _ in range(200):
            moved = False
            for a, b in self._overlapping(vis):
                d = out[b] - out[a]
                over = halves[a] + halves[b] + 4.0 - np.abs(d)
                if over[0] > 0 and over[1] > 0:
                    axis = 1 if over[1] < over[0] - COST_TIE else 0  # a tie: along x
                    sign = 1.0 if d[axis] > 1e-6 else -1.0 if d[axis] < -1e-6 else (1.0 if (a + b) % 2 else -1.0)
                    step = np.zeros(2)
                    step[axis] = 0.5 * over[axis] + 0.5
                    out[a] -= sign * step
                    out[b] += sign * step
                    moved = True
            for a in vis:
                out[a] = np.clip(out[a], self.lo + halves[a], self.hi - halves[a])
            if not moved:
                break


def place_labels(anchors: np.ndarray, halves: np.ndarray, radii: np.ndarray, shown: np.ndarray,
                 priority: list[int], obstacles: list[tuple[np.ndarray, float, float]], centre: np.ndarray,
                 bounds: np.ndarray, leader: float = LEADER_PX, kinds: Optional[list[int]] = None) -> np.ndarray:
    """Screen centres of label boxes (half sizes ``halves``) beside their elements (``anchors``, glyphs of
    ``radii`` px), inside ``bounds`` ([[x_lo, y_lo], [x_hi, y_hi]]), no two shown ones overlapping.

    Greedy, then a pass that re-places each shown label among the others: each label takes the candidate
    (rings of 16 directions around its element, nearest first) of least cost, where a box overlapping a
    placed one is all but forbidden and covering an obstacle (an element, a link, a cone, an arrow),
    being far from the element, being no nearer it than another element of its ``kinds`` (default: all
    one kind) and facing the picture's centre cost.  Shown labels are placed first
    (by ``priority``, then the most crowded first); hidden ones after, clear of the shown ones.  What
    still overlaps is pushed apart, inside the bounds."""
    n = len(anchors)
    if n == 0:
        return anchors.copy()
    run = _Placement(anchors, halves, radii, shown, obstacles, centre, bounds, leader,
                     None if kinds is None else np.asarray(kinds, int))
    crowd = np.array([int(np.sum(np.linalg.norm(anchors - anchors[a], axis=1) < 200.0)) for a in range(n)])
    order = sorted(range(n), key=lambda a: (not shown[a], priority[a], -crowd[a], a))
    run.greedy(order)
    run.push_apart([a for a in order if shown[a]])
    return run.out


@dataclass(frozen=True)
class LabelItem:
    """A label to lay out: its group, element, node name, text and the element's point (display units)."""

    group: str
    element: str
    name: str
    text: str
    anchor: np.ndarray


def kept_places(memo: Optional[tuple], keys: tuple, anchors: np.ndarray, halves: np.ndarray, shown: np.ndarray,
                bounds: np.ndarray) -> Optional[np.ndarray]:
    """After a small edit (the same labels, the elements moved by a few pixels at most), the labels keep
    their places beside their elements (the last layout ``memo``), if they still neither overlap nor
    leave the canvas; else None."""
    if memo is None or memo[0] != keys or np.abs(memo[1] - anchors).max(initial=0.0) >= 3.0:
        return None
    screens = np.clip(anchors + memo[2], bounds[0] + halves, bounds[1] - halves)
    vis = np.flatnonzero(shown)
    d = np.abs(screens[vis, None] - screens[None, vis])
    need = halves[vis, None] + halves[vis][None] + 4.0
    clash = np.all(d < need, axis=2)
    np.fill_diagonal(clash, False)
    return None if clash.any() else screens


class Labels:
    """The labels of the mechanism's elements, laid out on the screen of the fitted view."""

    def __init__(self, nodes: NodeSet, style: SceneStyle) -> None:
        self.nodes, self.style = nodes, style
        self.spots: list[LabelSpot] = []
        self._memo: Optional[tuple] = None  # the last layout (see kept_places)

    def layout(self, items: list[LabelItem], on: Callable[[str], bool], proj: Projector, bounds: np.ndarray,
               centre: np.ndarray, obstacles: Callable[[np.ndarray, np.ndarray], list]) -> None:
        """Every label of ``items`` near its element and, on the screen of ``proj``, inside ``bounds``
        and apart from the others; ``obstacles(anchors, radii)``: what the labels should not cover."""
        st = self.style
        self.spots = []
        screen, depths = proj.project(np.array([it.anchor for it in items]).reshape(-1, 3))
        anchors = screen.reshape(-1, 2)
        halves = np.array([0.5 * np.array([(0.56 * len(it.text) + 1.0) * st.label_px, 1.45 * st.label_px])
                           for it in items]).reshape(-1, 2)
        radii = np.array([(st.sphere_radius if it.group == "contacts" else st.label_glyphs[it.group]) * proj.focal / z
                          for it, z in zip(items, depths)])
        visible = np.array([on(it.group) for it in items], bool)
        keys = tuple((it.name, it.text) for it in items) + (tuple(visible), tuple(bounds.ravel()))
        screens = kept_places(self._memo, keys, anchors, halves, visible, bounds)
        if screens is None:
            order = [LABEL_ORDER[it.group] for it in items]
            screens = place_labels(anchors, halves, radii, visible, order, obstacles(anchors, radii),
                                   proj.project(centre)[0][0], bounds, st.leader_px, kinds=order)
        self._memo = (keys, anchors, screens - anchors)
        for idx, (it, sp, z) in enumerate(zip(items, screens, depths)):
            x = proj.lift(sp, z)
            h = self.nodes.add("label", it.name, it.text, position=tuple(np.asarray(x)), font_screen_scale=st.label_scale,
                               anchor="center-center", visible=on(it.group))
            self.spots.append(LabelSpot(it.group, it.element, it.text, np.asarray(it.anchor, float),
                                        np.asarray(x, float), h))
            self._leader(it.name, anchors[idx], sp, halves[idx], radii[idx], z, x, proj)

    def _leader(self, name: str, a: np.ndarray, sp: np.ndarray, half: np.ndarray, radius: float, z: float,
                x: np.ndarray, proj: Projector) -> None:
        """A leader line from the element (screen ``a``) to its label's box (centre ``sp``), if the box
        ends farther than ``leader_px`` from it; a child of the label at ``x``."""
        gap = float(np.linalg.norm(np.maximum(np.abs(a - sp) - half, 0.0)))
        if gap <= self.style.leader_px:
            return
        d = a - sp
        edge = sp + d * min(half[0] / max(abs(d[0]), 1e-9), half[1] / max(abs(d[1]), 1e-9))
        near = a - _unit_2(d) * 0.5 * radius
        pts = [proj.lift(q, z) - x for q in (near, edge)]
        self.nodes.add("line_segments", f"{name}/leader", np.array([pts], np.float32), COLORS["leader"],
                       thickness=self.style.edge_thickness, thickness_units="screen")

    def set_visible(self, group: str, on: bool) -> None:
        """Show or hide the labels of ``group``."""
        for spot in self.spots:
            if spot.group == group and alive(spot.handle):
                spot.handle.visible = bool(on)

    def points(self, client: Any) -> list[tuple[str, str, np.ndarray]]:
        """The labels shown now, as ``(group, text, world position)``."""
        return [(spot.group, spot.text, world_position(client, spot.handle)) for spot in self.spots
                if spot.handle is not None and shown(spot.handle)]


def resend_labels(ref: "weakref.ReferenceType[Any]", names: frozenset[str]) -> None:
    """Send the positions of the labels ``names`` again, LABEL_RESEND_S after they were made.

    Viser's client (1.1) now and then loses the position of a label it has just made (seen when a
    preset comes back after others: the label shows at its parent's origin, several piled up there,
    while the server's position is right); the same position sent again once the client has made the
    label puts it back.  A daemon thread with a weak reference to the scene (a closed tab is freed at
    once); labels removed meanwhile are skipped."""
    start = time.monotonic()
    for at in LABEL_RESEND_S:
        time.sleep(max(0.0, start + at - time.monotonic()))
        scene = ref()
        if scene is None or scene.closed:
            return
        try:
            for spot in list(scene.labels):
                resend_position(spot.handle, names)
        except Exception:  # noqa: BLE001 - the client has gone: nothing to repair
            return
        del scene


def label_items(mech: Mechanism) -> list[LabelItem]:
    """The labels of the mechanism's contacts, joints, moving links and fixed links' blocks (one each; a
    robot's fixed body with meshes: one), in that order.

    A contact's label is not a child of the contact's frame (which sits at the contact): viser's client
    was seen to draw such labels at the wrong place after a preset change (the parent's transform applied
    late or not at all).  Every label's parent is the identity at rest (a link's frame, or no frame at
    all), so a label still moves with its link; see also :func:`resend_labels`."""
    k, geo = mech.k, mech.source.system.geometry
    items: list[LabelItem] = []
    for i, c in enumerate(mech.contacts):
        link = geo.contact_links[i]
        node = (f"/world/links/{link}/contact_labels/{c['name']}" if link in mech.link_handles
                else f"/world/fixed/{link}/contact_labels/{c['name']}")
        items.append(LabelItem("contacts", c["name"], node, c["name"], k * geo.contact_positions[i]))
    for j, joint in enumerate(mech.joints):
        items.append(LabelItem("joints", joint["name"], f"{mech.joint_base(joint)}/{joint['name']}/label",
                               joint["name"], k * geo.joint_origins[j]))
    for link in mech.link_handles:
        body = mech.link_bodies[link]
        p = body.vertices[np.argmin(np.linalg.norm(body.vertices - body.vertices.mean(0), axis=1))]
        items.append(LabelItem("links", link, f"/world/links/{link}/label", link, p))
    count: dict[str, int] = {}
    for link, c in mech.fixed_boxes:  # one label per block, beside it (a link's first: ``…/label``)
        n = count[link] = count.get(link, -1) + 1
        if n and link in mech.robot.bodies:  # a robot's fixed body is drawn whole (its meshes): one label
            continue
        items.append(LabelItem("fixed", link, f"/world/fixed/{link}/label{n or ''}", f"{link} (fixed)", c))
    return items


def label_obstacles(mech: Mechanism, rule: ArrowRule, t: np.ndarray, t_p: np.ndarray, proj: Projector,
                    anchors: np.ndarray, radii: np.ndarray, unit: Optional[float] = None,
                    extra: Optional[np.ndarray] = None) -> list[tuple[np.ndarray, float, float]]:
    """What a label should not cover, as (screen point, radius px, weight): the elements' glyphs
    (first, in the labels' order), the links, the fixed links' blocks, the friction cones, and the
    arrows (shafts and heads) of the contact forces ``t`` and, lighter, of the load share ``t_p`` (an
    animation moves from one to the other), ``unit`` display units per force unit beyond the stub
    (default: as :meth:`Forces.draw` scales them at unit gain), at rest; and the points ``extra``
    (the axis triad's)."""
    k, geo, st = mech.k, mech.source.system.geometry, mech.style
    obstacles: list[tuple[np.ndarray, float, float]] = [(sp, float(r), 6.0) for sp, r in zip(anchors, radii)]
    pts, rad, wts = [], [], []  # 3-D samples: point, radius (display units), weight

    def sample(a: np.ndarray, b: np.ndarray, r: float, w: float, step: float) -> None:
        for u in np.linspace(0.0, 1.0, max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)):
            pts.append(a + u * (b - a))
            rad.append(r)
            wts.append(w)

    for a, b in mech.link_segments:
        sample(a, b, st.link_radius, 1.0, st.obstacle_step)
    for c in [] if extra is None else extra:
        pts.append(c)
        rad.append(st.obstacle_arrow)
        wts.append(st.obstacle_weight)
    for _, c in mech.fixed_boxes:
        pts.append(c)
        rad.append(0.6 * st.fixed_box)
        wts.append(st.obstacle_weight)
    normals = mech.normals  # at rest
    peak = max(float(np.abs(t).max(initial=0.0)), float(np.abs(t_p).max(initial=0.0)), 1e-12)
    if unit is None:
        unit = max(st.arrow_full - st.arrow_stub, 0.5 * st.arrow_full) / peak
    for i in range(len(mech.contacts)):
        p = k * geo.contact_positions[i]
        mu = mech.friction[i]
        if mu is not None:
            for hgt in np.linspace(0.25, 1.0, 4) * st.cone_height:
                pts.append(p - hgt * normals[i])
                rad.append(max(mu * hgt, st.obstacle_arrow))
                wts.append(st.obstacle_weight)
    head = st.head_radius * max(st.shafts.values())
    for vec, weight in ((t, st.obstacle_weight), (t_p, 0.25 * st.obstacle_weight)):
        F = np.einsum("nij,j->ni", mech.F, vec)
        for i in range(len(mech.contacts)):
            fl = float(np.linalg.norm(F[i]))
            if fl > 1e-9 * peak:
                tail, tip, _ = force_arrow(rule, normals, i, k * geo.contact_positions[i], F[i] / fl,
                                           st.arrow_stub + unit * fl, False)
                sample(tail, tip, st.obstacle_arrow, weight, 0.5 * st.obstacle_arrow)
                body = (tip - tail) / max(float(np.linalg.norm(tip - tail)), 1e-12)
                sample(tip - st.head_length * max(st.shafts.values()) * body, tip, head, weight, 0.5 * head)
    if pts:
        q, z = proj.project(np.asarray(pts))
        obstacles += list(zip(q, np.asarray(rad) * proj.focal / z, wts))
    return obstacles

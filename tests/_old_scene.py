"""The 3-D scene of one tab: the object, contacts, mechanism, force arrows, friction cones, labels, gizmo, camera.

The scene is drawn in display units, :attr:`Scene.k` per model length unit, so that its bounding
box is 2 units across (:attr:`Scene.extent`) whatever the model's length unit; glyphs scale with
:attr:`Scene.scale`.  Arrows are forces on the object at their contact, drawn outside the object: a
push ends at the contact, a pull starts there; either stops just outside the friction cone so that the
direction reads, and every arrow is at least :data:`ARROW_STUB` long (longer means larger).

The scene graph (stable names, so a redraw replaces nodes instead of stacking them):

* ``/world/object`` (its edges as a child) moves with Δu;
* ``/world/links/<link>`` one frame per moving link, posed by the forward kinematics; the link's
  solid body, its joints (``…/joints/<joint>``) and their labels are children, so a pose is one
  transform per link;
* ``/world/contacts/<contact>`` one frame per contact (sphere, friction cone as children),
  posed with its link; a contact's label is ``/world/links/<link>/contact_labels/<contact>`` (or
  ``/world/fixed/<link>/contact_labels/<contact>``): every label's parent is the identity at rest;
* ``/world/fixed/<link>`` boxes where each fixed link holds its contacts and joints;
* ``<label node>/leader`` a line from an element to its label, when the label had to go far;
* ``/world/lights/*`` the key, fill and back lights and the sky and ambient light;
* ``/world/forces/*``, ``/world/torques/*`` arrows whose points are updated in place;
* ``/world/ghost/<link>`` the set-point links (translucent), shown by :meth:`Scene.show_pose`.

:meth:`Scene.draw_static` records every node it makes and removes, after drawing, those of the
previous model that the new one lacks: nothing of a previous preset stays behind.
"""

from __future__ import annotations

import colorsys
import hashlib
import math
import threading
import time
import weakref
from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np
import trimesh
import viser
from viser import _messages

from grasp_explorer.engine.contacts import component_direction, has_friction
from grasp_explorer.engine.linalg import first_minimum

from grasp_explorer.frontend.geometry import (LinkKinematics, friction_cone, quaternion_matrix, quaternions, rotation_vector,
                       shape_mesh)
from grasp_explorer.frontend.page import queue_of
from grasp_explorer.frontend.session import Session
from grasp_explorer.frontend.view_state import FAMILIES, LABEL_GROUPS, LABELS_OFF, Arrows, ContactRow  # noqa: F401 - re-exported

COLORS = {
    "t": (220, 40, 40), "t_p": (40, 90, 220), "E": (20, 160, 60), "P": (200, 120, 0),
    "torque": (150, 40, 190), "link": (70, 110, 200), "fixed": (120, 120, 120), "joint": (240, 140, 20),
    "object": (180, 200, 220), "A": (0, 190, 210), "inside": (40, 190, 70), "outside": (225, 50, 50), "normal": (90, 90, 90),
    "edge": (40, 60, 90), "ghost": (150, 150, 160), "leader": (50, 50, 50),
}
#: Solid colours of the kinematic chains (one per chain from a fixed link), muted so forces stand out.
CHAIN_COLORS = ((84, 110, 160), (60, 140, 130), (140, 100, 160), (160, 130, 70), (100, 140, 80), (160, 95, 95),
                (90, 130, 180), (120, 120, 80))
#: The camera's named views (:meth:`Scene.named_view`; the View panel's buttons).
NAMED_VIEWS = ("fit", "front", "side", "top", "model")
#: Label font: viser's screen-space labels are about 12 px at scale 1; this reads from the back row.
LABEL_SCALE = 2.0
LABEL_PX = 12.0 * LABEL_SCALE
#: The right-hand panel of viser's floating layout covers this much of a wide canvas (pixels).
PANEL_PX = 360
#: Labels keep this far (pixels) inside the visible canvas; one whose box ends farther than LEADER_PX
#: from its element gets a leader line to it.
LABEL_MARGIN_PX = 8.0
LEADER_PX = 44.0
#: Label placement costs (in pixel-like units) within this of each other tie; the first candidate wins.
COST_TIE = 1e-6
#: The order labels are placed in (first placed, nearest their elements).
LABEL_ORDER = {"contacts": 0, "fixed": 1, "joints": 2, "links": 3}
DEFAULT_FOV = 75.0 * np.pi / 180.0
#: The field of view the explorer gives the camera (narrow: little perspective distortion, face-on reads flat).
FOV = 40.0 * np.pi / 180.0
#: Every force arrow is at least this long (display units; the scene's diagonal is 2): its head and a
#: short shaft, so that a small force still reads as an arrow.  Beyond it the length grows in proportion
#: to the force (the largest force of a drawing gets the full length), so longer still means larger.
ARROW_STUB = 0.15
#: An arrow within this cosine of the direction of its contact's link is moved LINK_CLEAR beside the link.
LINK_ALONG_COS = float(np.cos(np.radians(25.0)))
LINK_CLEAR = 0.07
#: The edge of a fixed link's block (display units).
FIXED_BOX = 0.1
#: Light intensities (three.js units) of :meth:`Scene._draw_lights`.
LIGHTS = {"key": 1.9, "fill": 0.6, "back": 0.5, "sky": 0.5, "ambient": 0.2}

Guard = Callable[[Callable[..., None]], Callable[..., None]]


def panel_cover(width: float) -> float:
    """How many pixels, on the right of a canvas ``width`` pixels wide, viser's panel covers
    (:data:`PANEL_PX` on a wide canvas, none on a narrow one, where the panel folds away)."""
    return PANEL_PX if width > 1000 else 0.0


def basis_color(key: str, k: int, n: int) -> tuple[int, int, int]:
    """The hue of basis vector k (of n) of family ``key`` ("E": greens to cyans, "P": oranges to magentas)."""
    if key == "E":
        hue = (95 + (105 * k / max(n - 1, 1) if n > 1 else 0)) / 360
    else:
        hues = (30, 310, 50, 280, 15, 335)
        hue = hues[k % len(hues)] / 360
    r, g, b = colorsys.hsv_to_rgb(hue, 0.9, 0.78 - 0.12 * ((k // 6) % 2))
    return int(255 * r), int(255 * g), int(255 * b)


def quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation matrix (fast, for per-frame poses)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ((R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s)
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s)
    return tuple(float(v) for v in q)


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-15 else v


def _perpendicular(v: np.ndarray) -> np.ndarray:
    return _unit(np.cross(v, [1.0, 0, 0] if abs(v[0]) < 0.9 else [0, 1.0, 0]))


#: Where viser's client puts its camera before the server moves it.
VISER_DEFAULT_CAMERA = (3.0, 3.0, 3.0)


#: Seconds after a drawing that made new labels at which their positions are sent again (_resend_labels).
LABEL_RESEND_S = (0.5, 1.5)


def _resend_labels(ref: "weakref.ReferenceType[Scene]", names: frozenset[str]) -> None:
    """Send the positions of the labels ``names`` again, LABEL_RESEND_S after they were made.

    Viser's client (1.1) now and then loses the position of a label it has just made (seen when a
    preset comes back after others: the label shows at its parent's origin, several piled up there,
    while the server's position is right); the same position sent again once the client has made the
    label puts it back.  A daemon thread with a weak reference (a closed tab is freed at once); labels
    removed meanwhile are skipped."""
    start = time.monotonic()
    for at in LABEL_RESEND_S:
        time.sleep(max(0.0, start + at - time.monotonic()))
        scene = ref()
        if scene is None or scene.closed:
            return
        try:
            for spot in list(scene.labels):
                impl = spot.handle._impl if spot.handle is not None else None
                if impl is not None and impl.name in names and not impl.removed:
                    impl.api._queue_scene_message(
                        _messages.SetPositionMessage(impl.name, tuple(float(v) for v in impl.position)))
        except Exception:  # noqa: BLE001 - the client has gone: nothing to repair
            return
        del scene


def _camera_watchdog(ref: "weakref.ReferenceType[Scene]", timeout: float = 15.0) -> None:
    """Until the client's camera shows the fitted view (or ``timeout`` passes): a client whose camera
    still sits at viser's default gets the fitted view again.  A pose sent before the client's camera
    existed is dropped by the client, and the first camera report can come before the model is
    drawn, so neither the first draw nor that report is enough on its own.  Holds only a weak
    reference: a closed tab is freed at once."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(0.3)
        scene = ref()
        if scene is None or scene.closed:
            return
        view = scene.fitted
        try:
            position = np.asarray(scene.client.camera.position, float)
        except AssertionError:  # viser: no camera report from the client yet
            view = None
        if view is not None:
            if np.linalg.norm(position - np.asarray(view.position)) < 1e-3 * max(scene.extent, 1e-9):
                return
            if np.linalg.norm(position - np.asarray(VISER_DEFAULT_CAMERA)) < 1e-6:
                try:
                    scene.set_camera(view, reset=True)
                except Exception:  # noqa: BLE001 - the client is not ready or has gone: try again
                    pass
        del scene


def _set_reset_view(client: viser.ClientHandle, view: CameraView) -> None:
    """Make ``view`` the pose viser's "Reset View" returns to, for this client only.

    Viser keeps that pose in the client's initial-camera store, set by camera messages flagged
    ``initial`` (what :class:`viser.InitialCameraConfig` sends, but to every client).  A client whose
    store still holds viser's default also moves there as soon as its camera exists, so a tab that
    connects before the model is drawn still gets the fitted view.  Viser's message buffer keeps one
    message per redundancy key, and the key of a camera message ignores ``initial``: the live pose
    sent right after would cull these, so they get keys of their own."""
    queue = queue_of(client)
    if queue is None:  # tests' fake clients
        return
    for message in (_messages.SetCameraFovMessage(FOV, initial=True),
                    _messages.SetCameraUpDirectionMessage(tuple(map(float, view.up)), initial=True),
                    _messages.SetCameraLookAtMessage(tuple(map(float, view.target)), initial=True),
                    _messages.SetCameraPositionMessage(tuple(map(float, view.position)), initial=True)):
        object.__setattr__(message, "_cached_redundancy_key", type(message).__name__ + "-initial")
        queue(message)


def _digest(value: Any) -> bytes:
    """A fingerprint of a node's arguments (arrays by dtype, shape and bytes)."""
    h = hashlib.blake2b(digest_size=16)

    def feed(v: Any) -> None:
        if isinstance(v, np.ndarray):
            h.update(f"a{v.dtype}{v.shape}".encode())
            h.update(np.ascontiguousarray(v).tobytes())
        elif isinstance(v, (tuple, list)):
            h.update(b"(")
            for x in v:
                feed(x)
            h.update(b")")
        elif isinstance(v, dict):
            h.update(b"{")
            for k in sorted(v):
                h.update(str(k).encode())
                feed(v[k])
            h.update(b"}")
        else:
            h.update(repr(v).encode())
    feed(value)
    return h.digest()


def _cached_mesh(key: tuple, build: Callable[[], trimesh.Trimesh]) -> trimesh.Trimesh:
    """``build()``, remembered under ``key`` (an edit redraws the same links and joints)."""
    mesh = _MESHES.get(key)
    if mesh is None:
        if len(_MESHES) > 512:
            _MESHES.clear()
        mesh = _MESHES[key] = build()
    return mesh


_MESHES: dict[tuple, trimesh.Trimesh] = {}


def _capsules(segments: list[tuple[np.ndarray, np.ndarray]], radius: float) -> trimesh.Trimesh:
    """Solid capsules (a cylinder and two balls) along ``segments`` (cached)."""
    key = ("capsules", round(radius, 12), tuple(tuple(np.round(np.concatenate([a, b]), 12)) for a, b in segments))
    return _cached_mesh(key, lambda: _build_capsules(segments, radius))


def _cylinder(radius: float, a: np.ndarray, b: np.ndarray) -> trimesh.Trimesh:
    """A joint's cylinder from ``a`` to ``b`` (cached)."""
    key = ("cylinder", round(radius, 12), tuple(np.round(np.concatenate([a, b]), 12)))
    return _cached_mesh(key, lambda: trimesh.creation.cylinder(radius=radius, segment=np.array([a, b]), sections=24))


def _build_capsules(segments: list[tuple[np.ndarray, np.ndarray]], radius: float) -> trimesh.Trimesh:
    """Solid capsules (a cylinder and two balls) along ``segments``."""
    parts = []
    for a, b in segments:
        if np.linalg.norm(b - a) > 1e-9:
            parts.append(trimesh.creation.cylinder(radius=radius, segment=np.array([a, b]), sections=20))
        for p in (a, b):
            parts.append(trimesh.creation.icosphere(subdivisions=1, radius=radius * 1.05).apply_translation(p))
    return trimesh.util.concatenate(parts)


def _set_pose(handle: Any, position: Any, wxyz: Any) -> None:
    """Move a node, sending only what changed (cheaper than viser's setters' tolerance checks):
    ``position`` (3) and ``wxyz`` (4) are numpy vectors or sequences of floats."""
    impl = handle._impl
    if impl.removed:
        return
    position = tuple(position.tolist() if isinstance(position, np.ndarray) else map(float, position))
    wxyz = tuple(wxyz.tolist() if isinstance(wxyz, np.ndarray) else map(float, wxyz))
    cur_p, cur_q = impl.position, impl.wxyz
    queue = impl.api._queue_scene_message
    if position != tuple(cur_p.tolist()):
        cur_p[:] = position
        queue(_messages.SetPositionMessage(impl.name, position))
    if wxyz != tuple(cur_q.tolist()):
        cur_q[:] = wxyz
        queue(_messages.SetOrientationMessage(impl.name, wxyz))


#: Up to this many shown labels, the push-apart pass checks every pair in turn (each move seen by the
#: pairs after it); beyond, each pass pushes the pairs that overlap as it starts (numpy finds them),
#: so that hundreds of labels (a 200-contact upload) take milliseconds, not seconds.
EXACT_PUSH_LABELS = 48


def _place_labels(anchors: np.ndarray, halves: np.ndarray, radii: np.ndarray, shown: np.ndarray,
                  priority: list[int], obstacles: list[tuple[np.ndarray, float, float]], centre: np.ndarray,
                  bounds: np.ndarray, leader: float = LEADER_PX) -> np.ndarray:
    """Screen centres of label boxes (half sizes ``halves``) beside their elements (``anchors``, glyphs of
    ``radii`` px), inside ``bounds`` ([[x_lo, y_lo], [x_hi, y_hi]]), no two shown ones overlapping.

    Greedy, then a pass that re-places each shown label among the others: each label takes the candidate
    (rings of 16 directions around its element, nearest first) of least cost, where a box overlapping a
    placed one is all but forbidden and covering an obstacle (an element, a link, a cone, an arrow),
    being far from the element and facing the picture's centre cost.  Shown labels are placed first
    (by ``priority``, then the most crowded first); hidden ones after, clear of the shown ones.  What
    still overlaps is pushed apart, inside the bounds."""
    n = len(anchors)
    out = anchors.copy()
    if n == 0:
        return out
    ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang)], 1)
    rings = np.array([6.0, 18.0, 34.0, 54.0, 80.0, 112.0, 150.0, 200.0])
    obs_p = np.array([o[0] for o in obstacles]).reshape(-1, 2)
    obs_r = np.array([o[1] for o in obstacles])
    obs_w = np.array([o[2] for o in obstacles])
    own = np.zeros((n, len(obstacles)), bool)
    for a in range(n):  # an element's own glyph is obstacle ``a`` (the first n obstacles are the glyphs)
        if a < len(obstacles):
            own[a, a] = True
    crowd = np.array([int(np.sum(np.linalg.norm(anchors - anchors[a], axis=1) < 200.0)) for a in range(n)])
    order = sorted(range(n), key=lambda a: (not shown[a], priority[a], -crowd[a], a))
    lo, hi = bounds

    def candidates(a: int) -> np.ndarray:
        support = np.abs(dirs) @ halves[a]
        ring = rings if shown[a] else rings[:4]  # a hidden label: near its element, clear of the shown ones
        c = anchors[a] + (dirs[None] * (ring[:, None, None] + radii[a] + support[None, :, None])).reshape(-1, 2)
        return np.clip(c, lo + halves[a], hi - halves[a])

    def best(a: int, c: np.ndarray, placed: list[int]) -> np.ndarray:
        """The candidate of least cost: the cheap terms (overlaps, distance, side) for all, then the
        obstacles' (never negative) in chunks, cheapest first, until no chunk can do better."""
        h = halves[a]
        total = np.zeros(len(c))
        if placed:
            pc, ph = out[placed], halves[placed]
            over = (h[None, None] + ph[None] + 4.0) - np.abs(c[:, None] - pc[None])  # (M, P, 2)
            hit = (over[..., 0] > 0) & (over[..., 1] > 0)
            total += (1e3 + np.where(hit, over[..., 0] * over[..., 1], 0.0).sum(1) * 0.1) * hit.any(1)
        gap = np.linalg.norm(np.maximum(np.abs(c - anchors[a]) - h, 0.0), axis=1)
        total += 0.05 * gap + 2.0 * (gap > leader)
        away = anchors[a] - centre
        if np.linalg.norm(away) > 1e-6:
            total += 0.6 * (1.0 - (c - anchors[a]) @ _unit_2(away) / np.maximum(np.linalg.norm(c - anchors[a], axis=1), 1e-9))
        # Only the obstacles within reach of some candidate's box.
        near = np.all((obs_p >= c.min(0) - h - obs_r[:, None]) & (obs_p <= c.max(0) + h + obs_r[:, None]), axis=1)
        op, orad = obs_p[near], obs_r[near]
        w = np.where(own[a], 2.0 * obs_w, obs_w)[near]
        # Ties (costs within COST_TIE of the least: a symmetric picture) go to the first candidate in the
        # candidates' own order (nearest ring first, then direction), never to rounding.
        if not shown[a]:  # a hidden label: near its element, clear of the other labels (obstacles not weighed)
            return c[first_minimum(total, COST_TIE)]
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

    placed: list[int] = []
    for sweep in range(2):
        for a in order:
            if sweep == 0:
                others = [b for b in placed if shown[b] or not shown[a]]
            else:
                others = [b for b in order if b != a and (shown[b] or not shown[a])]
            if sweep and not shown[a]:
                continue
            out[a] = best(a, candidates(a), others)
            if sweep == 0:
                placed.append(a)
    vis = [a for a in order if shown[a]]
    vis_arr = np.array(vis, int)
    for _ in range(200):  # what still overlaps: pushed apart, kept inside the bounds
        moved = False
        if len(vis) > EXACT_PUSH_LABELS:  # many labels: only the pairs that overlap as the pass starts
            d_all = np.abs(out[vis_arr][None] - out[vis_arr][:, None])
            h_all = halves[vis_arr][None] + halves[vis_arr][:, None] + 4.0
            hit = np.triu(np.all(h_all - d_all > 0, axis=2), 1)
            pairs = [(vis[i], vis[j]) for i, j in zip(*np.nonzero(hit))]
        else:
            pairs = [(a, b) for i, a in enumerate(vis) for b in vis[i + 1:]]
        for a, b in pairs:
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
            out[a] = np.clip(out[a], lo + halves[a], hi - halves[a])
        if not moved:
            break
    return out


def _unit_2(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _rotation_quat(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """``quat(rotation_vector((x, y, z)))`` in plain floats: (cos θ/2, sin θ/2 · axis) for a rotation by θ
    below a right angle (an object's small motion), the matrix's quaternion beyond."""
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-15:
        return 1.0, 0.0, 0.0, 0.0
    if angle > 0.5 * math.pi:
        return quat(rotation_vector(np.array([x, y, z])))
    s = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), s * x, s * y, s * z


class _PosePlan:
    """Per drawing, what a pose needs: the model's batched kinematics, each moving link's handle and
    row, and each contact's row, position and normal at rest (model units)."""

    def __init__(self, model: dict, system: Any, handles: "dict[str, Any]") -> None:
        self.model, self.system, self.handles = model, system, handles
        self.kinematics = LinkKinematics(model)
        row = self.kinematics.row
        self.links = [(h, row.get(link, 0)) for link, h in handles.items()]
        self.link_rows = np.array([r for _, r in self.links], dtype=int)
        geo = system.geometry
        self.contact_rows = np.array([row.get(link, 0) for link in geo.contact_links], dtype=int)
        self.contact_positions = np.asarray(geo.contact_positions, float).reshape(-1, 3)
        self.contact_normals = np.asarray(geo.contact_normals, float).reshape(-1, 3)


class ContactView:
    """A contact as drawn: ``position`` is where it is now (display units); ``node`` its scene node
    (a child of its link's frame, so it moves with the link)."""

    def __init__(self, scene: "Scene", index: int, node: Any) -> None:
        self._scene, self._index, self.node = scene, index, node

    @property
    def position(self) -> np.ndarray:
        return np.array(self._scene._where[self._index])


@dataclass(frozen=True)
class CameraView:
    """A camera pose in display units."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]


@dataclass
class LabelSpot:
    """A label the scene drew: its group, its element's name, its text and where it is (display units, at rest)."""

    group: str
    element: str
    text: str
    anchor: np.ndarray  # the element's point the label belongs to
    position: np.ndarray  # where the label is drawn (near the anchor)
    handle: Any = None


class Scene:
    """``client.scene`` drawn for ``session``; clicks on the object go to ``on_object_click``.

    ``guarded`` wraps the scene's callbacks (see :meth:`grasp_explorer.frontend.tab.Tab.guarded`).
    """

    def __init__(self, client: viser.ClientHandle, session: Session, guarded: Guard,
                 on_object_click: Callable[[viser.SceneNodePointerEvent], None]) -> None:
        self.client = client
        self.session = session
        self.guarded = guarded
        self.on_object_click = on_object_click
        self.mesh = None  # the object's trimesh (model units)
        self.k = 1.0
        self.scale = 0.2
        self._extent = 2.0
        self.gizmo: Optional[viser.TransformControlsHandle] = None
        self.obj_handle: Optional[viser.MeshHandle] = None
        #: The contacts' frames (their ``position`` is where the contact is drawn, display units).
        self.contact_handles: dict[str, ContactView] = {}
        self.link_handles: dict[str, viser.FrameHandle] = {}
        self.ghost_handles: dict[str, viser.FrameHandle] = {}
        self.cone_handles: dict[str, viser.MeshHandle] = {}
        self.fixed_boxes: list[tuple[str, np.ndarray]] = []  # (fixed link, box centre in display units)
        self.labels: list[LabelSpot] = []
        self.label_on = {key: key not in LABELS_OFF for key, _ in LABEL_GROUPS}
        self.nodes: dict[str, Any] = {}  # every node of the current model, by name
        self._keys: dict[str, bytes] = {}  # the fingerprint of each node's arguments (see _add)
        self._previous: dict[str, Any] = {}  # while drawing: the nodes of the previous drawing
        self.fresh: set[str] = set()  # the nodes (re)created by the last drawing
        self.fitted: Optional[CameraView] = None
        self.model_view: Optional[CameraView] = None
        self._arrow_nodes: dict[str, Any] = {}
        self._force_labels: dict[str, Any] = {}
        self._ready = False
        #: The tab has closed (set by Tab.close): the scene's own threads send nothing more.
        self.closed = False
        self._lit = False  # the client's default lights and environment map switched off
        self._label_memo: Optional[tuple] = None  # the last layout (see _layout_labels)
        if getattr(client.camera, "on_update", None) is not None:  # a real client (tests use fakes too)
            threading.Thread(target=_camera_watchdog, args=(weakref.ref(self),), daemon=True,
                             name=f"camera-{getattr(client, 'client_id', '?')}").start()

    # --------------------------------------------------------------- helpers
    def _add(self, kind: str, name: str, *args: Any, **kwargs: Any) -> Any:
        """``client.scene.add_<kind>(name, …)``, recorded as a node of the current model.

        Scene updates are diffs: a node drawn before with the same arguments is kept as it is
        (nothing is sent); only new or changed nodes go to the client."""
        # A label is kept and moved when only its position changed (the layout follows the view).
        movable = kind == "label" and "position" in kwargs
        key = _digest((kind, args, {k: v for k, v in kwargs.items() if not (movable and k == "position")}))
        existing = self.nodes.get(name) or self._previous.get(name)
        if existing is not None and self._keys.get(name) == key and not existing._impl.removed:
            self.nodes[name] = existing
            if movable:
                _set_pose(existing, np.asarray(kwargs["position"], float), tuple(existing._impl.wxyz))
            return existing
        handle = getattr(self.client.scene, f"add_{kind}")(name, *args, **kwargs)
        self.nodes[name] = handle
        self._keys[name] = key
        self.fresh.add(name)
        return handle

    def _label(self, group: str, element: str, name: str, text: str, anchor: np.ndarray,
               position: np.ndarray, origin: np.ndarray = np.zeros(3)) -> LabelSpot:
        """A label of ``group`` at ``position`` (display units, at rest); its node is a child at ``position - origin``."""
        h = self._add("label", name, text, position=tuple(np.asarray(position) - origin), font_screen_scale=LABEL_SCALE,
                      anchor="center-center", visible=self.label_on[group])
        spot = LabelSpot(group, element, text, np.asarray(anchor, float), np.asarray(position, float), h)
        self.labels.append(spot)
        return spot

    @property
    def object_center(self) -> np.ndarray:
        """The centre of the object's bounding box at rest, in display units."""
        return self.k * self.mesh.bounds.mean(0)

    @property
    def extent(self) -> float:
        """The scene's bounding-box diagonal in display units."""
        return self._extent

    # ---------------------------------------------------------------- static
    def draw_static(self, camera: bool) -> None:
        """Draw the object, contacts and mechanism at rest for the session's model; nodes of the previous
        model that this one lacks are removed.  With ``camera``: fit the camera to the model."""
        s = self.session
        geo = s.system.geometry
        old = self.nodes
        self._previous, self.nodes, self.fresh = old, {}, set()
        self.labels = []
        self._arrow_nodes, self._force_labels = {}, {}
        self.remove_gizmo()
        self.mesh = shape_mesh(s.model.get("object"), geo.contact_positions)
        pts = np.vstack([self.mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3)])
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0
        self.k = k = 2.0 / diag
        self._extent = 2.0
        self.scale = 0.2
        self._center = 0.5 * (pts.min(0) + pts.max(0)) * k
        spread = pts - pts.mean(0)
        self._thin = np.linalg.svd(spread, full_matrices=False)[2][-1]  # normal of the plane the system spans most
        self._static_structure()
        if camera:  # a new model: joint labels by default only where they do not crowd the picture
            self.label_on["joints"] = len(self._joints) <= 8
        lo = pts.min(0) * k
        self._add("grid", "/world/grid", width=6.0, height=6.0, cell_size=0.25, section_size=1.0,
                  cell_color=(215, 215, 215), section_color=(170, 170, 170), fade_distance=12.0,
                  position=(float(self._center[0]), float(self._center[1]), float(lo[2] - 0.15)))
        # Drawn with its vertices split along the sharp edges, so that each flat face is shaded as one
        # (a curved surface stays smooth); self.mesh stays the model's mesh (picking, fitting).
        shown = self._shaded(self.mesh)
        obj = self._add("mesh_simple", "/world/object", (k * shown.vertices).astype(np.float32),
                        shown.faces.astype(np.uint32), color=COLORS["object"], opacity=0.5, side="double",
                        position=(0.0, 0.0, 0.0), wxyz=(1.0, 0.0, 0.0, 0.0))
        if "/world/object" in self.fresh:  # a kept node keeps its callback
            obj.on_click(self.guarded(self.on_object_click))
        self.obj_handle = obj
        edges = self._feature_edges(self.mesh)
        if len(edges):
            self._add("line_segments", "/world/object/edges", (k * edges).astype(np.float32), COLORS["edge"],
                      thickness=2.0, thickness_units="screen")
        self._draw_links()
        self._draw_fixed()
        self._draw_contacts()
        self._layout_labels(camera)
        made = frozenset(spot.handle._impl.name for spot in self.labels if spot.handle._impl.name in self.fresh)
        if made and getattr(self.client.camera, "on_update", None) is not None:  # a real client (see _resend_labels)
            threading.Thread(target=_resend_labels, args=(weakref.ref(self), made), daemon=True,
                             name=f"labels-{getattr(self.client, 'client_id', '?')}").start()
        self._draw_lights()
        for family in ("t_p", "t", "E", "P", "torque_t_p", "torque_t", "torque_E", "torque_P", "A"):
            self._arrow_nodes[family] = None
        for name, handle in old.items():  # what the new model lacks
            if name not in self.nodes and not handle._impl.removed:
                handle.remove()
        self._previous = {}
        self._keys = {name: key for name, key in self._keys.items() if name in self.nodes}
        self._remove_orphans()
        self.ghost_handles = {n: h for n, h in self.ghost_handles.items() if not h._impl.removed}
        self._ready = True
        self._pose(np.zeros(len(self._joints)), np.zeros(6))
        if camera:
            self.set_camera(self.fitted, reset=True)

    #: The parts of the scene graph this class owns (the sweep and the gizmo have their own).
    ROOTS = ("/world/links", "/world/contacts", "/world/joints", "/world/fixed", "/world/ghost", "/world/forces",
             "/world/torques", "/world/force_labels", "/world/object")

    def _remove_orphans(self) -> None:
        """Remove what is left under the scene's roots that the current model did not draw (the empty
        parents viser creates for a path, once their children are gone)."""
        live = set(self.nodes)
        ancestors = {n.rsplit("/", i)[0] for n in live for i in range(1, n.count("/"))}
        registry = self.client.scene._handle_from_node_name
        for name, handle in list(registry.items()):
            if handle._impl.removed or name in live or name in ancestors or name in self.ROOTS:
                continue
            if name.startswith(tuple(r + "/" for r in self.ROOTS)):
                handle.remove()

    @staticmethod
    def _shaded(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
        """``mesh`` with its vertices split where faces meet at more than 25° (cached)."""
        key = ("shaded", len(mesh.vertices), hashlib.blake2b(np.ascontiguousarray(mesh.vertices).tobytes()
                                                              + np.ascontiguousarray(mesh.faces).tobytes()).digest())
        try:
            return _cached_mesh(key, lambda: trimesh.graph.smooth_shade(mesh, angle=np.radians(25), facet_minarea=None))
        except Exception:  # noqa: BLE001 - an odd mesh: drawn as it is
            return mesh

    def _draw_lights(self) -> None:
        """Lights set from the fitted view, so that the object's faces and edges read: a key light from
        the upper left in front, a weaker fill from the lower right, a back light that rims the edges,
        and a soft sky/ground ambient (viser's default lights and environment map are switched off)."""
        if not self._lit:
            scene = self.client.scene
            scene.configure_default_lights(enabled=False, cast_shadow=False)
            scene.configure_environment_map(hdri=None)
            self._lit = True
        view = self.fitted
        d = _unit(np.subtract(view.position, view.target))
        up = _unit(np.asarray(view.up, float) - (np.asarray(view.up, float) @ d) * d)
        right = np.cross(-d, up)
        for name, towards, intensity in (("key", 0.8 * d + 1.0 * up - 0.9 * right, LIGHTS["key"]),
                                         ("fill", 0.8 * d - 0.4 * up + 1.0 * right, LIGHTS["fill"]),
                                         ("back", -d + 0.8 * up + 0.3 * right, LIGHTS["back"])):
            self._add("light_directional", f"/world/lights/{name}", intensity=intensity,
                      position=tuple(float(v) for v in 10.0 * _unit(towards)))
        self._add("light_hemisphere", "/world/lights/sky", sky_color=(255, 255, 255), ground_color=(150, 140, 130),
                  intensity=LIGHTS["sky"], position=(0.0, 0.0, 10.0))
        self._add("light_ambient", "/world/lights/ambient", intensity=LIGHTS["ambient"])

    @staticmethod
    def _feature_edges(mesh: trimesh.Trimesh) -> np.ndarray:
        """The object's sharp edges (adjacent faces at more than 25°), as segments (model units)."""
        try:
            sharp = mesh.face_adjacency_angles > np.radians(25)
            return mesh.vertices[mesh.face_adjacency_edges[sharp]]
        except Exception:  # noqa: BLE001 - an odd mesh: no outline
            return np.zeros((0, 2, 3))

    def _static_structure(self) -> None:
        """Which link each contact and joint belongs to, chains and their colours, and the force operators."""
        s = self.session
        geo = s.system.geometry
        self._joints = s.model.get("joints", [])
        self._contacts = s.model["contacts"]
        self._moving = [j["child"] for j in self._joints]
        parent_joint = {j["child"]: i for i, j in enumerate(self._joints)}
        chain_of: dict[str, int] = {}
        roots: list[int] = []
        for i, j in enumerate(self._joints):
            link, root = j["child"], i
            seen = 0
            while self._joints[root]["parent"] in parent_joint and seen < len(self._joints):
                root = parent_joint[self._joints[root]["parent"]]
                seen += 1
            if root not in roots:
                roots.append(root)
            chain_of[link] = roots.index(root)
        self._chain_color = {link: CHAIN_COLORS[c % len(CHAIN_COLORS)] for link, c in chain_of.items()}
        n = len(self._contacts)
        T = int(np.asarray(s.decomposition.E).shape[0]) if s.decomposition is not None else 0  # a draft: no t
        self._F = np.zeros((n, 3, T))
        self._M = np.zeros((n, 3, T))
        # Column j of a contact's operator is contact_wrench of the unit vector e_j: the direction of
        # component j if it is that contact's, else zero (one pass over the layout: O(t), not O(n t^2)).
        index = {c["name"]: i for i, c in enumerate(self._contacts)}
        for j, entry in enumerate(s.system.layout[:T]):
            i = index.get(entry["contact"])
            if i is None:
                continue
            kind, d = component_direction(entry["component"], geo.contact_normals[i])
            (self._F if kind == "force" else self._M)[i, :, j] = d
        self._friction = [float(c["friction"]) if has_friction(c["model"]) and c.get("friction") is not None else None
                          for c in self._contacts]

    def _draw_links(self) -> None:
        """A frame per moving link with its solid body (capsules from its joint to its contacts and child
        joints) and its joints; a frame per contact with its sphere and cone."""
        s, k = self.session, self.k
        geo = s.system.geometry
        self.link_handles = {}
        self._link_bodies: dict[str, trimesh.Trimesh] = {}
        #: Per contact: the unit directions (rest, display units) from it along the link bodies that end there.
        self._link_dirs: list[np.ndarray] = [np.zeros((0, 3)) for _ in self._contacts]
        self._link_segments: list[tuple[np.ndarray, np.ndarray]] = []  # every capsule's axis (rest, display units)
        radius = 0.022
        for j, joint in enumerate(self._joints):
            link = joint["child"]
            o = k * geo.joint_origins[j]
            segs = [(o, k * geo.contact_positions[i]) for i, ln in enumerate(geo.contact_links) if ln == link]
            for i, ln in enumerate(geo.contact_links):
                d = o - k * geo.contact_positions[i]
                if ln == link and np.linalg.norm(d) > 1e-9:
                    self._link_dirs[i] = np.vstack([self._link_dirs[i], _unit(d)[None]])
            segs += [(o, k * geo.joint_origins[jj]) for jj, other in enumerate(self._joints) if other["parent"] == link]
            if not segs:
                segs = [(o, o)]
            self._link_segments += segs
            if link not in self.link_handles:
                self.link_handles[link] = self._add("frame", f"/world/links/{link}", show_axes=False,
                                                    position=(0.0, 0.0, 0.0), wxyz=(1.0, 0.0, 0.0, 0.0))
                self._link_bodies[link] = _capsules(segs, radius)
            else:
                self._link_bodies[link] = trimesh.util.concatenate([self._link_bodies[link], _capsules(segs, radius)])
        for link, body in self._link_bodies.items():
            self._add("mesh_simple", f"/world/links/{link}/body", body.vertices.astype(np.float32),
                      body.faces.astype(np.uint32), color=self._chain_color.get(link, COLORS["link"]))
        # Joints: an axis cylinder (revolute) or a long thin bar (prismatic), a child of the parent link.
        for j, joint in enumerate(self._joints):
            parent = joint["parent"]
            base = f"/world/links/{parent}/joints" if parent in self.link_handles else "/world/joints"
            o, ax = k * geo.joint_origins[j], geo.joint_axes[j]
            half = 0.07 if joint.get("type", "revolute") == "revolute" else 0.14
            r = 0.032 if joint.get("type", "revolute") == "revolute" else 0.016
            cyl = _cylinder(r, o - half * ax, o + half * ax)
            self._add("mesh_simple", f"{base}/{joint['name']}", cyl.vertices.astype(np.float32),
                      cyl.faces.astype(np.uint32), color=COLORS["joint"])

    def _draw_fixed(self) -> None:
        """Each fixed link as boxes where it holds its contacts (behind them) and its joints (a mount);
        no two boxes in one place; one label per fixed link."""
        s, k = self.session, self.k
        geo = s.system.geometry
        size = FIXED_BOX
        boxes: list[tuple[str, np.ndarray, Optional[int]]] = []  # (link, centre, the contact it holds)
        for i, link in enumerate(geo.contact_links):
            if link in geo.fixed_links:
                boxes.append((link, k * geo.contact_positions[i] - (0.5 * size + 0.04) * geo.contact_normals[i], i))
        for j, joint in enumerate(self._joints):
            if joint["parent"] in geo.fixed_links:
                boxes.append((joint["parent"], k * geo.joint_origins[j], None))
        placed: list[tuple[str, np.ndarray]] = []
        #: Per contact: where its block's centre is from it (display units), or None (a moving link's contact).
        self._contact_box: list[Optional[np.ndarray]] = [None] * len(self._contacts)
        for link, c, owner in boxes:
            if any(lk == link and np.linalg.norm(c - p) < 1e-9 for lk, p in placed):
                continue  # two joints of one link at one place: one mount
            for _ in range(6):  # another link's box here: step away from the scene centre
                clash = [p for lk, p in placed if np.linalg.norm(c - p) < 1.2 * size]
                if not clash:
                    break
                away = _unit(c - self._center)
                if np.linalg.norm(away) < 1e-9:
                    away = _perpendicular(self._thin)
                c = c + 1.3 * size * away
            placed.append((link, c))
            if owner is not None:
                self._contact_box[owner] = c - k * geo.contact_positions[owner]
        self.fixed_boxes = placed
        count: dict[str, int] = {}
        for link, c in placed:
            n = count.get(link, 0)
            count[link] = n + 1
            self._add("box", f"/world/fixed/{link}/box{n}", color=COLORS["fixed"], dimensions=(size,) * 3,
                      position=tuple(c), wxyz=(1.0, 0.0, 0.0, 0.0))

    def _contact_node(self, i: int) -> str:
        """The node of contact ``i``: a child of its link's frame (a fixed link's at the world)."""
        geo = self.session.system.geometry
        link, name = geo.contact_links[i], self._contacts[i]["name"]
        return f"/world/links/{link}/contacts/{name}" if link in self.link_handles else f"/world/contacts/{name}"

    def _draw_contacts(self) -> None:
        s, k = self.session, self.k
        geo = s.system.geometry
        self.contact_handles, self.cone_handles = {}, {}
        r = 0.035
        self._sphere_r = r
        self._cone_h = 0.16
        for i, c in enumerate(self._contacts):
            name, link = c["name"], geo.contact_links[i]
            p = k * geo.contact_positions[i]
            node = self._contact_node(i)
            h = self._add("frame", node, show_axes=False, position=tuple(p), wxyz=(1.0, 0.0, 0.0, 0.0))
            self.contact_handles[name] = ContactView(self, i, h)
            color = COLORS["fixed"] if link in geo.fixed_links else self._chain_color.get(link, COLORS["link"])
            self._add("icosphere", f"{node}/sphere", radius=r, color=color, position=(0.0, 0.0, 0.0))
            mu = self._friction[i]
            if mu is not None:
                verts, faces = friction_cone(np.zeros(3), geo.contact_normals[i], mu, self._cone_h)
                self.cone_handles[name] = self._add("mesh_simple", f"{node}/cone", verts, faces,
                                                    color=COLORS["inside"], opacity=0.3, position=(0.0, 0.0, 0.0))

    # ---------------------------------------------------------------- labels
    def _layout_labels(self, camera: bool) -> None:
        """Every label near its element, pushed outward from the scene's centre and then apart on the
        screen of the fitted view so that no two overlap."""
        s, k = self.session, self.k
        geo = s.system.geometry
        self.fitted = self.fit_view(self._default_direction())
        self.model_view = self._model_view()
        self._view_dir = _unit(np.subtract(self.fitted.position, self.fitted.target))  # towards the camera
        items: list[tuple[str, str, str, str, np.ndarray, np.ndarray, str]] = []  # group, element, name, text, anchor, origin, frame
        for i, c in enumerate(self._contacts):
            p = k * geo.contact_positions[i]
            # Not a child of the contact's frame (which sits at the contact): viser's client was seen to
            # draw such labels at the wrong place after a preset change (the parent's transform applied
            # late or not at all).  Every label's parent is the identity at rest (a link's frame, or no
            # frame at all), so a label still moves with its link; see also _resend_labels.
            link = geo.contact_links[i]
            node = (f"/world/links/{link}/contact_labels/{c['name']}" if link in self.link_handles
                    else f"/world/fixed/{link}/contact_labels/{c['name']}")
            items.append(("contacts", c["name"], node, c["name"], p, np.zeros(3), ""))
        for j, joint in enumerate(self._joints):
            parent = joint["parent"]
            base = f"/world/links/{parent}/joints" if parent in self.link_handles else "/world/joints"
            p = k * geo.joint_origins[j]
            items.append(("joints", joint["name"], f"{base}/{joint['name']}/label", joint["name"], p, np.zeros(3), ""))
        for link in self.link_handles:
            body = self._link_bodies[link]
            p = body.vertices[np.argmin(np.linalg.norm(body.vertices - body.vertices.mean(0), axis=1))]
            items.append(("links", link, f"/world/links/{link}/label", link, p, np.zeros(3), ""))
        seen = set()
        for link, c in self.fixed_boxes:
            if link in seen:
                continue
            seen.add(link)
            items.append(("fixed", link, f"/world/fixed/{link}/label", f"{link} (fixed)", c, np.zeros(3), ""))
        view = self.fitted
        pos = np.array(view.position)
        f = _unit(np.array(view.target) - pos)
        right = _unit(np.cross(f, view.up))
        up = np.cross(right, f)
        W, H = self._canvas()
        focal = 0.5 * H / np.tan(0.5 * self._fov())

        def project(x: np.ndarray) -> tuple[np.ndarray, float]:
            rel = x - pos
            z = max(float(rel @ f), 1e-6)
            return np.array([rel @ right, rel @ up]) * focal / z, z

        full_w = self._cam("image_width", 1920.0)
        # The visible canvas, in screen coordinates from the principal point (the panel covers the right).
        bounds = np.array([[-0.5 * full_w + LABEL_MARGIN_PX, -0.5 * H + LABEL_MARGIN_PX],
                           [-0.5 * full_w + W - LABEL_MARGIN_PX, 0.5 * H - LABEL_MARGIN_PX]])
        anchors, depths, halves, radii = [], [], [], []
        for group, element, name, text, anchor, origin, _ in items:
            sp, z = project(anchor)
            anchors.append(sp)
            depths.append(z)
            halves.append(0.5 * np.array([(0.56 * len(text) + 1.0) * LABEL_PX, 1.45 * LABEL_PX]))
            glyph = {"contacts": self._sphere_r, "joints": 0.05, "fixed": 0.6 * FIXED_BOX, "links": 0.03}[group]
            radii.append(glyph * focal / z)
        anchors_a = np.array(anchors).reshape(-1, 2)
        halves_a = np.array(halves).reshape(-1, 2)
        shown = np.array([self.label_on[it[0]] for it in items], bool)
        keys = tuple((it[2], it[3]) for it in items) + (tuple(shown), tuple(bounds.ravel()))
        memo = self._label_memo
        screens = None
        if memo is not None and memo[0] == keys and np.abs(memo[1] - anchors_a).max(initial=0.0) < 3.0:
            # A small edit (the elements moved by a few pixels at most): the labels keep their places
            # beside their elements, if they still neither overlap nor leave the canvas.
            screens = np.clip(anchors_a + memo[2], bounds[0] + halves_a, bounds[1] - halves_a)
            vis = np.flatnonzero(shown)
            d = np.abs(screens[vis, None] - screens[None, vis])
            need = halves_a[vis, None] + halves_a[None, vis] + 4.0
            clash = np.all(d < need, axis=2)
            np.fill_diagonal(clash, False)
            if clash.any():
                screens = None
        if screens is None:
            screens = _place_labels(anchors_a, halves_a, np.array(radii), shown, [LABEL_ORDER[it[0]] for it in items],
                                    self._label_obstacles(project, focal, anchors_a, np.array(radii)),
                                    project(self._center)[0], bounds)
        self._label_memo = (keys, anchors_a, screens - anchors_a)
        for idx, ((group, element, name, text, anchor, origin, _), sp, z) in enumerate(zip(items, screens, depths)):
            a, half = anchors[idx], halves[idx]
            x = pos + f * z + (right * sp[0] + up * sp[1]) * z / focal
            self._label(group, element, name, text, anchor, x, origin)
            gap = float(np.linalg.norm(np.maximum(np.abs(a - sp) - half, 0.0)))
            if gap > LEADER_PX:  # far from its element: a leader line from the element to the label's box
                d = a - sp
                edge = sp + d * min(half[0] / max(abs(d[0]), 1e-9), half[1] / max(abs(d[1]), 1e-9))
                near = a - _unit_2(d) * 0.5 * radii[idx]
                pts = [pos + f * z + (right * q[0] + up * q[1]) * z / focal - x for q in (near, edge)]
                self._add("line_segments", f"{name}/leader", np.array([pts], np.float32), COLORS["leader"],
                          thickness=2.0, thickness_units="screen")

    def _label_obstacles(self, project: Callable[[np.ndarray], tuple[np.ndarray, float]], focal: float,
                         anchors: np.ndarray, radii: np.ndarray) -> list[tuple[np.ndarray, float, float]]:
        """What a label should not cover, as (screen point, radius px, weight): the elements' glyphs
        (first, in the labels' order), the links, the friction cones and the arrows of the current t."""
        s, k = self.session, self.k
        geo = s.system.geometry
        obstacles: list[tuple[np.ndarray, float, float]] = [(sp, float(r), 6.0) for sp, r in zip(anchors, radii)]
        pts, rad, wts = [], [], []  # 3-D samples: point, radius (display units), weight
        for a, b in self._link_segments:
            for u in np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / 0.06))):
                pts.append(a + u * (b - a))
                rad.append(0.022)
                wts.append(1.0)
        normals = np.asarray(geo.contact_normals, float)
        self._normals = normals.copy()  # the rest pose (_pose sets them again)
        if s.decomposition is None:  # a draft (Build tab): no contacts, no forces
            t_now = tp = np.zeros(0)
        else:
            t_now = s.response().t
            tp = -s.decomposition.GKR @ (s.system.wrench if s.wrench is None else s.wrench)
        peak = max(float(np.abs(t_now).max(initial=0.0)), float(np.abs(tp).max(initial=0.0)), 1e-12)
        F = np.einsum("nij,j->ni", self._F, t_now)
        for i in range(len(self._contacts)):
            p = k * geo.contact_positions[i]
            mu = self._friction[i]
            if mu is not None:
                for hgt in (0.08, self._cone_h):
                    pts.append(p - hgt * normals[i])
                    rad.append(0.5 * mu * hgt)
                    wts.append(0.5)
            fl = float(np.linalg.norm(F[i]))
            if fl > 1e-9 * peak:
                tail, tip, _ = self._arrow(i, p, F[i] / fl, ARROW_STUB + max(0.5 - ARROW_STUB, 0.25) * fl / peak, False)
                for u in np.linspace(0.0, 1.0, 6):
                    pts.append(tail + u * (tip - tail))
                    rad.append(0.03)
                    wts.append(2.0)
        if pts:
            view = self.fitted
            eye = np.asarray(view.position, float)
            f = _unit(np.asarray(view.target, float) - eye)
            right = _unit(np.cross(f, view.up))
            up = np.cross(right, f)
            rel = np.asarray(pts) - eye
            z = np.maximum(rel @ f, 1e-6)
            q = np.stack([rel @ right, rel @ up], 1) * (focal / z)[:, None]
            obstacles += list(zip(q, np.asarray(rad) * focal / z, wts))
        return obstacles

    def set_labels(self, group: str, on: bool) -> None:
        """Show or hide a group of labels (``LABEL_GROUPS``)."""
        self.label_on[group] = bool(on)
        for spot in self.labels:
            if spot.group == group and spot.handle is not None and not spot.handle._impl.removed:
                spot.handle.visible = bool(on)
        if group in ("forces", "magnitudes"):
            for key, h in self._force_labels.items():
                if (key.startswith("mag/") == (group == "magnitudes")) and not h._impl.removed:
                    h.visible = bool(on) and getattr(h, "_wanted", True)

    def label_points(self) -> list[tuple[str, str, np.ndarray]]:
        """The labels shown now, as ``(group, text, world position)`` (display units; a label on a
        moving link where the link is now): for drawing them on a figure (frontend/figure.py)."""
        registry = self.client.scene._handle_from_node_name

        def world(handle: Any) -> np.ndarray:
            chain, name = [], handle._impl.name
            while name:
                h = registry.get(name)
                if h is not None and not h._impl.removed:
                    chain.append(h._impl)
                name = name.rsplit("/", 1)[0]
            R, p = np.eye(3), np.zeros(3)
            for impl in reversed(chain):  # from the root down
                p = p + R @ np.asarray(impl.position, float)
                R = R @ quaternion_matrix(impl.wxyz)
            return p
        out = []
        for spot in self.labels:
            h = spot.handle
            if h is not None and not h._impl.removed and h._impl.visible:
                out.append((spot.group, spot.text, world(h)))
        for key, h in self._force_labels.items():
            if not h._impl.removed and h._impl.visible and h.text:
                out.append(("magnitudes" if key.startswith("mag/") else "forces", h.text, world(h)))
        return out

    # ---------------------------------------------------------------- camera
    def _cam(self, attr: str, default: float) -> float:
        """A number the client reported about its camera (``default`` before it has)."""
        try:
            return float(getattr(self.client.camera, attr, 0.0) or default)
        except Exception:  # noqa: BLE001 - viser asserts until the client's first camera message
            return default

    def _fov(self) -> float:
        return FOV

    def _canvas(self) -> tuple[float, float]:
        """The part of the canvas the scene is seen in (pixels): the panel covers the right of a wide one."""
        W = self._cam("image_width", 1920.0)
        H = self._cam("image_height", 1080.0)
        return W - panel_cover(W), H

    def _default_direction(self) -> tuple[np.ndarray, np.ndarray]:
        """From where the fitted view looks (camera minus target) and its up: the model's view, else
        face-on to the plane the system spans (planar models: from +z), tilted a little."""
        mv = self.session.model.get("view")
        if mv:
            d = np.subtract(mv["position"], mv["target"]).astype(float)
            return _unit(d), _unit(np.asarray(mv.get("up", [0, 0, 1]), float))
        if self.session.planar:
            return _unit(np.array([0.0, -0.25, 1.0])), np.array([0.0, 1.0, 0.0])
        thin = self._thin.copy()
        if thin @ np.array([1.0, -0.7, 0.5]) < 0:
            thin = -thin
        up = np.array([0.0, 0.0, 1.0])
        if abs(thin @ up) > 0.9:
            return _unit(thin + 0.3 * np.array([0, -1.0, 0])), np.array([0.0, 1.0, 0.0])
        view = thin + 0.3 * _unit(np.cross(up, thin)) + 0.25 * up
        return _unit(view), up

    def _model_view(self) -> Optional[CameraView]:
        """The model's ``view``: its direction and up, the distance fitted to the scene."""
        mv = self.session.model.get("view")
        if not mv:
            return None
        return self.fit_view((np.subtract(mv["position"], mv["target"]).astype(float),
                              np.asarray(mv.get("up", [0, 0, 1]), float)))

    def fit_view(self, direction: tuple[np.ndarray, np.ndarray]) -> CameraView:
        """The camera looking from ``direction = (towards the camera, up)`` at the scene, as close as it
        can be with every point of the model in the visible part of the canvas (10 % margin)."""
        d, up = (np.asarray(v, float) for v in direction)
        d = _unit(d)
        if abs(d @ _unit(up)) > 0.999:
            up = _perpendicular(d)
        f = -d
        right = _unit(np.cross(f, up))
        up = np.cross(right, f)
        geo = self.session.system.geometry
        pts = self.k * np.vstack([self.mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3)])
        pts = np.vstack([pts] + [c[None] for _, c in self.fixed_boxes])
        center = 0.5 * (pts.min(0) + pts.max(0))
        W, H = self._canvas()
        tv = np.tan(0.5 * self._fov()) * 0.72
        th = tv * W / H
        rel = pts - center
        x, y, z = rel @ right, rel @ up, rel @ f
        pad = 0.1  # glyphs (boxes, spheres) around the points
        dist = float(max(np.max((np.abs(x) + pad) / th - z), np.max((np.abs(y) + pad) / tv - z), 0.5))
        # The panel covers the right of the canvas: shift the camera so the scene sits in the visible part.
        full_w = self._cam("image_width", 1920.0)
        shift = (full_w - W) / H * np.tan(0.5 * self._fov()) * dist if full_w > W else 0.0
        target = center + right * shift
        return CameraView(tuple(target + dist * d), tuple(target), tuple(up))

    def named_view(self, which: str) -> CameraView:
        """``fit`` (the fitted view), ``front`` (from −y), ``side`` (from +x), ``top`` (from +z) or ``model``."""
        if which == "model":
            return self.model_view or self.fitted
        dirs = {"front": (np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
                "side": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
                "top": (np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))}
        if which in dirs:
            return self.fit_view(dirs[which])
        return self.fitted

    def set_camera(self, view: Optional[CameraView], reset: bool = False) -> None:
        """Move the camera to ``view``; with ``reset``, also make it the view viser's "Reset View"
        returns to (the fitted view, not the view buttons' ones)."""
        if view is None:
            return
        if reset:
            _set_reset_view(self.client, view)
        cam = self.client.camera
        try:
            cam.fov = FOV
        except Exception:  # noqa: BLE001 - a camera without a field of view (tests' fake clients)
            pass
        # Position first: viser keeps the view direction when the position changes.
        cam.position = view.position
        cam.look_at = view.target
        cam.up_direction = view.up

    # ------------------------------------------------------------- mechanism
    def draw_rest(self) -> None:
        """The mechanism and the object where the model puts them."""
        self.draw_mechanism(np.zeros(len(self.session.model.get("joints", []))), np.zeros(6))

    def draw_mechanism(self, dq: np.ndarray, du: np.ndarray) -> dict[str, np.ndarray]:
        """Pose the links, contacts (with their cones and labels) after the joint motion ``dq`` and the
        object after ``du``.  Returns where each contact is drawn, in display units."""
        self._pose(np.asarray(dq, float), np.asarray(du, float))
        return {c["name"]: self._where[i] for i, c in enumerate(self._contacts)}

    def _pose(self, dq: np.ndarray, du: np.ndarray, frames_out: Optional[dict] = None) -> None:
        s, k = self.session, self.k
        plan = self._pose_plan()
        R, p = plan.kinematics.frames(dq)
        self._move_links(plan.links, R, p, plan.link_rows)
        rows = plan.contact_rows
        Rc = R[rows]
        self._where = k * ((Rc @ plan.contact_positions[:, :, None])[:, :, 0] + p[rows])
        self._normals = (Rc @ plan.contact_normals[:, :, None])[:, :, 0]
        du = s.spatial(du).tolist()
        _set_pose(self.obj_handle, (k * du[0], k * du[1], k * du[2]), _rotation_quat(du[3], du[4], du[5]))

    def _move_links(self, links: "list[tuple[Any, int]]", R: np.ndarray, p: np.ndarray,
                    rows: Optional[np.ndarray] = None) -> None:
        """Pose each ``(handle, row)`` of ``links`` at row ``row`` of the kinematics' ``(R, p)`` (``rows``:
        those rows, as an array)."""
        if not links:
            return
        rows = np.array([r for _, r in links], dtype=int) if rows is None else rows
        positions = (self.k * p[rows]).tolist()
        wxyzs = quaternions(R[rows]).tolist()
        for (h, _), x, w in zip(links, positions, wxyzs):
            _set_pose(h, x, w)

    def _pose_plan(self) -> "_PosePlan":
        """What posing the current drawing needs, prepared once per drawing (per model and set of nodes)."""
        s = self.session
        plan = getattr(self, "_plan", None)
        if (plan is None or plan.model is not s.model or plan.system is not s.system
                or plan.handles is not self.link_handles):
            plan = self._plan = _PosePlan(s.model, s.system, self.link_handles)
        return plan

    # ------------------------------------------------------------ animation
    def show_pose(self, dq: np.ndarray, du: np.ndarray, t: np.ndarray, arrows: Arrows,
                  ghost_dq: Optional[np.ndarray] = None, peak: Optional[float] = None) -> list[ContactRow]:
        """Draw the mechanism displaced by ``(dq, du)`` (already magnified by the caller), with everything
        attached to a link (contact spheres, friction cones, force arrows for the contact forces ``t``,
        labels) moved with it, and the object moved by ``du``; ``ghost_dq``: the set-point links drawn
        as a translucent ghost (None: no ghost).  Returns the contact rows of ``t``.

        A frame only moves existing nodes (link and contact frames, the object) and updates the
        arrows' points."""
        self._pose(np.asarray(dq, float), np.asarray(du, float))
        if ghost_dq is None:
            self.clear_ghost()
        else:
            self._show_ghost(np.asarray(ghost_dq, float))
        return self.draw_forces(np.asarray(t, float), arrows, peak=peak)

    def _show_ghost(self, dq: np.ndarray) -> None:
        plan = self._pose_plan()
        ghosts = []
        for link, (_, row) in zip(self.link_handles, plan.links):
            h = self.ghost_handles.get(link)
            if h is None or h._impl.removed:
                h = self._add("frame", f"/world/ghost/{link}", show_axes=False)
                body = self._link_bodies[link]
                self._add("mesh_simple", f"/world/ghost/{link}/body", body.vertices.astype(np.float32),
                          body.faces.astype(np.uint32), color=COLORS["ghost"], opacity=0.3)
                self.ghost_handles[link] = h
            ghosts.append((h, row))
        R, p = plan.kinematics.frames(dq)
        self._move_links(ghosts, R, p)
        for h, _ in ghosts:
            h.visible = True

    def clear_ghost(self) -> None:
        """Hide the set-point ghost of :meth:`show_pose`."""
        for h in self.ghost_handles.values():
            impl = h._impl
            if impl.visible and not impl.removed:
                h.visible = False

    # ---------------------------------------------------------------- forces
    def draw_forces(self, t: np.ndarray, arrows: Arrows, where: Optional[dict[str, np.ndarray]] = None,
                    peak: Optional[float] = None, compare_t: Optional[np.ndarray] = None) -> list[ContactRow]:
        """Arrows and cones of the contact forces ``t`` at the contacts where they are drawn (``where``
        overrides that) and the arrows scaled to ``peak`` (default: the largest of t and t_p);
        ``compare_t`` (the optimum over ker G) in thinner cyan arrows.  Returns the contact rows of ``t``."""
        s = self.session
        dec = s.decomposition
        t = np.asarray(t, float)
        if not self._ready:
            self.draw_static(camera=False)
        at = self._where  # read only (a copy when ``where`` overrides it)
        if where is not None:
            at = at.copy()
            for i, c in enumerate(self._contacts):
                if c["name"] in where:
                    at[i] = where[c["name"]]
        tp = -dec.GKR @ (s.system.wrench if s.wrench is None else s.wrench)
        if peak is None:
            peak = max(float(np.abs(t).max(initial=0.0)), float(np.abs(tp).max(initial=0.0)), 1e-12)
        L = 0.5 * arrows.gain  # display length of the largest force
        unit = max(L - ARROW_STUB, 0.5 * L) / peak  # display length per force unit beyond the stub
        fam = {"t": [(t, unit, COLORS["t"], "t")], "t_p": [(tp, unit, COLORS["t_p"], "t_p")]}
        shafts = {"t": 0.016, "t_p": 0.012, "E": 0.013, "P": 0.013}
        labels_wanted: dict[str, tuple[str, np.ndarray]] = {}
        force_unit = s.system.units["force"]
        magnitudes = self.label_on["magnitudes"]  # their texts are only needed when shown
        mags = magnitudes or any(key.startswith("mag/") for key in self._force_labels)  # labels to keep up
        k, r = self.k, self._sphere_r
        moments = getattr(self, "_moments", None)
        if moments is None or moments[0] is not self._M:  # no contact transmits a moment: no torque arrows
            moments = self._moments = (self._M, bool(np.any(self._M)))
        for key, _label in FAMILIES:
            force_pts, force_cols, torque_pts = [], [], []  # arrays of arrows (n, 2, 3), one per basis vector
            if key in arrows.shown:
                for vec, gain, color, tag in (fam[key] if key in fam else self._basis_arrows(key, arrows)):
                    F = self._F @ vec  # (contacts, 3): the force at each
                    fls = np.sqrt(np.einsum("ij,ij->i", F, F))
                    scale_ref = float(np.abs(vec).max(initial=0.0)) or 1.0
                    best, best_len = None, 0.0
                    drawn = np.flatnonzero(fls > 1e-9 * scale_ref)
                    if drawn.size:
                        fl = fls[drawn]
                        tails, tips, outers = self._arrows(drawn, at[drawn], F[drawn] / fl[:, None],
                                                           ARROW_STUB + gain * fl, key == "t_p")
                        force_pts.append(np.stack([tails, tips], axis=1))
                        force_cols.extend([color] * drawn.size)
                        lengths = gain * fl
                        longest = first_minimum(-lengths, 1e-9 * float(lengths.max()))  # first of the tied
                        if lengths[longest] > best_len * (1.0 + 1e-9):  # a tie keeps the earlier family
                            best, best_len = outers[longest], float(lengths[longest])
                        if key == "t" and mags:
                            for i, f, outer in zip(drawn.tolist(), fl.tolist(), outers):
                                text = f"{f:.3g} {force_unit}" if magnitudes else ""
                                labels_wanted[f"mag/{self._contacts[i]['name']}"] = (text, outer)
                    if key in ("E", "P") and best is not None:
                        labels_wanted[f"basis/{tag}"] = (tag, best)
                    if not moments[1]:
                        continue
                    Mo = self._M @ vec
                    mls = np.sqrt(np.einsum("ij,ij->i", Mo, Mo))
                    twist = np.flatnonzero((mls > 1e-9 * scale_ref) & (gain * mls * k > 1e-4))
                    if twist.size:
                        base = at[twist] + r * Mo[twist] / mls[twist, None]
                        torque_pts.append(np.stack([base, base + gain * Mo[twist] * k], axis=1))
            torque_pts = np.concatenate(torque_pts) if torque_pts else []
            self._set_arrows(key, np.concatenate(force_pts) if force_pts else [], force_cols, shafts[key])
            self._set_arrows(f"torque_{key}", torque_pts, [COLORS["torque"]] * len(torque_pts), 0.012)
        compare_pts: Any = []
        if compare_t is not None and np.shape(compare_t) == t.shape:
            F = np.einsum("nij,j->ni", self._F, np.asarray(compare_t, float))
            fls = np.sqrt(np.einsum("ij,ij->i", F, F))
            drawn = np.flatnonzero(fls > 1e-12 * peak)
            if drawn.size:  # batched, as the families above (draw_forces runs every frame)
                fl = fls[drawn]
                tails, tips, _ = self._arrows(drawn, at[drawn], F[drawn] / fl[:, None], ARROW_STUB + unit * fl, False)
                compare_pts = np.stack([tails, tips], axis=1)
        self._set_arrows("A", compare_pts, [COLORS["A"]] * len(compare_pts), 0.012)
        if labels_wanted or self._force_labels:
            self._set_force_labels(labels_wanted)
        rows = s.contact_rows(t)
        for i, c in enumerate(self._contacts):
            h = self.cone_handles.get(c["name"])
            if h is not None:
                color = COLORS["inside" if rows[i].inside else "outside"]
                if tuple(h.color) != color:
                    h.color = color
        return rows

    def _basis_arrows(self, key: str, arrows: Arrows) -> list[tuple[np.ndarray, float, tuple[int, int, int], str]]:
        """The basis vectors of family ``key`` ("E" or "P") that ``arrows`` shows, each with its arrow scale
        (its largest contact force drawn 0.45 × the arrow scale long), colour and tag; computed once per
        decomposition and choice (an animation draws them every frame)."""
        dec = self.session.decomposition
        cache_key = (key, arrows.basis, arrows.gain)
        cache = getattr(self, "_basis_cache", None)
        if cache is None or cache[0] is not dec or cache[1] is not self._F:
            cache = self._basis_cache = (dec, self._F, {})
        out = cache[2].get(cache_key)
        if out is None:
            M = np.asarray(dec.E if key == "E" else dec.P)
            out = cache[2][cache_key] = []
            top = 0.45 * arrows.gain
            for j in range(M.shape[1]):
                if arrows.basis in ("all", f"{key}{j + 1}"):
                    vec = M[:, j]
                    fmax = float(np.linalg.norm(self._F @ vec, axis=1).max(initial=0.0))
                    out.append((vec, max(top - ARROW_STUB, 0.5 * top) / max(fmax, 1e-12),
                                basis_color(key, j, M.shape[1]), f"{key}{j + 1}"))
        return out

    def _arrows(self, idx: np.ndarray, p: np.ndarray, fh: np.ndarray, length: np.ndarray, beside: bool
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrows of forces on the object, many at once, without a Python loop (an animation draws
        them every frame): contacts ``idx`` (m,), drawn at ``p`` (m, 3), unit directions ``fh`` (m, 3),
        lengths (m,).  Returns ``(tails, tips, outer ends)``, each (m, 3).  The rule is :meth:`_arrow`'s
        (tests/test_scene_frames.py checks it against a contact-by-contact reference)."""
        c = self._arrow_constants()
        every = len(idx) == len(c["has_mu"])  # all contacts, in order: no gathering
        n = self._normals if every else self._normals[idx]
        push = np.einsum("ij,ij->i", fh, n) >= 0.0
        body = fh * np.where(push, -1.0, 1.0)[:, None]  # from the contact along the arrow
        side = body @ c["view_cross"]  # body × the view direction
        size = np.sqrt(np.einsum("ij,ij->i", side, side))
        ok = size > 1e-6
        side /= np.where(ok, size, 1.0)[:, None]
        if not ok.all():
            for m in np.flatnonzero(~ok).tolist():
                side[m] = _perpendicular(body[m])
        shift = None
        if c["dirs"] is not None:
            dirs = c["dirs"] if every else c["dirs"][idx]  # (m, k, 3), padded
            along = np.where(c["has_dir"] if every else c["has_dir"][idx], np.einsum("mkj,mj->mk", dirs, body),
                             -np.inf)
            j = np.argmax(along >= along.max(axis=1, keepdims=True) - 1e-9, axis=1)  # the first of tied directions
            rows = np.arange(len(idx))
            top = along[rows, j]
            hides = top > LINK_ALONG_COS  # the link hides the arrow: beside it, on the side it leans away from
            if hides.any():
                lean = np.einsum("ij,ij->i", dirs[rows, j] - np.where(hides, top, 0.0)[:, None] * body, side)
                side = np.where((hides & (lean > 0))[:, None], -side, side)
                shift = np.where(hides[:, None], LINK_CLEAR * side, 0.0)
        if beside:  # t_p beside t: the two tell apart when they coincide
            shift = 0.038 * side if shift is None else shift + 0.038 * side
        # The standoff: outside the friction cone (or the sphere), clear of a fixed link's block.
        cos = -np.einsum("ij,ij->i", body, n)
        cone = (c["has_mu"] if every else c["has_mu"][idx]) & (cos >= (c["mu_cos"] if every else c["mu_cos"][idx]))
        stand = np.where(cone, np.minimum(1.1 * self._cone_h / np.maximum(cos, 0.2), 3.0 * self._cone_h),
                         1.4 * self._sphere_r)
        if c["any_box"]:
            box = c["box"] if every else c["box"][idx]
            b = np.einsum("ij,ij->i", box, body)
            disc = b * b - (c["box2"] if every else c["box2"][idx]) + 0.75 * FIXED_BOX ** 2
            root = np.sqrt(np.maximum(disc, 0.0))
            clear = (c["has_box"] if every else c["has_box"][idx]) & (disc > 0) & (b + root > 0)
            stand = np.where(clear, np.maximum(stand, b + root + 0.01), stand)
        near = p + stand[:, None] * body
        if shift is not None:
            near += shift
        far = near + length[:, None] * body
        pushed = push[:, None]
        return np.where(pushed, far, near), np.where(pushed, near, far), far

    def _arrow_constants(self) -> dict[str, Any]:
        """Per contact, what :meth:`_arrows` needs of the drawing (friction, fixed blocks, link
        directions) as arrays, prepared once per drawing."""
        key = (self._friction, self._contact_box, self._link_dirs, self._view_dir)
        cached = getattr(self, "_arrow_const", None)
        if cached is not None and all(a is b for a, b in zip(cached[0], key)):
            return cached[1]
        n = len(self._contacts)
        mu = self._friction
        has_box = np.array([b is not None for b in self._contact_box], bool)
        kmax = max((len(d) for d in self._link_dirs), default=0)
        dirs = np.zeros((n, kmax, 3))
        has_dir = np.zeros((n, kmax), bool)
        for i, d in enumerate(self._link_dirs):
            dirs[i, :len(d)] = d
            has_dir[i, :len(d)] = True
        box = np.array([b if b is not None else np.zeros(3) for b in self._contact_box], float).reshape(n, 3)
        v = self._view_dir
        const = {"has_mu": np.array([m is not None for m in mu], bool),
                 "mu_cos": np.array([np.cos(np.arctan(m)) if m is not None else np.inf for m in mu], float),
                 "has_box": has_box, "any_box": bool(has_box.any()), "box": box,
                 "box2": np.einsum("ij,ij->i", box, box),
                 "dirs": dirs if kmax else None, "has_dir": has_dir,
                 # a @ view_cross = a × v (the skew matrix of v, transposed)
                 "view_cross": np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])}
        self._arrow_const = (key, const)
        return const

    def _arrow(self, i: int, p: np.ndarray, fh: np.ndarray, length: float, beside: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrow of a force along ``fh`` on the object at contact ``i`` (drawn at ``p``), ``length`` long:
        ``(tail, tip, outer end)``: :meth:`_arrows` for one arrow.  A push (into the object) ends at the
        contact and a pull (out of it) starts there, so that the arrow stays outside the object; either
        stops short of the friction cone and the fixed block.  An arrow along the contact's own link is
        moved beside it; ``beside`` (t_p) moves it beside t."""
        tails, tips, outers = self._arrows(np.array([i]), np.asarray(p, float)[None], np.asarray(fh, float)[None],
                                           np.array([float(length)]), beside)
        return tails[0], tips[0], outers[0]

    def _set_arrows(self, family: str, pts: Any, colors: list, shaft: float) -> None:
        """The arrows of ``family`` (``pts``: (n, 2, 3), an array or a list; ``colors``: n RGB tuples):
        their points updated in place, sent only when they changed (a new node when their number changes)."""
        name = f"/world/forces/{family}" if not family.startswith("torque_") else f"/world/torques/{family[7:]}"
        h = self._arrow_nodes.get(family)
        if h is not None and h._impl.removed:
            h = None
        if len(pts) == 0:
            if h is not None:
                h.visible = False
            return
        arr = np.asarray(pts, dtype=np.float32)
        if arr is pts:  # the message keeps its own copy
            arr = arr.copy()
        if h is not None and h._impl.props.points.shape == arr.shape:
            current = h._impl.props.points
            if not np.array_equal(current, arr):  # what viser's setter does, without its per-call type casts
                current[:] = arr
                h._queue_update("points", arr)
            if getattr(h, "_drawn_colors", None) != colors:
                h.colors = np.asarray(colors, dtype=np.uint8)
                h._drawn_colors = list(colors)
            h.visible = True
            return
        h = self._arrow_nodes[family] = self._add("arrows", name, arr, np.asarray(colors, dtype=np.uint8),
                                                  shaft_radius=shaft, head_radius=2.6 * shaft,
                                                  head_length=5.5 * shaft)
        h._drawn_colors = list(colors)

    def _set_force_labels(self, wanted: dict[str, tuple[str, np.ndarray]]) -> None:
        """Labels of the basis vectors (E1, P2, …) at their longest arrow's tail, and optional magnitudes of t."""
        for key, (text, pos) in wanted.items():
            group = "magnitudes" if key.startswith("mag/") else "forces"
            on = self.label_on[group]
            h = self._force_labels.get(key)
            if h is None or h._impl.removed:
                if not on:
                    continue
                h = self._add("label", f"/world/force_labels/{key}", text, position=tuple(pos),
                              font_screen_scale=LABEL_SCALE * (0.85 if group == "magnitudes" else 1.0),
                              anchor="center-center")
                self._force_labels[key] = h
            h._wanted = True
            if on:
                h.position = tuple(pos)
                if h.text != text:
                    h.text = text
            h.visible = on
        for key, h in self._force_labels.items():
            if key not in wanted and not h._impl.removed:
                h._wanted = False
                h.visible = False

    # ----------------------------------------------------------------- gizmo
    def show_gizmo(self, name: str, position: np.ndarray, rotations: bool,
                   on_release: Callable[[list[float], np.ndarray], None]) -> None:
        """Replace the gizmo by one at ``position`` (model units): drag to move, and with ``rotations``
        rotate; when the user lets go, ``on_release(position, R)`` (model units, the rotation made)."""
        self.remove_gizmo()
        gizmo = self.gizmo = self.client.scene.add_transform_controls(
            f"/world/gizmo/{name}", scale=2 * self.scale, position=tuple(self.k * position),
            disable_rotations=not rotations, depth_test=False)

        @gizmo.on_update
        @self.guarded
        def _(event: Any) -> None:
            if event.phase != "end":  # re-decompose when the user lets go, not on every pose
                return
            on_release([float(v) / self.k for v in gizmo.position], quaternion_matrix(gizmo.wxyz))

    def remove_gizmo(self) -> None:
        if self.gizmo is not None:
            if not self.gizmo._impl.removed:
                self.gizmo.remove()
            self.gizmo = None

"""The scene as primitives in world coordinates (display units), for a figure drawn without the browser:
:func:`scene_picture` reads what the scene has drawn — the object's mesh where it is posed, the links'
axes, the joints, the fixed blocks, the contacts, the friction cones in their colours, the force arrows
of each family as the :class:`~.forces.Forces` of the last :class:`~grasp_explorer.frontend.view_state.ForceFrame`
placed them, and the labels shown — into a :class:`Picture`.  Nothing here comes from the browser: the
nodes' arguments as the server sent them.  :mod:`grasp_explorer.frontend.figure_marks` projects a Picture.

Every colour is read from the drawing (or from :mod:`.style` at run time), so a figure has the scene's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry import SHARP_ANGLE
from .nodes import alive, arrow_props, node_pose, shown
from .style import COLORS, CONE_KEYS, basis_color

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class Arrow:
    """One force (or torque) arrow: from ``tail`` to ``tip``; ``key`` is its legend entry (t, t_p, E1,
    P2, torque, A)."""

    tail: np.ndarray
    tip: np.ndarray
    color: RGB
    shaft: float
    head_radius: float
    head_length: float
    key: str


@dataclass(frozen=True)
class Cone:
    """A friction cone: apex at the contact, opening along ``axis`` (out of the object), ``height`` long,
    ``radius`` across its rim; ``state`` inside or outside."""

    apex: np.ndarray
    axis: np.ndarray
    height: float
    radius: float
    color: RGB
    opacity: float
    state: str


@dataclass
class Picture:
    """What the scene shows, in world coordinates (display units)."""

    vertices: np.ndarray  # the object's mesh, posed
    faces: np.ndarray
    object_color: RGB
    object_opacity: float
    edge_color: RGB
    sharp_angle: float
    links: list[tuple[np.ndarray, np.ndarray, RGB, float]] = field(default_factory=list)  # (a, b, colour, radius)
    joints: list[tuple[np.ndarray, np.ndarray, RGB, float]] = field(default_factory=list)  # cylinders' ends
    blocks: list[tuple[np.ndarray, float, RGB]] = field(default_factory=list)  # (centre, edge, colour)
    contacts: list[tuple[str, np.ndarray, float, RGB]] = field(default_factory=list)  # (name, centre, radius, colour)
    cones: list[Cone] = field(default_factory=list)
    arrows: list[Arrow] = field(default_factory=list)
    labels: list[tuple[str, str, np.ndarray]] = field(default_factory=list)  # (group, text, position)

    def drawn(self) -> set[str]:
        """The legend entries this picture draws: its arrows' keys and its cones' states."""
        return {a.key for a in self.arrows} | {c.state for c in self.cones}

    def points(self) -> np.ndarray:
        """Every point a figure must show (the object, the mechanism, the cones' rims, the arrows), (n, 3)."""
        pts = [self.vertices.reshape(-1, 3)]
        for a, b, _, r in self.links + self.joints:
            pts += [a[None], b[None]]
        pts += [c[None] for c, _, _ in self.blocks] + [c[None] for _, c, _, _ in self.contacts]
        for cone in self.cones:
            pts.append(cone_rim(cone, 12))
        for arrow in self.arrows:
            pts += [arrow.tail[None], arrow.tip[None]]
        return np.vstack(pts)


def cone_rim(cone: Cone, sections: int = 48) -> np.ndarray:
    """Points around a cone's rim, (sections, 3)."""
    n = cone.axis / max(float(np.linalg.norm(cone.axis)), 1e-300)
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    return cone.apex + cone.height * n + cone.radius * (np.outer(np.cos(ang), a) + np.outer(np.sin(ang), b))


def _frame(handle: Any) -> tuple[np.ndarray, np.ndarray]:
    """A node's pose as ``(R, p)`` (the identity for none)."""
    if handle is None or not alive(handle):
        return np.eye(3), np.zeros(3)
    p, R = node_pose(handle)
    return R, p


def scene_picture(scene: Any) -> Picture:
    """The primitives of ``scene`` (a :class:`~.stage.Scene` that has drawn a model and its forces)."""
    mech, st = scene.mech, scene.style
    geo = mech.source.system.geometry
    k = mech.k
    R, p = _frame(mech.obj_handle)
    obj_color = tuple(mech.obj_handle.color) if alive(mech.obj_handle) else COLORS["object"]
    pic = Picture(vertices=(k * np.asarray(mech.mesh.vertices, float)) @ R.T + p, faces=np.asarray(mech.mesh.faces),
                  object_color=obj_color, object_opacity=st.object_opacity, edge_color=COLORS["edge"],
                  sharp_angle=float(SHARP_ANGLE))
    frames = {link: _frame(h) for link, h in mech.link_handles.items()}
    for j, joint in enumerate(mech.joints):  # each moving link: its joint to its contacts and child joints
        link = joint["child"]
        Rl, pl = frames.get(link, (np.eye(3), np.zeros(3)))
        o = k * geo.joint_origins[j]
        ends = [k * geo.contact_positions[i] for i, ln in enumerate(geo.contact_links) if ln == link]
        ends += [k * geo.joint_origins[jj] for jj, other in enumerate(mech.joints) if other["parent"] == link]
        color = mech.chain_color.get(link, COLORS["link"])
        for e in ends:
            pic.links.append((Rl @ o + pl, Rl @ e + pl, color, st.link_radius))
    for j, joint in enumerate(mech.joints):
        Rp, pp = frames.get(joint["parent"], (np.eye(3), np.zeros(3)))
        o, ax = k * geo.joint_origins[j], np.asarray(geo.joint_axes[j], float)
        revolute = joint.get("type", "revolute") == "revolute"
        half = st.revolute_half if revolute else st.prismatic_half
        r = st.revolute_radius if revolute else st.prismatic_radius
        pic.joints.append((Rp @ (o - half * ax) + pp, Rp @ (o + half * ax) + pp, COLORS["joint"], r))
    pic.blocks = [(np.asarray(c, float), st.fixed_box, COLORS["fixed"]) for _, c in mech.fixed_boxes]
    for i, c in enumerate(mech.contacts):
        link = geo.contact_links[i]
        color = COLORS["fixed"] if link in geo.fixed_links else mech.chain_color.get(link, COLORS["link"])
        where, normal = np.asarray(mech.where[i], float), np.asarray(mech.normals[i], float)
        pic.contacts.append((str(c["name"]), where, st.sphere_radius, color))
        h, mu = mech.cone_handles.get(c["name"]), mech.friction[i]
        if mu is not None and h is not None and shown(h):
            color = tuple(int(v) for v in h.color)
            pic.cones.append(Cone(where, -normal, st.cone_height, mu * st.cone_height, color, st.cone_opacity,
                                  _cone_state(color)))
    pic.arrows = _arrows(scene)
    pic.labels = [(g, str(t), np.asarray(x, float)) for g, t, x in scene.label_points()]
    return pic


def _cone_state(color: RGB) -> str:
    """The cone state (one of :data:`~.style.CONE_KEYS`) a cone drawn in ``color`` shows (its legend key)."""
    for key in CONE_KEYS:
        if tuple(COLORS[key]) == color:
            return key
    return "outside"


def _basis_key(family: str, color: RGB, n: int) -> str:
    """The basis vector (E1, P2, …) drawn in ``color``, of the ``n`` of ``family``."""
    for j in range(n):
        if tuple(basis_color(family, j, n)) == color:
            return f"{family}{j + 1}"
    return family


def _arrows(scene: Any) -> list[Arrow]:
    """The arrows shown, each with its legend key."""
    dec = scene.source.decomposition
    sizes = {"E": int(np.asarray(dec.E).shape[1]) if dec is not None else 0,
             "P": int(np.asarray(dec.P).shape[1]) if dec is not None else 0}
    out: list[Arrow] = []
    for family, h in scene.forces.arrow_nodes.items():
        if h is None or not shown(h):
            continue
        pts, cols, shaft, head_r, head_l = arrow_props(h)
        for (tail, tip), col in zip(pts, cols):
            color: RGB = tuple(int(v) for v in col)
            if family.startswith("torque_"):
                key = "torque"
            elif family in sizes:
                key = _basis_key(family, color, sizes[family])
            else:
                key = family
            out.append(Arrow(np.array(tail), np.array(tip), color, shaft, head_r, head_l, key))
    return out


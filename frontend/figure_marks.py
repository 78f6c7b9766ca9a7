"""A :class:`~grasp_explorer.frontend.scene.picture.Picture` seen by a figure's camera, as flat vector marks
(paths, circles, text) in the figure's pixels, back to front: what :mod:`grasp_explorer.frontend.figure_vector`
writes as SVG and PDF.

* The object: its faces flat-shaded by their normals (a light from the upper left, as the scene's key
  light), back faces culled, in one translucent layer (so that faces sharing an edge do not darken it);
  its sharp edges and its silhouette over it, the edges behind it dashed and faint.
* Links as thick polylines with a dark rim, joints as short thick bars (a circle when seen along their
  axis), fixed blocks as their visible faces, contacts as circles, friction cones as their outline
  (translucent, in the cone's colour), force arrows as one outline each (shaft and head), in the scene's
  colours and widths (perspective: nearer is wider).
* Painter's order: every mark is drawn behind the object when the object's front surface is nearer
  along the ray through it (so a contact on the far side shows through the object), else in front,
  each side far to near.
* The labels on top, where the scene puts them (kept inside the scene box).

Pure numpy; colours come from the picture (the scene's style at run time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .figure import _basis
from .scene.picture import Picture, cone_rim

RGB = tuple[int, int, int]


@dataclass
class Mark:
    """One thing to draw: a ``path`` (``pts`` (k, 2), closed or not), a ``circle`` (``pts`` its centre,
    radius ``r``), a ``rect`` (``pts`` two corners, corner radius ``r``) or a ``text`` (``pts`` its
    anchor on the baseline, ``size`` px, ``anchor`` start or middle)."""

    kind: str
    pts: np.ndarray
    fill: Optional[RGB] = None
    fill_alpha: float = 1.0
    stroke: Optional[RGB] = None
    stroke_alpha: float = 1.0
    width: float = 0.0
    closed: bool = True
    cap: str = "round"
    dash: Optional[tuple[float, float]] = None
    r: float = 0.0
    text: str = ""
    size: float = 0.0
    bold: bool = False
    anchor: str = "start"
    role: str = ""  # what it is (an SVG class): object, link, joint, block, contact, cone, arrow-t, label, …


@dataclass
class Layer:
    """Marks drawn together; ``opacity`` < 1: the layer as a whole is translucent (an SVG group's
    opacity, a PDF transparency group)."""

    name: str
    marks: list[Mark]
    opacity: float = 1.0


class View:
    """A pinhole camera onto a scene box: ``(x, y)`` pixels of the figure (the box at ``origin``) and depth."""

    def __init__(self, position, look_at, up, fov: float, box: tuple[int, int], origin: tuple[float, float] = (0, 0)):
        self.pos = np.asarray(position, float)
        self.f, self.right, self.up = _basis(position, look_at, up)
        self.focal = 0.5 * box[1] / np.tan(0.5 * fov)
        self.cx, self.cy = origin[0] + 0.5 * box[0], origin[1] + 0.5 * box[1]
        self.box = (float(origin[0]), float(origin[1]), float(origin[0] + box[0]), float(origin[1] + box[1]))

    def __call__(self, pts) -> tuple[np.ndarray, np.ndarray]:
        rel = np.asarray(pts, float).reshape(-1, 3) - self.pos
        d = np.maximum(rel @ self.f, 1e-9)
        return np.stack([self.cx + self.focal * (rel @ self.right) / d, self.cy - self.focal * (rel @ self.up) / d], 1), d

    def size(self, length: float, depth) -> np.ndarray:
        """Pixels a world ``length`` spans at ``depth``."""
        return self.focal * length / np.asarray(depth, float)

    def light(self) -> np.ndarray:
        """Towards the key light: from the upper left, in front."""
        v = -0.9 * self.right + 1.0 * self.up - 0.8 * self.f
        return v / np.linalg.norm(v)


def shade(color: RGB, normal: np.ndarray, light: np.ndarray) -> RGB:
    """``color`` lit by ``light`` on a face of unit ``normal`` (ambient and diffuse)."""
    k = 0.62 + 0.45 * max(0.0, float(normal @ light))
    return tuple(int(min(255, round(c * k))) for c in color)


def darker(color: RGB, k: float = 0.6) -> RGB:
    return tuple(int(round(c * k)) for c in color)


def _object(pic: Picture, view: View, unit: float) -> tuple[list[Mark], list[Mark], list[Mark], np.ndarray]:
    """The object's hidden edges, front faces and visible edges, and its front triangles (m, 3, 3: x, y, depth)."""
    V, F = np.asarray(pic.vertices, float), np.asarray(pic.faces, int)
    if not len(F):
        return [], [], [], np.zeros((0, 3, 3))
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    centroid = tri.mean(1)
    if float(np.einsum("ij,ij->i", n, centroid - V.mean(0)).sum()) < 0:  # wound inwards: turn the normals out
        n = -n
    front = np.einsum("ij,ij->i", n, view.pos - centroid) > 0
    xy, d = view(V)
    light = view.light()
    order = np.argsort(-d[F].mean(1))
    faces = [Mark("path", xy[F[i]], fill=shade(pic.object_color, n[i], light), stroke=shade(pic.object_color, n[i], light),
                  width=0.6 * unit, role="object") for i in order if front[i]]
    hidden, visible = [], []
    try:
        import trimesh

        mesh = trimesh.Trimesh(V, F, process=False)
        adj, edges = mesh.face_adjacency, mesh.face_adjacency_edges
        sharp = mesh.face_adjacency_angles > pic.sharp_angle
        f1, f2 = front[adj[:, 0]], front[adj[:, 1]]
        for (a, b), s, x1, x2 in zip(edges, sharp, f1, f2):
            if x1 != x2 or (s and (x1 or x2)):  # the silhouette, and the sharp edges in view
                visible.append(Mark("path", xy[[a, b]], stroke=pic.edge_color, width=1.6 * unit, closed=False,
                                    role="object-edge"))
            elif s:
                hidden.append(Mark("path", xy[[a, b]], stroke=pic.edge_color, stroke_alpha=0.35, width=1.0 * unit,
                                   closed=False, dash=(5 * unit, 4 * unit), role="object-hidden-edge"))
    except Exception:  # noqa: BLE001 - an odd mesh: its faces without outline
        pass
    ftri = np.concatenate([xy[F[front]], d[F[front]][:, :, None]], axis=2)
    return hidden, faces, visible, ftri


def _behind(q: np.ndarray, depth: np.ndarray, ftri: np.ndarray) -> np.ndarray:
    """Which points (x, y) at ``depth`` the object's front surface (triangles ``ftri``) hides (in chunks of
    points, so that a mesh of many faces needs a bounded amount of memory)."""
    if not len(ftri) or not len(q):
        return np.zeros(len(q), bool)
    step = max(1, int(1_000_000 // len(ftri)))
    if len(q) > step:
        return np.concatenate([_behind(q[i:i + step], depth[i:i + step], ftri) for i in range(0, len(q), step)])
    a, b, c = ftri[:, 0, :2], ftri[:, 1, :2], ftri[:, 2, :2]
    v0, v1 = b - a, c - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    ok = np.abs(den) > 1e-12
    den = np.where(ok, den, 1.0)
    w = q[:, None, :] - a[None]
    s = (w[..., 0] * v1[None, :, 1] - v1[None, :, 0] * w[..., 1]) / den
    t = (v0[None, :, 0] * w[..., 1] - w[..., 0] * v0[None, :, 1]) / den
    inside = ok & (s >= 0) & (t >= 0) & (s + t <= 1)
    z = ftri[None, :, 0, 2] * (1 - s - t) + ftri[None, :, 1, 2] * s + ftri[None, :, 2, 2] * t
    return (inside & (z < depth[:, None] - 1e-6)).any(axis=1)


def _stick(a2, b2, width: float, color: RGB, role: str, unit: float) -> list[Mark]:
    """A thick bar from ``a2`` to ``b2`` with a dark rim (round ends)."""
    pts = np.array([a2, b2])
    return [Mark("path", pts, stroke=darker(color), width=width + 1.6 * unit, closed=False, role=role),
            Mark("path", pts, stroke=color, width=width, closed=False, role=role)]


def _arrow(view: View, arrow, unit: float) -> list[Mark]:
    """An arrow as one outline: shaft and head, in its colour."""
    (t2, p2), (dt, dp) = view(np.array([arrow.tail, arrow.tip]))
    axis = arrow.tip - arrow.tail
    length = float(np.linalg.norm(axis))
    head_l = min(arrow.head_length, 0.6 * length)
    (n2,), (dn,) = view((arrow.tip - axis / max(length, 1e-300) * head_l)[None])
    ws, hw = 0.5 * 2 * view.size(arrow.shaft, 0.5 * (dt + dn)), view.size(arrow.head_radius, dn)
    ws, hw = max(float(ws), 0.6 * unit), max(float(hw), 2.0 * unit)
    d = p2 - t2
    L = float(np.linalg.norm(d))
    role = f"arrow arrow-{arrow.key}"
    if L < 1e-6 or L < 0.5 * hw:  # seen end-on: a dot with a ring
        return [Mark("circle", p2, fill=arrow.color, stroke=darker(arrow.color), width=unit, r=hw, role=role)]
    d /= L
    nrm = np.array([-d[1], d[0]])
    neck = t2 + d * max(0.0, float((n2 - t2) @ d))
    pts = np.array([t2 + nrm * ws, neck + nrm * ws, neck + nrm * hw, p2, neck - nrm * hw, neck - nrm * ws, t2 - nrm * ws])
    return [Mark("path", pts, fill=arrow.color, stroke=darker(arrow.color, 0.8), width=0.5 * unit, role=role)]


def _convex_hull(p: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(p, 6)))
    if len(pts) < 3:
        return np.array(pts)

    def half(seq):
        out: list = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(q)
        return out
    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def _block(view: View, centre: np.ndarray, edge: float, color: RGB, unit: float) -> list[Mark]:
    """A fixed block's visible faces, shaded."""
    out, light, h = [], view.light(), 0.5 * edge
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            c = centre + h * n
            if n @ (view.pos - c) <= 0:
                continue
            u, v = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            quad = np.array([c + h * (su * u + sv * v) for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            xy, _ = view(quad)
            col = shade(color, n, light)
            out.append(Mark("path", xy, fill=col, stroke=darker(color), width=0.8 * unit, role="block"))
    return out


def scene_marks(pic: Picture, view: View) -> list[Layer]:
    """The layers of the picture's marks, back to front."""
    unit = (view.box[3] - view.box[1]) / 1080.0  # pixels per pixel of a 1080-high figure
    hidden, faces, visible, ftri = _object(pic, view, unit)
    items: list[tuple[np.ndarray, list[Mark]]] = []  # (representative point, marks)
    for a, b, color, r in pic.links:
        (a2, b2), d = view(np.array([a, b]))
        items.append((0.5 * (a + b), _stick(a2, b2, float(view.size(2 * r, d.mean())), color, "link", unit)))
    for a, b, color, r in pic.joints:
        (a2, b2), d = view(np.array([a, b]))
        w = float(view.size(2 * r, d.mean()))
        items.append((0.5 * (a + b), [Mark("path", np.array([a2, b2]), stroke=darker(color), width=w + 1.6 * unit,
                                           closed=False, cap="round", role="joint"),
                                      Mark("path", np.array([a2, b2]), stroke=color, width=w, closed=False,
                                           cap="round", role="joint")]))
    for centre, edge, color in pic.blocks:
        items.append((centre, _block(view, centre, edge, color, unit)))
    for cone in pic.cones:
        rim = cone_rim(cone)
        xy, _ = view(np.vstack([cone.apex[None], rim]))
        hull = _convex_hull(xy)
        items.append((cone.apex + 0.5 * cone.height * cone.axis,
                      [Mark("path", hull, fill=cone.color, fill_alpha=cone.opacity, stroke=darker(cone.color, 0.8),
                            stroke_alpha=0.8, width=1.0 * unit, role=f"cone cone-{cone.state}")]))
    for name, centre, r, color in pic.contacts:
        (c2,), (d,) = view(centre[None])
        items.append((centre, [Mark("circle", c2, fill=color, stroke=darker(color), width=1.2 * unit,
                                    r=max(float(view.size(r, d)), 2.0 * unit), role="contact")]))
    for arrow in pic.arrows:
        items.append((0.5 * (arrow.tail + arrow.tip), _arrow(view, arrow, unit)))
    reps = np.array([p for p, _ in items]).reshape(-1, 3)
    q, depth = view(reps)
    back = _behind(q, depth, ftri)
    order = np.argsort(-depth, kind="stable")
    behind = [m for i in order if back[i] for m in items[i][1]]
    front = [m for i in order if not back[i] for m in items[i][1]]
    return [Layer("hidden-edges", hidden), Layer("behind-object", behind),
            Layer("object", faces, opacity=pic.object_opacity), Layer("object-edges", visible),
            Layer("mechanism-and-forces", front)]


def label_marks(pic: Picture, view: View, measure, sizes) -> list[Mark]:
    """The scene's labels (black on white boxes) where the scene puts them, inside the scene box; one that
    would overlap one drawn before is drawn at the next of ``sizes`` (px, largest first).
    ``measure(text, px)``: a text's width."""
    x0, y0, x1, y1 = view.box
    unit = (y1 - y0) / 1080.0
    sizes = [max(6.0, float(px)) for px in sizes]
    out: list[Mark] = []
    boxes: list[tuple[float, float, float, float]] = []
    for _group, text, pos in pic.labels:
        if not text:
            continue
        (c,), _ = view(pos[None])
        if not (np.isfinite(c).all() and x0 <= c[0] < x1 and y0 <= c[1] < y1):
            continue
        for px in sizes:
            hw, hh = 0.5 * measure(text, px) + 0.3 * px, 0.72 * px
            bx, by = min(max(c[0], x0 + hw + 1), x1 - hw - 1), min(max(c[1], y0 + hh + 1), y1 - hh - 1)
            rect = (bx - hw, by - hh, bx + hw, by + hh)
            if not any(rect[0] < r[2] and r[0] < rect[2] and rect[1] < r[3] and r[1] < rect[3] for r in boxes):
                break
        boxes.append(rect)
        out.append(Mark("rect", np.array([rect[:2], rect[2:]]), fill=(255, 255, 255), stroke=(200, 200, 200),
                        width=max(1.0, unit), r=max(2.0, px / 6), role="label-box"))
        out.append(Mark("text", np.array([bx, by + 0.36 * px]), fill=(0, 0, 0), text=text, size=px, anchor="middle",
                        role="label"))
    return out

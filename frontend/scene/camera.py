"""The camera of one tab's scene: the fitted view (every point of the model in the visible part of the
canvas), the named views, the model's own view, viser's "Reset View" pose, the watchdog that aims a
client's camera once it exists, and :func:`projector`, the one pinhole projection the label layout uses.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import viser

from ..geometry import perpendicular, unit
from .nodes import set_initial_camera
from .style import VISER_DEFAULT_CAMERA, SceneStyle, panel_cover


@dataclass(frozen=True)
class CameraView:
    """A camera pose in display units."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]


@dataclass(frozen=True)
class Projector:
    """A pinhole camera at ``eye`` looking along ``forward`` (``right``, ``up`` its screen axes), with
    ``focal`` pixels per unit of tangent: screen coordinates from the principal point, y up."""

    eye: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    focal: float

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (n, 3) on the screen: ``(q, z)``, q (n, 2) pixels, z (n,) depths along the view."""
        rel = np.asarray(pts, float).reshape(-1, 3) - self.eye
        z = np.maximum(rel @ self.forward, 1e-6)
        return np.stack([rel @ self.right, rel @ self.up], 1) * self.focal / z[:, None], z

    def lift(self, q: np.ndarray, z: float) -> np.ndarray:
        """The point at depth ``z`` that projects to screen point ``q``."""
        return self.eye + self.forward * z + (self.right * q[0] + self.up * q[1]) * z / self.focal


def projector(view: CameraView, height: float, fov: float) -> Projector:
    """The projector of ``view`` on a canvas ``height`` pixels high with vertical field of view ``fov``."""
    eye = np.array(view.position, float)
    f = unit(np.array(view.target, float) - eye)
    right = unit(np.cross(f, view.up))
    return Projector(eye, f, right, np.cross(right, f), 0.5 * height / np.tan(0.5 * fov))


class Camera:
    """The client's camera as the scene aims it."""

    def __init__(self, client: viser.ClientHandle, style: SceneStyle) -> None:
        self.client, self.style = client, style
        self.fitted: Optional[CameraView] = None
        self.model_view: Optional[CameraView] = None

    def reported(self, attr: str, default: float) -> float:
        """A number the client reported about its camera (``default`` before it has)."""
        try:
            return float(getattr(self.client.camera, attr, 0.0) or default)
        except Exception:  # noqa: BLE001 - viser asserts until the client's first camera message
            return default

    def canvas(self) -> tuple[float, float]:
        """The part of the canvas the scene is seen in (pixels): the panel covers the right of a wide one."""
        W = self.reported("image_width", 1920.0)
        H = self.reported("image_height", 1080.0)
        return W - panel_cover(W), H

    def bounds(self, margin: float) -> np.ndarray:
        """The visible canvas, ``margin`` pixels inside, in screen coordinates from the principal point:
        [[x_lo, y_lo], [x_hi, y_hi]] (the panel covers the right)."""
        W, H = self.canvas()
        full_w = self.reported("image_width", 1920.0)
        return np.array([[-0.5 * full_w + margin, -0.5 * H + margin], [-0.5 * full_w + W - margin, 0.5 * H - margin]])

    def projector(self, view: Optional[CameraView] = None) -> Projector:
        """The projector of ``view`` (default: the fitted view) on the visible canvas."""
        return projector(view or self.fitted, self.canvas()[1], self.style.fov)

    def current(self) -> Optional[CameraView]:
        """Where the client's camera is now (None: it has not reported one yet)."""
        try:
            cam = self.client.camera
            view = CameraView(tuple(map(float, cam.position)), tuple(map(float, cam.look_at)),
                              tuple(map(float, cam.up_direction)))
        except Exception:  # noqa: BLE001 - viser asserts until the client's first camera message
            return None
        d = np.subtract(view.position, view.target)
        return view if np.all(np.isfinite(d)) and np.linalg.norm(d) > 1e-9 else None

    def fit(self, model: dict, planar: bool, thin: np.ndarray, pts: np.ndarray) -> None:
        """The fitted view and the model's view of a new drawing whose points are ``pts``."""
        self.fitted = self.fit_view(default_direction(model, planar, thin), pts)
        mv = model.get("view")
        self.model_view = None if not mv else self.fit_view(
            (np.subtract(mv["position"], mv["target"]).astype(float), np.asarray(mv.get("up", [0, 0, 1]), float)), pts)

    def fit_view(self, direction: tuple[np.ndarray, np.ndarray], pts: np.ndarray) -> CameraView:
        """The camera looking from ``direction = (towards the camera, up)`` at ``pts``, as close as it
        can be with every point in the visible part of the canvas (10 % margin)."""
        d, up = (np.asarray(v, float) for v in direction)
        d = unit(d)
        if abs(d @ unit(up)) > 0.999:
            up = perpendicular(d)
        f = -d
        right = unit(np.cross(f, up))
        up = np.cross(right, f)
        center = 0.5 * (pts.min(0) + pts.max(0))
        W, H = self.canvas()
        tv = np.tan(0.5 * self.style.fov) * self.style.fit_fill
        th = tv * W / H
        rel = pts - center
        x, y, z = rel @ right, rel @ up, rel @ f
        pad = self.style.fit_pad  # glyphs (boxes, spheres) around the points
        dist = float(max(np.max((np.abs(x) + pad) / th - z), np.max((np.abs(y) + pad) / tv - z), 0.5))
        # The panel covers the right of the canvas: shift the camera so the scene sits in the visible part.
        full_w = self.reported("image_width", 1920.0)
        shift = (full_w - W) / H * np.tan(0.5 * self.style.fov) * dist if full_w > W else 0.0
        target = center + right * shift
        return CameraView(tuple(target + dist * d), tuple(target), tuple(up))

    def named_view(self, which: str, pts: np.ndarray) -> CameraView:
        """``fit`` (the fitted view), ``front`` (from −y), ``side`` (from +x), ``top`` (from +z) or ``model``."""
        if which == "model":
            return self.model_view or self.fitted
        dirs = {"front": (np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
                "side": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
                "top": (np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))}
        if which in dirs:
            return self.fit_view(dirs[which], pts)
        return self.fitted

    def set_camera(self, view: Optional[CameraView], reset: bool = False) -> None:
        """Move the camera to ``view``; with ``reset``, also make it the view viser's "Reset View"
        returns to (the fitted view, not the view buttons' ones)."""
        if view is None:
            return
        if reset:
            set_initial_camera(self.client, view.position, view.target, view.up, self.style.fov)
        cam = self.client.camera
        try:
            cam.fov = self.style.fov
        except Exception:  # noqa: BLE001 - a camera without a field of view (tests' fake clients)
            pass
        # Position first: viser keeps the view direction when the position changes.
        cam.position = view.position
        cam.look_at = view.target
        cam.up_direction = view.up


def default_direction(model: dict, planar: bool, thin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """From where the fitted view looks (camera minus target) and its up: the model's view, else
    face-on to the plane the system spans (``thin``: its normal; planar models: from +z), tilted a little."""
    mv = model.get("view")
    if mv:
        d = np.subtract(mv["position"], mv["target"]).astype(float)
        return unit(d), unit(np.asarray(mv.get("up", [0, 0, 1]), float))
    if planar:
        return unit(np.array([0.0, -0.25, 1.0])), np.array([0.0, 1.0, 0.0])
    thin = thin.copy()
    if thin @ np.array([1.0, -0.7, 0.5]) < 0:
        thin = -thin
    up = np.array([0.0, 0.0, 1.0])
    if abs(thin @ up) > 0.9:
        return unit(thin + 0.3 * np.array([0, -1.0, 0])), np.array([0.0, 1.0, 0.0])
    view = thin + 0.3 * unit(np.cross(up, thin)) + 0.25 * up
    return unit(view), up


def camera_watchdog(ref: "weakref.ReferenceType[Any]", timeout: float = 15.0) -> None:
    """Until the client's camera shows the fitted view (or ``timeout`` passes): a client whose camera
    still sits at viser's default gets the fitted view again.  A pose sent before the client's camera
    existed is dropped by the client, and the first camera report can come before the model is
    drawn, so neither the first draw nor that report is enough on its own.  Holds only a weak
    reference to the scene: a closed tab is freed at once."""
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

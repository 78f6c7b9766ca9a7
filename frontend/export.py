"""Export a state of the explorer as ONE self-contained ``.html`` file that plays offline.

The file is Viser's own client page (its ``index.html``, one file with every script inlined) with a
recording of scene messages injected as ``window.__VISER_EMBED_DATA__`` (Viser's
:class:`~viser.infra.StateSerializer`, zstd-compressed msgpack, base64), plus an HTML overlay with
the model's name, y, z, the wrench (with units), what is shown and the legend.  Opened from
``file://`` it needs no server and fetches nothing from the network.

The recording (times in seconds of the file's clock; Viser's embedded player loops it):

* ``0`` the scene as the explorer draws it (object, mechanism, friction cones, labels, lights, the
  force arrows of the state's t) and the camera (the fitted view, or the view given), held
  :data:`HOLD_S`;
* the Δq/Δu animation of the Animate tab (the actual motion Δq − C_q Jᵀ E y and Δu, magnified, the
  arrows growing from t_p to t), :data:`~grasp_explorer.frontend.animation.FRAMES` frames;
* with a transient: the closed loop's step response of the Dynamics tab, sampled in
  :data:`~grasp_explorer.frontend.animation.TRANSIENT_FRAMES` frames, its end held, then the still
  picture again (as the tab shows it after a transient), held.

The scenes of the explorer are per browser tab (``client.scene``), and the CLI and the REST API have
no browser at all.  So every export draws its :class:`~grasp_explorer.frontend.scene.Scene` into a
private :class:`viser.ViserServer` that only exports use (:class:`HtmlExporter`): it listens on
loopback behind a :class:`~grasp_explorer.frontend.app.ViserDoor` whose secret nobody is told (every
websocket is refused; made by :func:`grasp_explorer.main.export_viser_server`), exports take turns
under a lock, and the Scene is given a stand-in client
(:class:`_ExportClient`: that server's scene API, its ``atomic``, and a camera that records the view
as Viser's camera messages).  The button, ``grasp-explorer export-html`` and ``POST /api/export/html``
all go through :func:`export_html`.
"""

from __future__ import annotations

import contextlib
import html
import io
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np

from grasp_explorer.engine import Limits, ModelError, PhysicsError, load_model
from grasp_explorer.engine.contacts import force_scale, zero_small
from grasp_explorer.engine.errors import error_text
from grasp_explorer.engine.paper_basis import coordinate_units, engine_coordinates

from .animation import FRAME_DT, FRAMES, TRANSIENT_FRAMES
from .figure import Caption
from .inputs import MAX_MAGNITUDE
from .motion import session_sample_magnification, swing_gain
from .scene import (COLORS, FAMILIES, FOV, LABEL_GROUPS, LABELS_OFF, NAMED_VIEWS, STYLE, Arrows, CameraView, Scene,
                    basis_color)
from .session import Session
from .view_state import CONE_STATES, ViewState

#: The canvas the exported scene is laid out for (labels, fitted view): a 1920×1080 projector.
EXPORT_CANVAS = (1920, 1080)
#: Seconds the still picture is held before the animation, and after the transient.
HOLD_S = 1.0
#: Seconds between the end of the Δq/Δu swing and the transient.
GAP_S = 0.5
#: Largest exported file (bytes); a larger one is refused (the REST API answers 422 naming it).
MAX_EXPORT_BYTES = 32 << 20
#: Models with more contacts or joints than this are not exported (drawing and recording them would
#: take seconds, the file tens of megabytes).
MAX_EXPORT_CONTACTS = 100
MAX_EXPORT_JOINTS = 100
#: Seconds an export waits for the one before it (exports take turns on the private server).
LOCK_TIMEOUT_S = 30.0
#: Exports running or waiting at once; one more is refused at once (ExportQueueFull), so that a crowd
#: of exports parks no more than this many of the server's threads.
MAX_QUEUED = 3
#: Samples of a transient, at most.
MAX_SAMPLES = 2000

DEFAULT_ARROWS = Arrows(shown=frozenset({"t"}), basis="all", gain=1.0)


class ExportBusy(RuntimeError):
    """Another export held the exporter for longer than :data:`LOCK_TIMEOUT_S`."""


class ExportQueueFull(ExportBusy):
    """:data:`MAX_QUEUED` exports are already running or waiting."""


@dataclass(frozen=True)
class TransientSpec:
    """The step response to record (the Dynamics tab's choices): the set-point step Δq(y) of eq. (26)
    (``set_points``), a wrench step ``wrench_step`` (model wrench coordinates), over ``horizon`` seconds
    (None: until the slowest mode has decayed) in ``samples`` samples."""

    set_points: bool = True
    wrench_step: Optional[tuple[float, ...]] = None
    horizon: Optional[float] = None
    samples: int = 300


@dataclass(frozen=True)
class ExportRequest:
    """A state to export: the model (a model dict; ``preset`` names it when it is a preset), y, z (in
    ``basis``: "engine", or "paper" for the model's printed ``paper_basis``), the wrench (None: the
    model's load), the arrows and label groups shown, the camera (None: ``view``, one of the View
    panel's named views, or else the fitted view), the Δq/Δu magnification (None: automatic), the
    set-point ghost, the transient (None: none) and the page's dark mode."""

    model: dict
    preset: Optional[str] = None
    y: Optional[Sequence[float]] = None
    z: Optional[Sequence[float]] = None
    wrench: Optional[Sequence[float]] = None
    arrows: Arrows = DEFAULT_ARROWS
    labels: Optional[dict[str, bool]] = None
    camera: Optional[CameraView] = None
    view: Optional[str] = None
    basis: str = "engine"
    magnification: Optional[float] = None
    ghost: bool = False
    transient: Optional[TransientSpec] = None
    dark: bool = False
    compare_t: Optional[Sequence[float]] = field(default=None, compare=False)


@dataclass
class ExportResult:
    """An exported file and what it took."""

    html: str
    seconds: float
    frames: int
    duration: float  # seconds of the file's animation loop

    @property
    def size(self) -> int:
        return len(self.html.encode("utf-8"))


# ----------------------------------------------------------------- the state
def _vector(values: Optional[Sequence[float]], n: int, name: str) -> Optional[np.ndarray]:
    """``values`` as n finite numbers (ModelError at field ``name`` otherwise); None stays None."""
    if values is None:
        return None
    try:
        v = np.asarray([float(x) for x in values], float)
    except (TypeError, ValueError):
        raise ModelError.single((name,), f"{name} must be a list of numbers") from None
    if v.size != n:
        raise ModelError.single((name,), f"{name} has {v.size} numbers; this model needs {n}")
    bad = np.flatnonzero(~np.isfinite(v) | (np.abs(v) > MAX_MAGNITUDE))
    if bad.size:
        raise ModelError.single((name, int(bad[0])), f"must be a finite number of magnitude at most {MAX_MAGNITUDE:g}")
    return v


def check_export_size(model: Any, where: tuple = ("model",)) -> None:
    """ModelError (at ``where``) for a model with more contacts or joints than an export draws
    (:data:`MAX_EXPORT_CONTACTS`, :data:`MAX_EXPORT_JOINTS`): read from its lists, nothing built, so
    that the server checks it before any work is admitted."""
    if not isinstance(model, dict):
        raise ModelError.single(where, "a model must be a JSON object")
    contacts, joints = model.get("contacts", []), model.get("joints", [])
    n_c = len(contacts) if isinstance(contacts, list) else 0
    n_j = len(joints) if isinstance(joints, list) else 0
    if n_c > MAX_EXPORT_CONTACTS or n_j > MAX_EXPORT_JOINTS:
        raise ModelError.single(where, f"an export draws at most {MAX_EXPORT_CONTACTS} contacts and "
                                       f"{MAX_EXPORT_JOINTS} joints (this model has {n_c} and {n_j})")


def session_for(req: ExportRequest, limits: Optional[Limits] = None) -> Session:
    """The :class:`Session` of ``req`` (ModelError naming the field for a bad model, y, z or wrench)."""
    where = ("preset",) if req.preset is not None and req.model is None else ("model",)
    if not isinstance(req.model, dict):
        raise ModelError.single(where, "a model must be a JSON object")
    lim = limits or Limits(max_contacts=MAX_EXPORT_CONTACTS, max_joints=MAX_EXPORT_JOINTS)
    try:
        load_model(req.model, lim)
    except ModelError as err:
        raise err.prefixed(where) from None
    check_export_size(req.model, where)
    s = Session()
    if not s.load_model_dict(req.model, preset=req.preset):
        raise ModelError.single(where, s.error or "the model cannot be drawn")
    y = _vector(req.y, s.dims["e"], "y")
    z = _vector(req.z, s.dims["p"], "z")
    w = _vector(req.wrench, s.system.G.shape[0], "wrench")
    if req.basis not in ("engine", "paper"):
        raise ModelError.single(("basis",), f"must be 'engine' or 'paper', not {req.basis!r}")
    y, z = engine_coordinates(s.decomposition, req.basis, y, z)  # ModelError naming 'basis' without its basis
    if req.basis == "paper":
        s.shown_basis = "paper"  # the caption gives y in the paper's basis too
    if req.view is not None and req.view not in NAMED_VIEWS:
        raise ModelError.single(("view",), f"must be one of {', '.join(NAMED_VIEWS)}, not {req.view!r}")
    if req.labels is not None:
        _check_label_groups(req.labels, ("labels",))
    if y is not None:
        s.y = y
    if z is not None:
        s.z = z
    s.wrench = w
    if req.magnification is not None and not (math.isfinite(req.magnification) and 0 <= req.magnification <= 1e12):
        raise ModelError.single(("magnification",), "must be a number between 0 and 1e12")
    tr = req.transient
    if tr is not None:
        if not 20 <= int(tr.samples) <= MAX_SAMPLES:
            raise ModelError.single(("transient", "samples"), f"must be between 20 and {MAX_SAMPLES}")
        if tr.horizon is not None and not (math.isfinite(tr.horizon) and 1e-3 <= tr.horizon <= 1e4):
            raise ModelError.single(("transient", "horizon"), "must be between 0.001 and 10000 seconds")
        _vector(tr.wrench_step, s.system.G.shape[0], "wrench_step")
    return s


# ----------------------------------------------------------------- captions
def _num(x: float, scale: float) -> str:
    return f"{zero_small(float(x), scale):.3g}"


def caption(s: Session, arrows: Arrows, labels: Optional[dict[str, bool]] = None, compare: bool = False,
            motion: Optional[str] = None, coordinates: Optional[str] = None) -> Caption:
    """The caption of the session's state: model and preset, y, z and the wrench with their units, what
    is shown (arrows, label groups, ``motion``: what plays) and the legend of the arrows as drawn;
    ``coordinates``: the basis the tab shows y and z in (default the session's ``shown_basis``)."""
    coordinates = s.shown_basis if coordinates is None else coordinates
    dec, units = s.decomposition, s.system.units
    f, length = units["force"], units["length"]
    values = []
    for key, vec, which in (("y", s.y, "E"), ("z", s.z, "P")):
        anchors, us = dec.basis_labels(which), coordinate_units(dec, which)
        scale = max(force_scale(vec), 1e-300)
        if vec.size == 0:
            values.append(f"{key}: none")
        for k in range(vec.size):
            values.append(f"{key}{k + 1} ({anchors[k]}) = {_num(vec[k], scale)} {us[k]}")
        paper = "E" if key == "y" else "P"
        if vec.size and coordinates == "paper" and s.paper_basis_usable_for(key):
            printed, pus = (s.y_in if key == "y" else s.z_in)("paper"), coordinate_units(dec, paper, paper=True)
            pscale = max(force_scale(printed), 1e-300)
            values.append(f"{key} in the paper's basis = (" + ", ".join(
                f"{_num(v, pscale)}{' ' + u if u else ''}" for v, u in zip(printed, pus)) + ")")
    w = s.spatial(s.system.wrench if s.wrench is None else s.wrench)
    wscale = max(force_scale(w), 1e-300)
    values.append(f"w force = ({', '.join(_num(v, wscale) for v in w[:3])}) {f}")
    values.append(f"w moment = ({', '.join(_num(v, wscale) for v in w[3:6])}) {f}·{length}")
    d = s.dims
    values.append(f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}")
    names = dict(FAMILIES)
    shown = [", ".join(names[k] for k, _ in FAMILIES if k in arrows.shown) or "no force arrows"]
    if arrows.basis != "all" and ({"E", "P"} & arrows.shown):
        shown[0] += f" ({arrows.basis} only)"
    shown[0] = "arrows: " + shown[0] + f"; arrow scale {arrows.gain:g}"
    if labels is not None:
        on = [label for key, label in LABEL_GROUPS if labels.get(key)]
        shown.append("labels: " + (", ".join(on) or "none"))
    if motion:
        shown.append(motion)
    legend: list[tuple[tuple[int, int, int], str]] = []
    keys: list[str] = []  # what each entry stands for (a figure keeps only what it draws: Caption.drawn_only)

    def entry(key: str, colour: tuple[int, int, int], text: str) -> None:
        keys.append(key)
        legend.append((colour, text))
    if "t" in arrows.shown:
        entry("t", COLORS["t"], "total force t = t_p + E y + P z")
    if "t_p" in arrows.shown:
        entry("t_p", COLORS["t_p"], "load share t_p = −G_K^R w")
    for key in ("E", "P"):
        if key not in arrows.shown:
            continue
        n = d["e" if key == "E" else "p"]
        anchors = dec.basis_labels(key)
        for k in range(n):
            if arrows.basis in ("all", f"{key}{k + 1}"):
                entry(f"{key}{k + 1}", basis_color(key, k, n), f"{key}{k + 1} basis ({anchors[k]})")
    if arrows.shown:  # a figure keeps it only where a torque is drawn (Caption.drawn_only)
        entry("torque", COLORS["t"], "contact torques (thin, in their force's colour)")
    if compare:
        entry("A", COLORS["A"], "optimum over ker G")
    for key, text in CONE_STATES:
        entry(key, COLORS[key], f"cone: {text}")
    preset = f"preset {s.preset}" if s.preset else "uploaded or edited model"
    return Caption(title=s.system.name, subtitle=f"{preset} · lengths in {length}, forces in {f}",
                   values=tuple(values), shown=tuple(shown), legend=tuple(legend),
                   legend_keys=tuple(keys))


# ------------------------------------------------------------ the recording
class _ExportCamera:
    """The stand-in client's camera: the pose :class:`Scene` sets (nothing is sent from here) and the
    export canvas's size.  The recording's camera is Viser's *initial* camera, sent by the scene's own
    ``set_initial_camera`` (``Scene.set_camera(..., reset=True)``): the player replays the recording from
    its start at every loop, and a live camera pose would pull a viewer who has orbited back each time."""

    def __init__(self) -> None:
        self.image_width, self.image_height = EXPORT_CANVAS
        self.fov, self.position, self.look_at, self.up_direction = FOV, (3.0, 3.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)


class _ExportClient:
    """What :class:`Scene` uses of a client, on the exporter's private server: ``scene`` (that
    server's scene API), ``atomic``, ``camera`` (:class:`_ExportCamera`), ``client_id`` and the
    connection whose ``queue_message`` takes the camera's "Reset View" pose (the recorded camera)."""

    client_id = "export"

    def __init__(self, server) -> None:
        self.scene = server.scene
        self.atomic = server.atomic
        self._websock_connection = server._websock_server
        self.camera = _ExportCamera()


class HtmlExporter:
    """The private Viser server exports are drawn on, one export at a time.

    ``factory`` makes that server (started with the first export): a server on loopback that nobody
    can connect to.  The composition root gives it (:func:`grasp_explorer.main.export_viser_server`,
    which guards the server as the explorer's own, with a door whose secret nobody is told): this
    module, below the explorer's app, cannot import it."""

    def __init__(self, factory: Optional[Callable[[], Any]] = None) -> None:
        self._lock = threading.Lock()
        self._queued = 0  # exports running or waiting for the lock
        self._queue_lock = threading.Lock()
        self._server = None
        self.factory = factory

    def _viser(self):
        if self._server is None:
            if self.factory is None:
                raise RuntimeError("the exporter has no Viser server: grasp_explorer.main sets its factory")
            with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: this server serves no one
                self._server = self.factory()
        return self._server

    def stop(self) -> None:
        with self._lock:
            if self._server is not None:
                with contextlib.redirect_stdout(io.StringIO()):  # viser's "Server stopped"
                    self._server.stop()
                self._server = None

    @contextlib.contextmanager
    def scene_client(self):
        """The private server's stand-in client, with its scene empty, for one drawing at a time (a
        figure drawn without a browser: :mod:`grasp_explorer.frontend.figure_file`)."""
        if not self._lock.acquire(timeout=LOCK_TIMEOUT_S):
            raise ExportBusy(f"another export has been running for over {LOCK_TIMEOUT_S:g} s; try again")
        try:
            server = self._viser()
            server.scene.reset()
            try:
                yield _ExportClient(server)
            finally:
                server.scene.reset()
        finally:
            self._lock.release()

    def export(self, req: ExportRequest, session: Optional[Session] = None,
               limits: Optional[Limits] = None) -> ExportResult:
        """The HTML file of ``req`` (ModelError for bad input, naming the field; PhysicsError if its
        dynamics cannot be built for a transient; ExportBusy if the exporter stays taken)."""
        s = session if session is not None else session_for(req, limits)
        with self._queue_lock:
            if self._queued >= MAX_QUEUED:
                raise ExportQueueFull(f"{self._queued} exports are already running or waiting (at most "
                                      f"{MAX_QUEUED}); try again in a few seconds")
            self._queued += 1
        try:
            return self._export_locked(req, s)
        finally:
            with self._queue_lock:
                self._queued -= 1

    def _export_locked(self, req: ExportRequest, s: Session) -> ExportResult:
        if not self._lock.acquire(timeout=LOCK_TIMEOUT_S):
            raise ExportBusy(f"another export has been running for over {LOCK_TIMEOUT_S:g} s; try again")
        try:
            t0 = time.perf_counter()
            server = self._viser()
            server.scene.reset()
            ws = server._websock_server
            serializer = ws.get_message_serializer(filter=lambda m: m.include_in_scene_serialization)
            try:
                frames, duration, motion = _record(_ExportClient(server), s, req, serializer)
                page = serializer.as_html(dark_mode=req.dark)
            finally:
                with ws._record_lock:
                    if serializer in ws._record_handles:
                        ws._record_handles.remove(serializer)
                server.scene.reset()
            cap = caption(s, req.arrows, _labels(req, s), compare=req.compare_t is not None, motion=motion)
            page = _with_overlay(page, cap, req.dark)
            return ExportResult(page, time.perf_counter() - t0, frames, duration)
        finally:
            self._lock.release()


def _labels(req: ExportRequest, s: Optional[Session] = None) -> dict[str, bool]:
    """The label groups shown: the request's, else the explorer's defaults (joint labels only up to
    ``max_joint_labels`` joints, as a tab shows a new model: a hand of 16 joints without them)."""
    labels = {key: key not in LABELS_OFF for key, _ in LABEL_GROUPS}
    if s is not None:
        labels["joints"] = len(s.drawn_model.get("joints", [])) <= STYLE.max_joint_labels
    labels.update(req.labels or {})
    return labels


def _record(client: _ExportClient, s: Session, req: ExportRequest, serializer) -> tuple[int, float, str]:
    """Draw ``req``'s scene on the stand-in client and record its animation: (frames, seconds, what plays)."""
    view_state = ViewState()
    scene = Scene(client, s, view_state, lambda fn: fn, lambda event: None)
    scene.draw_static(camera=True)
    for group, on in _labels(req, s).items():
        if view_state.labels.get(group) != on:
            scene.set_labels(group, on)
    view = req.camera if req.camera is not None else (None if req.view is None else scene.named_view(req.view))
    if view is not None:
        scene.set_camera(view, reset=True)  # recorded as the initial camera (see _ExportCamera)
    resp = s.response()
    arrows = req.arrows
    compare = None if req.compare_t is None else np.asarray(req.compare_t, float)
    scene.draw_forces(s.force_frame(resp.t, compare), arrows)
    serializer.insert_sleep(HOLD_S)
    frames, elapsed = 0, HOLD_S
    # The Δq/Δu swing of the Animate tab (AnimatePanel.prepare): the actual motion, out and back.
    dq = np.asarray(resp.dq if resp.dq_actual is None else resp.dq_actual, float)
    du = np.asarray(resp.du, float)
    ghost = np.asarray(resp.dq, float) if req.ghost else None
    if req.magnification is None:
        gain = swing_gain(s.drawn_model, s.system.geometry, s.spatial(du), dq, ghost, scene.mesh.vertices,
                          scene.extent / scene.k)
    else:
        gain = float(req.magnification)
    w = s.system.wrench if s.wrench is None else s.wrench
    t_p = -s.decomposition.GKR @ w
    t_end = np.asarray(resp.t, float)
    peak = max(force_scale(t_end), force_scale(t_p), 1e-12)
    for i in range(FRAMES + 1):
        a = 0.5 * (1.0 - math.cos(2.0 * math.pi * i / FRAMES))
        scene.show_pose(a * gain * dq, a * gain * du, s.force_frame(t_p + a * (t_end - t_p)), arrows,
                        None if ghost is None else a * gain * ghost, peak)
        serializer.insert_sleep(FRAME_DT)
        frames, elapsed = frames + 1, elapsed + FRAME_DT
    scene.clear_ghost()
    scene.draw_forces(s.force_frame(resp.t, compare), arrows)
    serializer.insert_sleep(GAP_S)
    elapsed += GAP_S
    motion = f"plays: Δq/Δu (actual motion{', set-point ghost' if ghost is not None else ''}, ×{gain:.3g})"
    if req.transient is not None:
        tr_spec = req.transient
        try:
            run = s.transient(horizon=tr_spec.horizon, samples=int(tr_spec.samples), set_points=tr_spec.set_points,
                              wrench_step=None if tr_spec.wrench_step is None
                              else np.asarray(tr_spec.wrench_step, float))
        except (ModelError, PhysicsError) as exc:
            raise PhysicsError(f"no transient: {error_text(exc)}") from None
        tr = run.transient
        amp = session_sample_magnification(s, tr.dq, tr.du, scene.extent / scene.k) if (np.any(run.dq_ref) or np.any(run.wrench_step)) else 1.0
        tpeak = max(float(np.abs(tr.t).max(initial=0.0)), 1e-12)
        n = tr.time.size
        for i in range(TRANSIENT_FRAMES + 1):
            k = int(round(i / TRANSIENT_FRAMES * (n - 1)))
            scene.show_pose(amp * tr.dq[k], amp * tr.du[k], s.force_frame(tr.t[k]), arrows, None, tpeak)
            serializer.insert_sleep(FRAME_DT)
            frames, elapsed = frames + 1, elapsed + FRAME_DT
        serializer.insert_sleep(HOLD_S)
        elapsed += HOLD_S
        scene.draw_rest()  # the still picture again, as the tab shows it after its transient
        scene.draw_forces(s.force_frame(resp.t, compare), arrows)
        serializer.insert_sleep(HOLD_S)
        elapsed += HOLD_S
        motion += f", then the transient over {tr.time[-1]:.3g} s (×{amp:.3g})"
    return frames, elapsed, motion + "; loops"


# -------------------------------------------------------------- the overlay
def _hex(rgb: tuple[int, int, int]) -> str:
    return "#%02x%02x%02x" % tuple(int(c) for c in rgb)


def overlay_html(cap: Caption, dark: bool) -> str:
    """The caption as a box over the right of the page (where the explorer's panel would be, so the
    scene, fitted for that, is not covered): plain HTML and CSS, nothing fetched."""
    fg, bg, edge = ("#f0f0f0", "rgba(24,26,30,0.88)", "#555") if dark else ("#1a1a1a", "rgba(255,255,255,0.9)", "#bbb")
    e = html.escape
    legend = "".join(f"<li><span class='sw' style='background:{_hex(c)}'></span>{e(t)}</li>" for c, t in cap.legend)
    values = "".join(f"<li>{e(v)}</li>" for v in cap.values)
    shown = "".join(f"<li>{e(v)}</li>" for v in cap.shown)
    return (
        "<style>#grasp-caption{position:fixed;top:1.2vh;right:1vw;width:18vw;min-width:240px;max-height:90vh;"
        f"overflow:auto;z-index:1000;background:{bg};color:{fg};border:1px solid {edge};border-radius:8px;"
        "padding:0.8em 1em;font:clamp(12px,0.95vw,26px)/1.35 system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;}"
        "#grasp-caption h1{font-size:1.35em;margin:0 0 0.2em}#grasp-caption h2{font-size:1em;margin:0.7em 0 0.2em}"
        "#grasp-caption p{margin:0;opacity:0.8}#grasp-caption ul{list-style:none;margin:0;padding:0}"
        "#grasp-caption .sw{display:inline-block;width:0.9em;height:0.9em;border-radius:2px;margin-right:0.45em;"
        "vertical-align:-0.1em}</style>"
        f"<div id='grasp-caption'><h1>{e(cap.title)}</h1><p>{e(cap.subtitle)}</p>"
        f"<h2>Legend</h2><ul id='grasp-legend'>{legend}</ul>"
        f"<h2>State</h2><ul>{values}</ul><h2>Shown</h2><ul>{shown}</ul>"
        "<p style='margin-top:0.6em'>Grasp Explorer export · plays offline · drag to orbit</p></div>")


def _with_overlay(page: str, cap: Caption, dark: bool) -> str:
    title = html.escape(f"{cap.title} — Grasp Explorer")
    page = page.replace("<title>Viser</title>", f"<title>{title}</title>", 1)
    end = page.rindex("</body>")
    return page[:end] + overlay_html(cap, dark) + page[end:]


#: The process's exporter (its private server starts with the first export).
EXPORTER = HtmlExporter()


def export_html(req: ExportRequest, session: Optional[Session] = None, limits: Optional[Limits] = None,
                max_bytes: int = MAX_EXPORT_BYTES) -> ExportResult:
    """The self-contained HTML file of ``req`` (see the module docstring); ModelError naming the field
    for bad input or a file over ``max_bytes``."""
    result = EXPORTER.export(req, session, limits)
    if result.size > max_bytes:
        raise ModelError.single(("model",), f"the exported file would be {result.size} bytes, over the limit "
                                            f"of {max_bytes} bytes: export fewer contacts, or no transient")
    return result


def file_name(s: Session) -> str:
    """A file name for the export of ``s`` (the preset's id, else the model's name, made safe)."""
    base = s.preset or s.system.name or "model"
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in base).strip("_") or "model"
    return safe[:80]


def _check_label_groups(groups: Any, field: tuple) -> None:
    """ModelError naming ``field`` when ``groups`` holds a key that is no label group."""
    keys = [key for key, _ in LABEL_GROUPS]
    bad = [k for k in groups if k not in keys]
    if bad:
        raise ModelError.single(field, f"unknown label groups {bad}: choose from {keys}")


def labels_of(shown: Any) -> dict[str, bool]:
    """The label groups shown, from a list of group keys (the others hidden): ModelError naming
    ``options.labels`` for an unknown one."""
    chosen = list(shown)
    _check_label_groups(chosen, ("options", "labels"))
    return {key: key in chosen for key, _ in LABEL_GROUPS}


def arrows_of(shown: Any) -> Arrows:
    """An :class:`Arrows` from a list of family keys (``t``, ``t_p``, ``E``, ``P``): ModelError naming
    ``options.arrows`` for an unknown one."""
    keys = {k for k, _ in FAMILIES}
    chosen = list(shown)
    bad = [k for k in chosen if k not in keys]
    if bad:
        raise ModelError.single(("options", "arrows"), f"unknown arrow families {bad}: choose from {sorted(keys)}")
    return Arrows(shown=frozenset(chosen), basis="all", gain=1.0)

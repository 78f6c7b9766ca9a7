"""The Viser explorer: every browser tab gets its own session, scene and panel.

:class:`Explorer` owns the Viser server (on an internal loopback port; the web
process relays it, see :mod:`grasp_explorer.frontend.web`).  Each connecting tab gets a
:class:`Tab`: a :class:`~grasp_explorer.frontend.session.Session` (its model, sliders and
undo history), the 3-D scene drawn in ``client.scene`` and the panel in
``client.gui``.  Closing the tab drops all of it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import socket
import threading
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import viser

from grasp_explorer.engine.linalg import matrix_norm, numerical_rank, same_span
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids

from .geometry import (friction_cone, link_frames, pick_surface, quaternion_matrix, rotation_vector, shape_mesh,
                       wxyz)
from grasp_explorer.engine.contacts import contact_wrench
from grasp_explorer.engine.errors import error_text

from .session import Session
from .sweep_view import SweepView

COLORS = {
    "t": (220, 40, 40), "t_p": (40, 90, 220), "E": (20, 160, 60), "P": (200, 120, 0),
    "torque": (150, 40, 190), "link": (70, 110, 200), "fixed": (120, 120, 120), "joint": (240, 140, 20),
    "object": (180, 200, 220), "A": (0, 190, 210), "inside": (40, 190, 70), "outside": (225, 50, 50), "normal": (90, 90, 90),
}
LOG = logging.getLogger("grasp_explorer.explorer")
FAMILIES = (("t_p", "load share t_p"), ("t", "total force t"), ("E", "active basis E"), ("P", "preload basis P"))
FRAMES = 48
FRAME_DT = 1 / 30
#: Frames of a transient's playback (about three seconds) and of a rigid-body motion's.
TRANSIENT_FRAMES = 90
#: Animation frames drawn at once across all tabs (the machine's cores): a frame that cannot get a
#: slot in time is skipped, so many animating tabs slow each other's frame rate, never the edits.
FRAME_SLOTS = threading.BoundedSemaphore(max(2, os.cpu_count() or 2))


class FrameBudget:
    """A token bucket shared by every animation: at most ``rate`` frames a second are drawn in all.

    One animating tab gets its full frame rate; thirty share the budget (a couple of frames a
    second each), so animations never take more than a bounded part of the process — the rest
    stays for edits and the REST API.
    """

    def __init__(self, rate: float, burst: float) -> None:
        self.rate, self.burst = float(rate), float(burst)
        self.tokens, self.last = float(burst), time.monotonic()
        self.lock = threading.Lock()
        self.drawn = self.skipped = 0

    def take(self) -> bool:
        with self.lock:
            now = time.monotonic()
            self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
            self.last = now
            if self.tokens >= 1.0:
                self.tokens -= 1.0
                self.drawn += 1
                return True
            self.skipped += 1
            return False


#: Frames per second drawn across all tabs (a frame costs 5-10 ms of one core: about 40 % of one).
FRAME_BUDGET = FrameBudget(rate=48.0, burst=6.0)
#: Largest magnitude accepted from a panel number (the model schema's bound).
MAX_MAGNITUDE = 1e12
PALETTE = ("#dc2828", "#285adc", "#14a03c", "#c87800", "#9628be", "#00a0b4", "#787878", "#e6409b", "#6e8c00",
           "#8c5a28", "#3c3cb4", "#b4b400")


@dataclass(frozen=True)
class ExplorerSettings:
    """What a deployment may configure about the explorer (``grasp-explorer serve`` flags)."""

    #: Where Viser itself listens. The default, a free port on loopback, is only reached through the
    #: main HTTP port's websocket relay (:mod:`grasp_explorer.frontend.web`); a fixed ``port`` on ``host`` also
    #: serves Viser's own page and websocket directly.
    host: str = "127.0.0.1"
    port: Optional[int] = None
    #: Open tabs beyond this get a "server full" page instead of a session.
    max_sessions: int = 64
    #: Model uploads larger than this are refused before their bytes are buffered.
    max_upload_bytes: int = 1 << 20


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Explorer:
    """The Viser server and its tabs (at most ``settings.max_sessions`` at a time)."""

    def __init__(self, settings: ExplorerSettings = ExplorerSettings()) -> None:
        self.settings = settings
        self.server = viser.ViserServer(host=settings.host, port=settings.port or free_port(), verbose=False)
        self.server.gui.configure_theme(control_width="large", show_logo=False)
        self.tabs: dict[int, Tab] = {}
        self.refused = 0  # tabs turned away because the server was full
        self._pending: set[int] = set()  # connected, Tab still being built
        self._gone: set[int] = set()  # disconnected while their Tab was being built
        self._lock = threading.Lock()
        self.uploads = UploadGuard(settings.max_upload_bytes, self._upload_refused)
        self.uploads.install(self.server._websock_server, self.server.gui)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def sessions(self) -> int:
        """Open sessions (tabs with a Tab, and tabs whose Tab is being built)."""
        with self._lock:
            return len(self.tabs) + len(self._pending)

    def _connect(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        with self._lock:
            full = len(self.tabs) + len(self._pending) >= self.settings.max_sessions
            if full:
                self.refused += 1
            else:
                self._pending.add(cid)
        if full:
            client.gui.add_markdown(
                f"## Grasp Explorer\n**This server is full**: {self.settings.max_sessions} sessions are open, "
                "the most it serves at once. Close another tab, or try again in a minute (reload this page).")
            return
        self.uploads.install(client._websock_connection, client.gui, client_id=cid)
        tab = None
        try:
            tab = Tab(client)
        except Exception as exc:  # noqa: BLE001 - this tab shows the error; the server keeps serving
            client.gui.add_markdown(f"**The explorer could not start this session** ({type(exc).__name__}: {exc}). "
                                    "Reload the page.")
        with self._lock:
            self._pending.discard(cid)
            if tab is not None and cid not in self._gone:
                self.tabs[cid] = tab
                tab = None
            self._gone.discard(cid)
        if tab is not None:  # the tab closed while it was being built
            tab.close()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        with self._lock:
            tab = self.tabs.pop(cid, None)
            if tab is None and cid in self._pending:
                self._gone.add(cid)
        if tab is not None:
            tab.close()

    def _upload_refused(self, client_id: Optional[int], message: str) -> None:
        with self._lock:
            tab = self.tabs.get(client_id) if client_id is not None else None
        if tab is not None:
            tab.show_error(message, edit=False)

    def stop(self) -> None:
        self.server.stop()


class UploadGuard:
    """Refuse uploads (model JSON, sweep tables) larger than ``max_bytes`` before their bytes are buffered.

    Viser assembles an upload from a ``FileTransferStartUpload`` message (declaring
    its size) and ``FileTransferPart`` messages, with no size limit of its own.
    The guard wraps Viser's handlers for both on a websocket interface (the
    server's and each client's): a start declaring more than ``max_bytes`` (or
    beyond ``MAX_TRANSFERS`` unfinished ones per tab) is dropped, and a transfer
    whose parts exceed what it declared is discarded.  It uses Viser's
    message-handler registry (``_incoming_handlers``), checked at install time so
    that a Viser version that changed it fails loudly instead of silently unguarded.
    """

    MAX_TRANSFERS = 4

    def __init__(self, max_bytes: int, on_refuse) -> None:
        self.max_bytes = int(max_bytes)
        self.on_refuse = on_refuse

    def install(self, interface, gui, client_id: Optional[int] = None) -> None:
        """Guard ``interface`` (a client's connection with its ``gui``; ``client_id=None``: the server's)."""
        import inspect

        from viser import _messages

        handlers = getattr(interface, "_incoming_handlers", None)
        kinds = (_messages.FileTransferStartUpload, _messages.FileTransferPart)
        if not isinstance(handlers, dict) or any(k not in handlers for k in kinds):
            raise RuntimeError("viser's upload handlers are not where this version of the explorer expects them")
        start_cbs, part_cbs = list(handlers[kinds[0]]), list(handlers[kinds[1]])
        if any(inspect.iscoroutinefunction(cb) for cb in start_cbs + part_cbs):
            raise RuntimeError("viser's upload handlers became coroutines: update UploadGuard")
        states = getattr(gui, "_current_file_upload_states", None)
        if not isinstance(states, dict):
            raise RuntimeError("viser's upload state is not where this version of the explorer expects it")
        transfers: dict[str, list[int]] = {}  # this client's unfinished uploads: uuid -> [bytes so far, declared]
        lock = threading.Lock()

        def start(cid, message) -> None:
            size = int(message.size_bytes)
            with lock:
                busy = len(transfers) >= self.MAX_TRANSFERS
            if size > self.max_bytes or size < 0 or int(message.part_count) > max(size, 1) or busy:
                if client_id is not None:  # the server's own interface sees every start too: tell once
                    self.on_refuse(cid, f"upload {message.filename!r} refused: {size} bytes, more than the "
                                        f"{self.max_bytes} bytes an uploaded file may have" if not busy else
                                   "upload refused: too many unfinished uploads from this tab")
                return
            if client_id is not None:
                with lock:
                    transfers[message.transfer_uuid] = [0, size]
            for cb in start_cbs:
                cb(cid, message)

        def part(cid, message) -> None:
            if client_id is None:  # the server's GUI owns no upload button: viser ignores these
                for cb in part_cbs:
                    cb(cid, message)
                return
            with lock:
                entry = transfers.get(message.transfer_uuid)
                if entry is None:
                    return  # refused or finished
                entry[0] += len(message.content)
                over = entry[0] > entry[1]
                if over:
                    transfers.pop(message.transfer_uuid, None)
            if over:
                states.pop(message.transfer_uuid, None)
                self.on_refuse(cid, "upload refused: the file sent more bytes than it declared")
                return
            for cb in part_cbs:
                cb(cid, message)
            if message.transfer_uuid not in states:  # complete (or dropped by viser)
                with lock:
                    transfers.pop(message.transfer_uuid, None)

        handlers[kinds[0]] = [start]
        handlers[kinds[1]] = [part]


class Tab:
    """One browser tab: session + scene + panel."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self.client = client
        self.session = Session.from_preset(DEFAULT_MODEL)
        self.lock = threading.RLock()
        self.closed = False
        self.mesh = None
        self.scale = 1.0
        self.k = 1.0
        self.arrow_gain = 1.0
        self.anim_thread: Optional[threading.Thread] = None
        self.sliders: list = []
        self.selected_contact: Optional[str] = None
        self.selected_joint: Optional[str] = None
        self.gizmo = None
        self.compare_t: Optional[np.ndarray] = None
        self.motion_buttons: list = []
        self.plots: list = []
        self.run = None  # the last TransientRun
        self._playing = False
        self._displaced = False  # the mechanism is drawn at a transient's sample, not at rest
        self._error_kind: Optional[str] = None  # what the message shown is about: "edit" or "callback"
        self._building_panel = False
        self.sweep_view: Optional[SweepView] = None
        self._build_panel()
        self.redraw(full=True, camera=True, rebuild_sliders=True)

    def close(self) -> None:
        """The tab is gone: stop its animation; the Explorer drops the Tab (and with it the session)."""
        self.closed = True

    # ------------------------------------------------------------- robustness
    def _guarded(self, fn):
        """``fn`` as a GUI callback that cannot take the tab (or the server) down: any error is shown
        in this tab's panel and logged; the session keeps its last valid state."""
        def callback(*args):
            if self.closed:
                return
            try:
                fn(*args)
                if self._error_kind == "callback":  # the last callback's problem is behind us
                    self.show_error(None)
            except InputError as exc:
                self.show_error(str(exc), edit=False)
            except Exception as exc:  # noqa: BLE001 - shown to the user, the tab keeps working
                LOG.exception("explorer callback failed")
                self.show_error(f"internal error ({type(exc).__name__}): {exc}", edit=False)
        return callback

    def show_error(self, text: Optional[str], edit: bool = True) -> None:
        """Show (or with None hide) a message at the top of the panel."""
        self._error_kind = None if not text else ("edit" if edit else "callback")
        if not text:
            self.error_md.visible = False
            return
        if edit:
            self.error_md.content = (f"**⚠ Invalid edit — nothing was changed.**\n\n{text}\n\n"
                                     "The picture shows the last valid system; use *Undo* to step back.")
        else:
            self.error_md.content = f"**⚠ {text}**"
        self.error_md.visible = True

    # ================================================================= panel
    def _build_panel(self) -> None:
        gui = self.client.gui
        gui.add_markdown("## Grasp Explorer\nForce decomposition in whole-limb manipulation: "
                         "**t = −G_K^R w + E y + P z**")
        self.preset = gui.add_dropdown("Preset", preset_ids(), initial_value=DEFAULT_MODEL)
        self.preset.on_update(self._guarded(lambda _: self._load_preset(self.preset.value)))
        self.error_md = gui.add_markdown("", visible=False)
        self.analysis_md = gui.add_markdown("")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Explore"):
            self.lesson_folder = gui.add_folder("Lesson", expand_by_default=True)
            with self.lesson_folder:
                self.lesson_md = gui.add_markdown("")
            self.y_folder = gui.add_folder("Active internal forces y")
            self.z_folder = gui.add_folder("Preload forces z", expand_by_default=False)
            with gui.add_folder("External wrench w", expand_by_default=False):
                self.force_in = gui.add_vector3("Force (fx, fy, fz)", (0.0, 0.0, 0.0), step=0.001)
                self.moment_in = gui.add_vector3("Moment (mx, my, mz)", (0.0, 0.0, 0.0), step=0.001)
                self.force_in.on_update(self._guarded(lambda _: self._wrench_changed()))
                self.moment_in.on_update(self._guarded(lambda _: self._wrench_changed()))
            with gui.add_folder("Arrows"):
                self.show = {}
                for key, label in FAMILIES:
                    self.show[key] = gui.add_checkbox(f"Show {label}", initial_value=key in ("t",))
                    self.show[key].on_update(self._guarded(lambda _: self._redraw_forces()))
                self.basis_pick = gui.add_dropdown("Basis vector", ["all"], initial_value="all")
                self.basis_pick.on_update(self._guarded(lambda _: self._redraw_forces()))
                self.gain = gui.add_slider("Arrow scale", min=0.1, max=5.0, step=0.1, initial_value=1.0)
                self.gain.on_update(self._guarded(lambda _: self._redraw_forces()))
                self.legend_md = gui.add_markdown("")
            self.table_md = gui.add_markdown("")
        with tabs.add_tab("Animate"):
            self.play = gui.add_button("Play Δq/Δu")
            self.play.on_click(self._guarded(lambda _: self._play()))
            self.magnify = gui.add_slider("Magnification", min=1.0, max=500.0, step=1.0, initial_value=5.0)
            self.motion_kind = gui.add_dropdown("Joint motion", ["set-point Δq", "actual Δq − C_q Jᵀ E y"],
                                                initial_value="set-point Δq")
            self.anim_md = gui.add_markdown("")
        with tabs.add_tab("Dynamics"):
            self.dyn_md = gui.add_markdown("")
            self.motion_folder = gui.add_folder("Rigid-body motions Γ = ker[J −Gᵀ]")
            with gui.add_folder("Transient: step response of the closed loop"):
                self.step_kind = gui.add_dropdown(
                    "Step", ["joint set-points Δq(y)", "wrench Δw", "both"], initial_value="joint set-points Δq(y)")
                self.step_force = gui.add_vector3("Δw force", (0.0, 0.0, 0.0), step=0.001)
                self.step_moment = gui.add_vector3("Δw moment", (0.0, 0.0, 0.0), step=0.001)
                self.horizon = gui.add_number("Horizon (s)", 10.0, min=1e-3, max=1e4, step=0.01)
                self.samples = gui.add_slider("Samples", min=20, max=2000, step=10, initial_value=300)
                self.play_tr = gui.add_button("Play transient")
                self.play_tr.on_click(self._guarded(lambda _: self._play_transient()))
                self.time_slider = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.001, initial_value=0.0,
                                                  disabled=True)
                self.time_slider.on_update(self._guarded(lambda _: self._time_changed()))
                self.tr_md = gui.add_markdown("")
            self.plot_folder = gui.add_folder("Plots")
        with tabs.add_tab("Optimise"):
            self.opt_objective = gui.add_dropdown("Objective", ["torque", "min_squeeze", "max_margin"],
                                                  initial_value="torque")
            self.opt_cone = gui.add_dropdown("Friction cone", ["pyramid", "exact"], initial_value="pyramid")
            self.opt_facets = gui.add_slider("Pyramid facets", min=3, max=64, step=1, initial_value=8)
            self.opt_fmin = gui.add_number("Minimum normal force", 0.0, min=0.0, step=0.01)
            self.opt_compare = gui.add_checkbox("Compare with the optimum over ker G (A)", initial_value=False)
            self.opt_btn = gui.add_button("Optimise y")
            self.opt_btn.on_click(self._guarded(lambda _: self._optimise()))
            self.opt_md = gui.add_markdown("Sets the y sliders to the active internal force that keeps every "
                                           "contact compressive and inside its friction cone at least cost "
                                           "(§6). *torque*: V = τᵀτ; *min_squeeze*: least normal forces; "
                                           "*max_margin*: the largest common margin.")
        with tabs.add_tab("Build"):
            self.undo_btn = gui.add_button("Undo last edit")
            self.undo_btn.on_click(self._guarded(lambda _: self._do(self.session.undo)))
            with gui.add_folder("Contacts"):
                self.click_add = gui.add_checkbox("Add contact on click", initial_value=False)
                self.new_model = gui.add_dropdown("New contact model",
                                                  ["hard_finger", "soft_finger", "frictionless", "complete"],
                                                  initial_value="hard_finger")
                self.new_link = gui.add_dropdown("New contact link", ["ground"], initial_value="ground")
                self.contact_pick = gui.add_dropdown("Selected contact", ["(none)"], initial_value="(none)")
                self.contact_pick.on_update(self._guarded(lambda _: self._select_contact()))
                self.contact_model = gui.add_dropdown("Contact model",
                                                      ["hard_finger", "soft_finger", "frictionless", "complete"])
                self.contact_model.on_update(self._guarded(lambda _: self._contact_field("model", self.contact_model.value)))
                self.contact_link = gui.add_dropdown("Contact link", ["ground"])
                self.contact_link.on_update(self._guarded(lambda _: self._contact_field("link", self.contact_link.value)))
                self.contact_pos = gui.add_vector3("Contact position", (0.0, 0.0, 0.0), step=0.001)
                self.contact_pos.on_update(self._guarded(lambda _: self._contact_field("position", list(self.contact_pos.value))))
                self.contact_normal = gui.add_vector3("Contact normal", (0.0, 0.0, 1.0), step=0.0001)
                self.contact_normal.on_update(self._guarded(lambda _: self._contact_field("normal", list(self.contact_normal.value))))
                self.del_contact = gui.add_button("Delete contact")
                self.del_contact.on_click(self._guarded(lambda _: self._selected_contact_do(self.session.delete_contact)))
            with gui.add_folder("Joints", expand_by_default=False):
                self.joint_pick = gui.add_dropdown("Selected joint", ["(none)"], initial_value="(none)")
                self.joint_pick.on_update(self._guarded(lambda _: self._select_joint()))
                self.joint_parent = gui.add_dropdown("Joint parent", ["ground"])
                self.joint_parent.on_update(self._guarded(lambda _: self._joint_field("parent", self.joint_parent.value)))
                self.joint_origin = gui.add_vector3("Joint origin", (0.0, 0.0, 0.0), step=0.001)
                self.joint_origin.on_update(self._guarded(lambda _: self._joint_field("origin", list(self.joint_origin.value))))
                self.joint_axis = gui.add_vector3("Joint axis", (1.0, 0.0, 0.0), step=0.0001)
                self.joint_axis.on_update(self._guarded(lambda _: self._joint_field("axis", list(self.joint_axis.value))))
                self.del_joint = gui.add_button("Delete joint")
                self.del_joint.on_click(self._guarded(lambda _: self._selected_joint_do(self.session.delete_joint)))
                self.add_joint_btn = gui.add_button("Add joint (child of the joint parent)")
                self.add_joint_btn.on_click(self._guarded(lambda _: self._add_joint()))
            with gui.add_folder("Links", expand_by_default=False):
                self.link_name = gui.add_text("New fixed link", "palm2")
                self.add_link_btn = gui.add_button("Add fixed link")
                self.add_link_btn.on_click(self._guarded(lambda _: self._do(lambda: self.session.add_link(self.link_name.value))))
                self.link_pick = gui.add_dropdown("Fixed link to delete", ["(none)"], initial_value="(none)")
                self.del_link = gui.add_button("Delete link")
                self.del_link.on_click(self._guarded(lambda _: self._do(lambda: self.session.delete_link(self.link_pick.value))))
            with gui.add_folder("Files", expand_by_default=False):
                self.upload = gui.add_upload_button("Upload model JSON", mime_type="application/json")
                self.upload.on_upload(self._guarded(lambda _: self._upload()))
                self.download = gui.add_button("Download model JSON")
                self.download.on_click(self._guarded(lambda _: self._download()))
        with tabs.add_tab("Sweep"):
            self.sweep_view = SweepView(self)

    # ------------------------------------------------------------- handlers
    def _do(self, action, camera: bool = False) -> None:
        """Run an edit; redraw on success, show the engine's message otherwise.

        Nothing a user does may take the tab down: an unexpected error is shown in
        the panel and the last valid state stays.
        """
        with self.lock:
            try:
                result = action()
                if result is False and self.session.error:
                    self._show_error(self.session.error)
                    return
                self._show_error(None)
                self.compare_t = None
                self.redraw(full=True, camera=camera, rebuild_sliders=True)
            except Exception as exc:  # noqa: BLE001 - shown to the user, the tab keeps working
                self._show_error(f"internal error ({type(exc).__name__}): {exc}")

    def _show_error(self, text: Optional[str]) -> None:
        self.show_error(text, edit=True)

    def _wrench_changed(self) -> None:
        if self._building_panel:
            return
        with self.lock:
            self.session.set_wrench(number(self.force_in.value, "Force"), number(self.moment_in.value, "Moment"))
            self._redraw_forces()

    def _slider_changed(self, kind: str, k: int, value) -> None:
        value = float(number(value, f"{kind}{k + 1}"))
        with self.lock:
            vec = self.session.y if kind == "y" else self.session.z
            if k < vec.size:
                vec[k] = value
            self._redraw_forces()

    def _load_preset(self, pid: str) -> None:
        if self._building_panel:  # the panel showing the session's preset (after an undo, a sweep's base)
            return
        if pid not in preset_ids():
            raise InputError(f"Preset: no preset named {pid!r}")
        self._load_new_model(lambda: self.session.load_preset(pid))

    def _upload(self) -> None:
        f = self.upload.value
        try:
            model = json.loads(f.content.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            self._show_error(f"{f.name}: not a JSON file ({exc})")
            return
        if not isinstance(model, dict):
            self._show_error(f"{f.name}: a model must be a JSON object")
            return
        self._load_new_model(lambda: self.session.load_model_dict(model))

    def _load_new_model(self, action) -> None:
        """A preset or an uploaded model: loaded like an edit; if it loads, the sweep (Sweep tab),
        whose points belong to the sweep's model, is unloaded."""
        with self.lock:
            before = self.session.model
            self._do(action, camera=True)
            if self.session.model is not before:
                self.sweep_view.clear()

    def _download(self) -> None:
        name = (self.session.preset or self.session.model.get("name") or "model").replace(" ", "_")
        self.client.send_file_download(f"{name}.json", json.dumps(self.session.model, indent=2).encode(),
                                       save_immediately=True)

    def _scene_click(self, event) -> None:
        if not self.click_add.value or self.mesh is None:
            return
        hit = pick_surface(self.mesh, np.asarray(event.ray_origin) / self.k, event.ray_direction)
        if hit is None:
            return
        point, normal = hit
        self._do(lambda: self.session.add_contact(point, normal, self.new_link.value, self.new_model.value))

    def _select_contact(self) -> None:
        name = self.contact_pick.value
        self.selected_contact = None if name == "(none)" else name
        self._sync_contact_fields()
        self._draw_gizmo()

    def _sync_contact_fields(self) -> None:
        c = self._item("contacts", self.selected_contact)
        if c is None:
            return
        self._building_panel = True
        try:
            self.contact_model.value = c["model"]
            self.contact_link.value = c["link"]
            self.contact_pos.value = tuple(c["position"])
            self.contact_normal.value = tuple(c["normal"])
        finally:
            self._building_panel = False

    def _item(self, kind: str, name: Optional[str]) -> Optional[dict]:
        """The contact or joint (``kind`` "contacts" or "joints") of that name in the model, or None."""
        return next((c for c in self.session.model.get(kind, []) if c["name"] == name), None)

    def _field(self, kind: str, key: str, value) -> None:
        """A panel field of the selected contact or joint changed: one undoable edit if the value did."""
        selected = self.selected_contact if kind == "contacts" else self.selected_joint
        if self._building_panel or selected is None:
            return
        current = self._item(kind, selected)
        if current is None or current.get(key) == value:
            return
        update = self.session.update_contact if kind == "contacts" else self.session.update_joint
        self._do(lambda: update(selected, **{key: value}))

    def _contact_field(self, key: str, value) -> None:
        self._field("contacts", key, value)

    def _selected_contact_do(self, action) -> None:
        if self.selected_contact is not None:
            name, self.selected_contact = self.selected_contact, None
            self._do(lambda: action(name))

    def _select_joint(self) -> None:
        name = self.joint_pick.value
        self.selected_joint = None if name == "(none)" else name
        j = self._item("joints", self.selected_joint)
        if j is not None:
            self._building_panel = True
            try:
                self.joint_parent.value = j["parent"]
                self.joint_origin.value = tuple(j.get("origin", [0, 0, 0]))
                self.joint_axis.value = tuple(j["axis"])
            finally:
                self._building_panel = False
        self._draw_gizmo()

    def _joint_field(self, key: str, value) -> None:
        self._field("joints", key, value)

    def _selected_joint_do(self, action) -> None:
        if self.selected_joint is not None:
            name, self.selected_joint = self.selected_joint, None
            self._do(lambda: action(name))

    def _add_joint(self) -> None:
        parent = self.joint_parent.value
        existing = set(self.session.link_names())
        child = next(f"link{k}" for k in range(1, 10_000) if f"link{k}" not in existing)
        origin = self.mesh.bounds[0] - 0.2 * self.scale if self.mesh is not None else np.zeros(3)
        self._do(lambda: self.session.add_joint(parent, child, origin, (1.0, 0.0, 0.0)))

    def _draw_gizmo(self) -> None:
        scene = self.client.scene
        if self.gizmo is not None:
            self.gizmo.remove()
            self.gizmo = None
        target = None
        if self.selected_contact is not None:
            c = self._item("contacts", self.selected_contact)
            if c is not None:
                target = ("contact", c["name"], np.asarray(c["position"], float))
        elif self.selected_joint is not None:
            j = self._item("joints", self.selected_joint)
            if j is not None:
                target = ("joint", j["name"], np.asarray(j.get("origin", [0, 0, 0]), float))
        if target is None:
            return
        kind, name, pos = target
        # Contacts: drag to move (the normal stays). Joints: drag to move the origin, rotate
        # to turn the axis.
        self.gizmo = scene.add_transform_controls(f"/world/gizmo/{name}", scale=2 * self.scale,
                                                  position=tuple(self.k * pos),
                                                  disable_rotations=kind == "contact", depth_test=False)
        axis0 = None
        if kind == "joint":
            axis0 = np.asarray(next(j for j in self.session.model["joints"] if j["name"] == name)["axis"], float)

        @self.gizmo.on_update
        @self._guarded
        def _(event) -> None:
            if event.phase != "end":  # re-decompose when the user lets go, not on every pose
                return
            new = [float(v) / self.k for v in self.gizmo.position]
            if self.session.planar:  # a planar model's points stay in z = 0
                new[2] = 0.0
            if kind == "contact":
                self._do(lambda: self.session.update_contact(name, position=new))
            else:
                R = quaternion_matrix(self.gizmo.wxyz)
                axis = (R @ axis0).tolist()
                self._do(lambda: self.session.update_joint(name, origin=new, axis=axis))

    # ================================================================= scene
    def redraw(self, full: bool = False, camera: bool = False, rebuild_sliders: bool = False) -> None:
        with self.lock, self.client.atomic():
            if full:
                self._refresh_panel(rebuild_sliders)
                self._draw_static(camera)
                if self.sweep_view is not None:  # the scene was reset: the sweep's points again
                    self.sweep_view.draw_scene()
            self._redraw_forces()

    def _refresh_panel(self, rebuild_sliders: bool) -> None:
        s = self.session
        d = s.dims
        props = s.decomposition.properties
        units = s.system.units
        yes = ", ".join(k for k, v in props.items() if v) or "—"
        warnings = "\n".join(f"- {w}" for w in s.decomposition.warnings) or "none"
        self.analysis_md.content = (
            f"**{s.system.name}**  \n"
            f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}  \n"
            f"properties: {yes}  \nunits: {units['length']}, {units['force']}  \n"
            f"<details><summary>warnings</summary>\n\n{warnings}\n\n</details>")
        self.lesson_md.content = s.model.get("lesson") or "(this model has no lesson)"
        self.legend_md.content = (
            "Arrows end at the contact they act on (forces on the object).  \n"
            "<span style='color:#dc2828'>■</span> total t = t_p + E y + P z · "
            "<span style='color:#285adc'>■</span> load share t_p · "
            "<span style='color:#14a03c'>■</span> E basis · <span style='color:#c87800'>■</span> P basis · "
            "<span style='color:#9628be'>■</span> contact torques (thin) · "
            "<span style='color:#00bed2'>■</span> optimum over ker G (Optimise tab) · cones: "
            "<span style='color:#28be46'>■</span> inside, <span style='color:#e13232'>■</span> outside / pulling")
        self._building_panel = True
        try:
            if s.preset is not None and self.preset.value != s.preset:
                self.preset.value = s.preset
            links = s.link_names()
            self.new_link.options = links
            self.contact_link.options = links
            self.joint_parent.options = links
            contacts = ["(none)"] + s.contact_names()
            self.contact_pick.options = contacts
            if self.selected_contact not in contacts:
                self.selected_contact = None
                self.contact_pick.value = "(none)"
            joints = ["(none)"] + s.joint_names()
            self.joint_pick.options = joints
            if self.selected_joint not in joints:
                self.selected_joint = None
                self.joint_pick.value = "(none)"
            self.link_pick.options = ["(none)"] + [l["name"] for l in s.model.get("links", [])]
            basis = ["all"] + [f"E{k + 1}" for k in range(d["e"])] + [f"P{k + 1}" for k in range(d["p"])]
            self.basis_pick.options = basis
            if self.basis_pick.value not in basis:
                self.basis_pick.value = "all"
            w = s.spatial(s.system.wrench if s.wrench is None else s.wrench)
            self.force_in.value = tuple(float(v) for v in w[:3])
            self.moment_in.value = tuple(float(v) for v in w[3:6])
        finally:
            self._building_panel = False
        self._sync_contact_fields()
        if rebuild_sliders:
            self._rebuild_sliders()
            self._refresh_dynamics()

    def _rebuild_sliders(self) -> None:
        for handle in self.sliders:
            handle.remove()
        self.sliders = []
        s = self.session
        dec = s.decomposition
        span = max(5.0 * float(np.abs(dec.t_p).max(initial=0.0)), 1.0,
                   1.2 * float(np.abs(s.y).max(initial=0.0)), 1.2 * float(np.abs(s.z).max(initial=0.0)))
        for kind, folder, vec, labels in (("y", self.y_folder, s.y, dec.basis_labels("E")),
                                          ("z", self.z_folder, s.z, dec.basis_labels("P"))):
            with folder:
                if vec.size == 0:
                    self.sliders.append(self.client.gui.add_markdown(
                        "none: " + ("the joints cannot change any internal force" if kind == "y"
                                    else "every internal force is active")))
                for k in range(vec.size):
                    sl = self.client.gui.add_slider(f"{kind}{k + 1} ({labels[k]})", min=-span, max=span,
                                                    step=span / 500, initial_value=float(vec[k]))
                    sl.on_update(self._guarded(lambda ev, kind=kind, k=k: self._slider_changed(kind, k, ev.target.value)))
                    self.sliders.append(sl)

    def _draw_static(self, camera: bool) -> None:
        s, scene = self.session, self.client.scene
        geo = s.system.geometry
        scene.reset()
        self.gizmo = None
        self.mesh = shape_mesh(s.model.get("object"), geo.contact_positions)
        pts = np.vstack([self.mesh.vertices, geo.contact_positions, geo.joint_origins.reshape(-1, 3)])
        lo, hi = pts.min(0), pts.max(0)
        extent = float(np.linalg.norm(hi - lo)) or 1.0
        # The scene is drawn in display units, k per model length unit, so that it is about
        # 2 units across whatever the model's length unit; glyphs are a tenth of that.
        self.k = 2.0 / extent
        self.scale = 0.2
        k = self.k
        obj = scene.add_mesh_simple("/world/object", (k * self.mesh.vertices).astype(np.float32),
                                    self.mesh.faces.astype(np.uint32), color=COLORS["object"], opacity=0.55)
        obj.on_click(self._guarded(self._scene_click))
        self.obj_handle = obj
        r = 0.12 * self.scale
        self.contact_handles = {}
        for i, c in enumerate(s.model["contacts"]):
            fixed = not geo.contact_joints[i]
            h = scene.add_icosphere(f"/world/contacts/{c['name']}", radius=r, color=COLORS["fixed" if fixed else "link"],
                                    position=tuple(k * geo.contact_positions[i]))
            self.contact_handles[c["name"]] = h
            scene.add_label(f"/world/contacts/{c['name']}/label", c["name"], position=(0.0, 0.0, 1.6 * r))
        normals = np.stack([k * geo.contact_positions, k * geo.contact_positions + 0.6 * self.scale * geo.contact_normals], 1)
        scene.add_arrows("/world/normals", normals.astype(np.float32), COLORS["normal"], shaft_radius=0.012 * self.scale,
                         head_radius=0.03 * self.scale, head_length=0.08 * self.scale)
        self._draw_mechanism(np.zeros(len(s.model.get("joints", []))), np.zeros(6))
        if camera:
            center = 0.5 * (lo + hi) * self.k
            # Look along the direction in which the system is thinnest (face-on for the planar
            # §7 systems), tilted a little so depth still shows.
            spread = pts - pts.mean(0)
            thin = np.linalg.svd(spread, full_matrices=False)[2][-1]
            if thin @ np.array([1.0, -0.7, 0.5]) < 0:
                thin = -thin
            up = np.array([0.0, 0.0, 1.0])
            view = thin + 0.35 * np.cross(up, thin) + 0.3 * up
            if s.planar:  # from above the x-y plane, y up on the screen, tilted a little
                up, view = np.array([0.0, 1.0, 0.0]), np.array([0.0, -0.3, 1.0])
            view /= np.linalg.norm(view)
            # Position first: viser keeps the view direction when the position changes.
            self.client.camera.position = tuple(center + 2.4 * view)
            self.client.camera.look_at = tuple(center)
            self.client.camera.up_direction = tuple(up)

    def _draw_mechanism(self, dq: np.ndarray, du: np.ndarray) -> dict[str, np.ndarray]:
        """Links, joints and fixed links after the joint motion ``dq`` (and the object after ``du``).

        Returns where each contact (on its link) is drawn, in display units.
        """
        s, scene = self.session, self.client.scene
        du = s.spatial(du)
        geo = s.system.geometry
        frames = link_frames(s.model, dq)
        joints = s.model.get("joints", [])

        k = self.k

        def moved(link: str, x: np.ndarray) -> np.ndarray:
            """Where point ``x`` of ``link`` is after the motion, in display units."""
            R, p = frames.get(link, (np.eye(3), np.zeros(3)))
            return k * (R @ x + p)

        segs, colors, fixed_pts = [], [], {}
        for j, joint in enumerate(joints):
            o = moved(joint["parent"], geo.joint_origins[j])
            for i, link in enumerate(geo.contact_links):
                if link == joint["child"]:
                    segs.append([o, moved(link, geo.contact_positions[i])])
                    colors.append(COLORS["link"])
            for jj, other in enumerate(joints):
                if other["parent"] == joint["child"]:
                    segs.append([o, moved(joint["child"], geo.joint_origins[jj])])
                    colors.append(COLORS["link"])
        for i, link in enumerate(geo.contact_links):
            if link in geo.fixed_links:
                fixed_pts.setdefault(link, []).append(k * geo.contact_positions[i])
        for j, joint in enumerate(joints):
            if joint["parent"] in geo.fixed_links:
                fixed_pts.setdefault(joint["parent"], []).append(k * geo.joint_origins[j])
        if segs:
            scene.add_line_segments("/world/links", np.array(segs, dtype=np.float32),
                                    np.repeat(np.array(colors, dtype=np.uint8)[:, None, :], 2, axis=1),
                                    thickness=0.06 * self.scale)
        for link, pts in fixed_pts.items():
            pts = np.array(pts)
            centroid = pts.mean(0)
            scene.add_box(f"/world/fixed/{link}", color=COLORS["fixed"], dimensions=(0.5 * self.scale,) * 3,
                          position=tuple(centroid))
            scene.add_label(f"/world/fixed/{link}/label", f"{link} (fixed)", position=(0.0, 0.0, 0.5 * self.scale))
            scene.add_line_segments(f"/world/fixed_arms/{link}", np.array([[centroid, p] for p in pts], dtype=np.float32),
                                    COLORS["fixed"], thickness=0.1 * self.scale)
        if joints:
            starts = np.array([moved(jt["parent"], geo.joint_origins[j]) for j, jt in enumerate(joints)])
            axes = np.array([frames.get(jt["parent"], (np.eye(3), None))[0] @ geo.joint_axes[j]
                             for j, jt in enumerate(joints)])
            pts = np.stack([starts - 0.5 * self.scale * axes, starts + 0.5 * self.scale * axes], 1)
            scene.add_arrows("/world/joints", pts.astype(np.float32), COLORS["joint"], shaft_radius=0.03 * self.scale,
                             head_radius=0.07 * self.scale, head_length=0.12 * self.scale)
            for j, jt in enumerate(joints):
                scene.add_label(f"/world/joint_labels/{jt['name']}", jt["name"], position=tuple(starts[j]))
        where = {}
        for i, c in enumerate(s.model["contacts"]):
            where[c["name"]] = moved(geo.contact_links[i], geo.contact_positions[i])
            h = self.contact_handles.get(c["name"])
            if h is not None:
                h.position = tuple(where[c["name"]])
        R = rotation_vector(du[3:6])
        self.obj_handle.wxyz = wxyz(R)
        self.obj_handle.position = tuple(k * du[:3])
        return where

    def _redraw_forces(self, t: Optional[np.ndarray] = None, where: Optional[dict] = None,
                       peak: Optional[float] = None) -> None:
        """Arrows, cones and the table for the sliders' t, or for ``t`` (a transient's sample) with
        the contacts drawn at ``where`` and the arrows scaled to ``peak``."""
        if self._building_panel:
            return
        with self.lock:
            s, scene = self.session, self.client.scene
            dec = s.decomposition
            geo = s.system.geometry
            resp = s.response()
            if t is not None:
                resp = dataclasses.replace(resp, t=np.asarray(t, float))
            if where is None and self._displaced and not self._playing:  # back to rest after a transient
                self._displaced = False
                self._draw_mechanism(np.zeros(s.dims["q"]), np.zeros(s.system.G.shape[0]))
            families = {"t": [resp.t], "t_p": [-dec.GKR @ (s.system.wrench if s.wrench is None else s.wrench)]}
            pick = self.basis_pick.value
            families["E"] = [dec.E[:, k] for k in range(dec.E.shape[1]) if pick in ("all", f"E{k + 1}")]
            families["P"] = [dec.P[:, k] for k in range(dec.P.shape[1]) if pick in ("all", f"P{k + 1}")]
            if peak is None:
                peak = max(float(np.abs(resp.t).max(initial=0.0)),
                           float(np.abs(families["t_p"][0]).max(initial=0.0)), 1e-12)

            def at(i: int, name: str) -> np.ndarray:
                return where[name] if where is not None and name in where else self.k * geo.contact_positions[i]
            arrow_gain = number(self.gain.value, "Arrow scale", 0.1, 5.0)
            unit = 2.0 * self.scale / peak * arrow_gain
            for key, _label in FAMILIES:
                force_pts, torque_pts = [], []
                if self.show[key].value:
                    for vec in families[key]:
                        gain = unit if key in ("t", "t_p") else 2.0 * self.scale * arrow_gain
                        for i, c in enumerate(s.model["contacts"]):
                            f, m = _wrench(s, vec, c["name"], geo.contact_normals[i])
                            p = at(i, c["name"])
                            if np.linalg.norm(f) > 1e-12 * peak:
                                force_pts.append([p - gain * f, p])
                            if np.linalg.norm(m) > 1e-12 * peak:
                                torque_pts.append([p, p + gain * m * self.k])
                self._arrows(f"/forces/{key}", force_pts, COLORS[key], 0.035)
                self._arrows(f"/torques/{key}", torque_pts, COLORS["torque"], 0.015)
            compare_pts = []
            if self.compare_t is not None and self.compare_t.shape == resp.t.shape:
                for i, c in enumerate(s.model["contacts"]):
                    f, _m = _wrench(s, self.compare_t, c["name"], geo.contact_normals[i])
                    p = self.k * geo.contact_positions[i]
                    if np.linalg.norm(f) > 1e-12 * peak:
                        compare_pts.append([p - unit * f, p])
            self._arrows("/world/forces/A_optimum", compare_pts, COLORS["A"], 0.025)
            rows = s.contact_rows(resp.t)
            for i, c in enumerate(s.model["contacts"]):
                mu = c.get("friction")
                if c["model"] == "frictionless" or mu is None:
                    continue
                verts, faces = friction_cone(at(i, c["name"]), geo.contact_normals[i], float(mu), 0.9 * self.scale)
                scene.add_mesh_simple(f"/world/cones/{c['name']}", verts, faces,
                                      color=COLORS["inside" if rows[i].inside else "outside"], opacity=0.35)
            self._table(rows, resp)

    def _arrows(self, name: str, pts: list, color, shaft: float) -> None:
        scene = self.client.scene
        if not pts:
            scene.add_arrows(name, np.zeros((0, 2, 3), np.float32), color, visible=False)
            return
        scene.add_arrows(name, np.array(pts, dtype=np.float32), color, shaft_radius=shaft * self.scale,
                         head_radius=2.5 * shaft * self.scale, head_length=5 * shaft * self.scale)

    def _table(self, rows, resp) -> None:
        f, length = self.session.system.units["force"], self.session.system.units["length"]
        lines = [f"**Contact forces** ({f}; torsion about the normal {f}·{length}; margin: angle to the cone, "
                 "rad)", "",
                 "| contact | model | normal | tangential | torsion | margin | ok |", "|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r.name} | {r.model} | {r.normal_force:.4g} | {r.tangential_force:.4g} | "
                         f"{r.torque:.3g} | {r.margin:.3g} | {'✓' if r.inside else '✗'} |")
        self.table_md.content = "\n".join(lines)
        dq = ", ".join(f"{v:.3g}" for v in resp.dq)
        du = ", ".join(f"{v:.3g}" for v in resp.du)
        self.anim_md.content = f"Δq (set-point) = ({dq})  \nΔu = ({du})"

    # ============================================================== dynamics
    def _refresh_dynamics(self) -> None:
        """The Dynamics tab for a new system: classification, stability, motion buttons; no transient."""
        from grasp_explorer.engine import ModelError, PhysicsError

        for handle in self.motion_buttons + self.plots:
            handle.remove()
        self.motion_buttons, self.plots, self.run = [], [], None
        self.time_slider.disabled = True
        self.tr_md.content = "Press *Play transient* for the response to a step (set y on the Explore tab first)."
        s = self.session
        try:
            dyn = s.dynamics()
        except (ModelError, PhysicsError) as exc:
            msg = error_text(exc)
            self.dyn_md.content = f"**The dynamics cannot be built:** {msg}"
            return
        self.dyn_md.content = dynamics_markdown(s, dyn)
        self.horizon.value = float(f"{dyn.horizon:.3g}")
        planar = s.planar
        with self.motion_folder:
            motions = dyn.basis_motions()
            if not motions:
                self.motion_buttons.append(self.client.gui.add_markdown(
                    "Γ = 0: nothing can move without deforming a contact."))
            for m in motions:
                what = ("links move, the contacts and the object stay" if m.kind == "redundant"
                        else "links and object move together, no contact deforms")
                b = self.client.gui.add_button(f"Animate {m.label} ({m.kind})")
                b.on_click(self._guarded(lambda _, m=m: self._play_motion(m)))
                self.motion_buttons.append(b)
                self.motion_buttons.append(self.client.gui.add_markdown(
                    f"{m.label}: {what}. Δq = ({_fmt(m.dq)}), Δu = ({_fmt(m.du)})"
                    + (" — (Δx, Δy, Δθ)" if planar else "")))

    def _play_motion(self, motion) -> None:
        """Animate one rigid-body (or redundant) motion basis vector, swinging back and forth twice."""
        if self.anim_thread is not None and self.anim_thread.is_alive():
            return
        amp = self._amplitude(motion.dq[None, :], motion.du[None, :])

        def frame(phase: float) -> None:
            a = amp * np.sin(4 * np.pi * phase)
            where = self._draw_mechanism(a * motion.dq, a * motion.du)
            self._redraw_forces(where=where)
        self._start_animation(2 * FRAMES * FRAME_DT, frame)

    def _start_animation(self, duration: float, frame, done=None) -> None:
        """Run ``frame(phase)``, phase from 0 to 1 over ``duration`` seconds of wall time, in a thread.

        Frames follow the clock (a late frame is skipped, the last one is always drawn); each takes
        a token of the server-wide FRAME_BUDGET (frames per second in all) and one of the
        FRAME_SLOTS (frames drawn at once), so many animating tabs lower each other's frame rate
        instead of stalling the server; the animation stops when the tab closes.
        """
        def run() -> None:
            start = time.monotonic()
            try:
                while not self.closed:
                    phase = min((time.monotonic() - start) / duration, 1.0)
                    last = phase >= 1.0
                    if (last or FRAME_BUDGET.take()) and FRAME_SLOTS.acquire(timeout=None if last else FRAME_DT):
                        try:
                            with self.lock, self.client.atomic():
                                if not self.closed:
                                    frame(phase)
                        finally:
                            FRAME_SLOTS.release()
                    if last:
                        return
                    time.sleep(FRAME_DT)
            except Exception as exc:  # noqa: BLE001 - a client gone mid-frame, or a bug: the tab says so
                if not self.closed:
                    LOG.exception("explorer animation failed")
                    self.show_error(f"the animation stopped ({type(exc).__name__}: {exc})", edit=False)
            finally:
                if done is not None:
                    done()
        self.anim_thread = threading.Thread(target=run, daemon=True, name=f"animation-{self.client.client_id}")
        self.anim_thread.start()

    def _amplitude(self, dq: np.ndarray, du: np.ndarray) -> float:
        """Magnification that shows the largest displacement in ``dq``/``du`` (rows: samples) as about
        a tenth of the scene (translations) or 0.35 rad (rotations)."""
        s = self.session
        joints = s.model.get("joints", [])
        spatial = np.array([s.spatial(row) for row in du]) if du.size else np.zeros((0, 6))
        lin = [np.abs(spatial[:, :3]).max(initial=0.0)] if spatial.size else []
        ang = [np.abs(spatial[:, 3:]).max(initial=0.0)] if spatial.size else []
        for j, jt in enumerate(joints):
            (ang if jt["type"] == "revolute" else lin).append(np.abs(dq[:, j]).max(initial=0.0))
        extent = 2.0 / self.k
        gains = [0.1 * extent / v for v in lin if v > 0] + [0.35 / v for v in ang if v > 0]
        return min(gains) if gains else 1.0

    def _play_transient(self) -> None:
        from grasp_explorer.engine import ModelError, PhysicsError

        if self.anim_thread is not None and self.anim_thread.is_alive():
            return
        with self.lock:
            s = self.session
            kind = self.step_kind.value
            dw = s.wrench_coordinates(number(self.step_force.value, "Δw force"),
                                      number(self.step_moment.value, "Δw moment"))
            horizon = number(self.horizon.value, "Horizon (s)", 1e-3, 1e4)
            samples = int(number(self.samples.value, "Samples", 20, 2000))
            try:
                run = s.transient(horizon=horizon, samples=samples,
                                  set_points=kind != "wrench Δw", wrench_step=dw if kind != "joint set-points Δq(y)" else None)
            except (ModelError, PhysicsError) as exc:
                msg = error_text(exc)
                self.tr_md.content = f"**No transient:** {msg}"
                return
            self.run = run
            tr = run.transient
            still = not np.any(run.dq_ref) and not np.any(run.wrench_step)
            self._gain = self._amplitude(tr.dq, tr.du) if not still else 1.0
            self._peak = max(float(np.abs(tr.t).max(initial=0.0)), 1e-12)
            err = float(np.abs(tr.final["t"] - run.quasi_static_t).max(initial=0.0))
            end = float(np.abs(tr.t[-1] - run.quasi_static_t).max(initial=0.0))
            lines = []
            if still:
                lines.append("**The step is zero**: move a y slider (Explore tab) or set Δw, then play again.")
            lines += [f"Δq set-point step = ({_fmt(run.dq_ref)}); Δw = ({_fmt(run.wrench_step)})",
                      f"{tr.time.size} samples over {tr.time[-1]:.4g} s (exact discretisation, e^(A h)); "
                      f"displacements drawn ×{self._gain:.3g}",
                      f"steady state = quasi-static t of eq. (31): max difference {err:.2g}; "
                      f"at the last sample {end:.2g} {s.system.units['force']}"]
            self.tr_md.content = "  \n".join(lines)
            self._build_plots(run)
            self._playing = True
            self.time_slider.max = float(tr.time[-1])
            self.time_slider.step = float(tr.time[-1]) / 1000
            self.time_slider.disabled = False
        tr = run.transient

        def frame(phase: float) -> None:
            if self.run is not run:
                return
            k = int(round(phase * (tr.time.size - 1)))
            self.time_slider.value = float(tr.time[k])
            self._show_sample(run, k)

        def done() -> None:
            self._playing = False
        self._start_animation(TRANSIENT_FRAMES * FRAME_DT, frame, done)

    def _time_changed(self) -> None:
        if self._playing or self.run is None:
            return
        with self.lock:
            tr = self.run.transient
            at = number(self.time_slider.value, "Time (s)")
            k = int(np.clip(np.searchsorted(tr.time, at), 0, tr.time.size - 1))
            self._show_sample(self.run, k)

    def _show_sample(self, run, k: int) -> None:
        tr = run.transient
        self._displaced = True
        where = self._draw_mechanism(self._gain * tr.dq[k], self._gain * tr.du[k])
        self._redraw_forces(t=tr.t[k], where=where, peak=self._peak)

    def _build_plots(self, run) -> None:
        from viser import uplot

        for handle in self.plots:
            handle.remove()
        self.plots = []
        s, tr = self.session, run.transient
        f, length = s.system.units["force"], s.system.units["length"]
        time_series = uplot.Series(label="time (s)")
        names = s.contact_names()
        obj_labels = (["Δx", "Δy", "Δθz"] if s.planar else ["Δx", "Δy", "Δz", "Δφx", "Δφy", "Δφz"])
        charts = [(f"Contact normal forces ({f})", [run.normal_forces[:, i] for i in range(len(names))],
                   [f"{n} f_n" for n in names]),
                  (f"Object displacement Δu ({length}, rad)", [tr.du[:, i] for i in range(tr.du.shape[1])],
                   obj_labels)]
        if tr.dq.shape[1]:
            charts.append(("Joint displacement Δq", [tr.dq[:, i] for i in range(tr.dq.shape[1])],
                           s.joint_names()))
        with self.plot_folder:
            for title, columns, labels in charts:
                series = (time_series,) + tuple(
                    uplot.Series(label=lab, stroke=PALETTE[i % len(PALETTE)], width=2)
                    for i, lab in enumerate(labels))
                self.plots.append(self.client.gui.add_uplot(
                    (tr.time,) + tuple(np.asarray(c, float) for c in columns), series,
                    title=title, aspect=1.6, scales={"x": uplot.Scale(time=False)},
                    axes=(uplot.Axis(label="time (s)"), uplot.Axis())))

    # ============================================================ optimisation
    def _optimise(self) -> None:
        from grasp_explorer.engine import ModelError
        from grasp_explorer.engine.optimize import optimize

        with self.lock:
            s = self.session
            kwargs = dict(objective=self.opt_objective.value, cone=self.opt_cone.value,
                          facets=int(number(self.opt_facets.value, "Pyramid facets", 3, 64)),
                          f_min=number(self.opt_fmin.value, "Minimum normal force", 0.0),
                          z=s.z, wrench=s.wrench)
            try:
                res = optimize(s.system, s.decomposition, **kwargs)
                over_a = optimize(s.system, s.decomposition, space="A", **kwargs) if self.opt_compare.value else None
            except ModelError as exc:
                self._show_error("; ".join(e["msg"] for e in exc.errors))
                return
            self._show_error(None)
            s.y = np.array(res.y, dtype=float)
            self.compare_t = None if over_a is None else over_a.t
            q = res.quality
            bad = ", ".join(sorted({v["contact"] for v in res.violated})) or "none"
            lines = [f"**{'Feasible' if res.feasible else 'Infeasible'}** — {res.objective}, {res.cone} cone"
                     + (f" ({res.facets} facets)" if res.cone == "pyramid" else "") + f", solver {res.solver}",
                     f"cost = {res.cost:.4g}; least friction margin = {q['friction_margin']:.3g} rad"
                     if q.get("friction_margin") is not None else f"cost = {res.cost:.4g}",
                     f"y = ({', '.join(f'{v:.4g}' for v in res.y)})",
                     f"contacts that cannot be satisfied: {bad}",
                     f"quality: σ_min(G) = {q['sigma_min_G']:.3g}, isotropy = {q['isotropy_G']:.3g}, "
                     f"Ferrari–Canny ε = {q['ferrari_canny_epsilon']:.3g} ({q['ferrari_canny_note']})"]
            if over_a is not None:
                lines.append(f"over ker G: cost {over_a.cost:.4g}, "
                             + ("realisable by the joints" if over_a.realisable else
                                f"**not realisable** (needs preload of norm {np.linalg.norm(over_a.outside_E):.3g}) "
                                "— cyan arrows"))
            lines += [f"- {w}" for w in res.warnings]
            self.opt_md.content = "  \n".join(lines)
            self._rebuild_sliders()
            self._redraw_forces()

    # ============================================================= animation
    def _play(self) -> None:
        """Play Δq/Δu: out to the magnified displacement and back to rest."""
        if self.anim_thread is not None and self.anim_thread.is_alive():
            return
        with self.lock:
            resp = self.session.response()
            dq = resp.dq if self.motion_kind.value.startswith("set-point") or resp.dq_actual is None else resp.dq_actual
            du = resp.du
            gain = number(self.magnify.value, "Magnification", 1.0, 500.0)

        def frame(phase: float) -> None:
            a = gain * np.sin(np.pi * phase)
            self._draw_mechanism(a * dq, a * du)
        self._start_animation(FRAMES * FRAME_DT, frame)


class InputError(ValueError):
    """A value from the panel that the explorer does not accept (its message names the field)."""


def number(value, label: str, lo: float = -MAX_MAGNITUDE, hi: float = MAX_MAGNITUDE):
    """``value`` (a number or a tuple of numbers from the panel) checked finite and within [lo, hi].

    Viser casts what a client sends to the widget's type but checks no range, so
    every number is checked here; the error names the panel field.
    """
    values = value if isinstance(value, (tuple, list)) else (value,)
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{label}: not a number ({v!r})") from None
        if not math.isfinite(x) or not lo <= x <= hi:
            raise InputError(f"{label}: must be a finite number between {lo:g} and {hi:g}, got {v!r}")
        out.append(x)
    return tuple(out) if isinstance(value, (tuple, list)) else out[0]


def _fmt(v) -> str:
    return ", ".join(f"{x:.3g}" for x in np.asarray(v, float))


def _check(ok: bool) -> str:
    return "✓" if ok else "✗"


def dynamics_markdown(s: Session, dyn) -> str:
    """The Dynamics tab's summary: Γ split (eq. 4), Theorem 1's count and output matrix, stability."""
    rb, rp, st = dyn.motions, dyn.reproducible, dyn.stability
    d = s.system.G.shape[0]
    g, r, c = rb.Gamma.shape[1], rb.Gamma_r.shape[1], rb.Gamma_uc.shape[1]
    e, q = rp.F_hr.shape[1], s.dims["q"]
    # [Γ_qc; Γ_uc] is orthonormal: Γ_uc's rank is decided against that basis's norm.
    rank_uc = numerical_rank(rb.Gamma_uc, matrix_norm(np.vstack([rb.Gamma_qc, rb.Gamma_uc])))
    count = rp.checks["count"]
    closed = st.eigenvalues_closed
    slow = float(-closed.real.max()) if closed.size else float("nan")
    lemma = st.lemma_1
    dm = dyn.model
    lines = [
        f"**Rigid-body motions** Γ = ker[J −Gᵀ] (eq. 4): {g} — redundant Γ_r = ker J: {r}; coordinated "
        f"[Γ_qc; Γ_uc]: {c}, moving the object in {rank_uc} of its {d} freedoms.",
        f"**Theorem 1**: #Γ_uc + #E + #Γ_r = {c} + {e} + {r} = {c + e + r} {'=' if count['holds'] else '≠'} q = {q} "
        f"{_check(count['holds'])}; Z_C(0) of full row rank {_check(rp.checks['Z_C0_full_row_rank'])}. "
        f"C has {rp.C.shape[0]} rows: {c} object motions (Γ_uc⁺ Δu), {e} internal forces (E⁺ Δt), "
        f"{r} redundant motions (Γ_r⁺ Δq) — the outputs the joints can steer independently.",
        f"**Stability**: closed loop {'asymptotically stable ' + _check(True) if st.closed_loop_asymptotically_stable else 'NOT asymptotically stable ' + _check(False)}"
        f" (slowest mode Re λ = −{slow:.3g}/s; suggested horizon {dyn.horizon:.3g} s); open loop "
        f"{'marginal' if st.open_loop_marginal else 'unstable'}. Lemma 1: G of full row rank "
        f"{_check(lemma.G_full_row_rank)}, R_q ≻ 0 {_check(lemma.Rq_positive_definite)}, R_q̇ ≻ 0 "
        f"{_check(lemma.Rqd_positive_definite)}.",
        f"F_hr = range Z_t,τ(0) (eq. 2) is the quasi-static E: {_check(same_span(rp.F_hr, s.decomposition.E))}. "
        f"Model: M_h {_diag_text(dm.M[:q, :q])}, object mass {dm.M[q, q]:.3g}, contact damping B, servo R_q "
        f"{_diag_text(dm.Rq)}, R_q̇ {_diag_text(dm.Rqd)} (the model's *dynamics* field, or its defaults).",
    ]
    return "  \n".join(lines)


def _diag_text(m: np.ndarray) -> str:
    if m.size == 0:
        return "(none)"
    if np.allclose(m, np.diag(np.diag(m))):
        v = np.diag(m)
        return f"= {v[0]:.3g} I" if np.allclose(v, v[0]) else f"= diag({_fmt(v)})"
    return "(full matrix)"


def _wrench(session: Session, vec: np.ndarray, contact: str, normal: np.ndarray):
    """Force and torque of ``contact`` in the vector ``vec`` of contact-force components."""
    return contact_wrench(session.system.layout, vec, contact, normal)

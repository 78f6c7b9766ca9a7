"""The *Share* tab: take the picture away — *Save figure* (PNG, SVG or PDF, with its legend and values)
and *Export HTML* (one self-contained file with the scene and its animations, that plays offline).

*Save figure* keeps the browser's direction of view and frames the camera on what the scene draws
(:func:`grasp_explorer.frontend.figure.frame_camera` on the primitives of
:func:`grasp_explorer.frontend.scene.scene_picture`: the object, mechanism, cones and arrows).  A PNG is
the browser's render from that camera (Viser's ``get_render``, PNG, a transparent background, the floor
grid hidden meanwhile; it works at sizes larger than the browser's window, up to 4096 px a side),
composed with :func:`grasp_explorer.frontend.figure.compose`; the browser must answer within
:data:`RENDER_TIMEOUT_S`, else the panel says so.  An SVG or a PDF is drawn here, without the browser, by
:func:`grasp_explorer.frontend.figure_vector.vector_figure` (vector paths and real text).  Either has a
caption panel with the model's name, the preset, y, z and the wrench (with units), what is shown and the
legend of what the picture draws.  *Export HTML* exports the tab's state with
:func:`grasp_explorer.frontend.export.export_html`, the code the CLI and the REST API use, in a worker
process under the server's bounds (a heavy slot, the deadline; the tab's *Cancel* stops it).
"""

from __future__ import annotations

import copy
import threading
import time
from typing import Optional

import numpy as np

from grasp_explorer.engine import ModelError, PhysicsError
from grasp_explorer.engine.errors import error_text

from ..compute import ComputeRefused
from ..export import ExportBusy, ExportRequest, TransientSpec, caption, file_name
from ..figure import (BACKGROUNDS, DEFAULT_SIZE, MAX_SIDE, MIN_SIDE, TEXT_SIZES, check_size, compose, frame_camera,
                      project, scene_box)
from ..figure_vector import vector_figure
from ..inputs import InputError
from ..scene import CameraView, scene_picture
from ..state import link_basis
from ..text import MAX_MESSAGE, md_text
from .base import TabContext

#: Seconds the browser has to send its render of the figure.
RENDER_TIMEOUT_S = 20.0
#: The figure's formats: PNG (the browser's render), SVG and PDF (vector, drawn here), and their suffixes.
FORMATS = {"PNG": "png", "SVG": "svg", "PDF": "pdf"}


class SharePanel:
    """The Share tab of one tab (build it inside the tab's container)."""

    def __init__(self, ctx: TabContext) -> None:
        self.ctx = ctx
        self._busy = threading.Lock()  # one figure or export at a time per tab
        #: The scene's labels on the last figure saved: (text, box in the figure's pixels).
        self.last_labels: list[tuple[str, tuple[int, int, int, int]]] = []
        gui = ctx.client.gui
        with gui.add_folder("Save figure", expand_by_default=True):
            gui.add_markdown("The scene as the camera looks at it, framed on the object, mechanism and arrows, with "
                             "the legend of what is drawn, the model's name and preset, y, z and the wrench. PNG: "
                             "the render; SVG and PDF: vector (paths and text, editable). "
                             f"Up to {MAX_SIDE} px a side.")
            self.width = gui.add_number("Width (px)", DEFAULT_SIZE[0], min=MIN_SIDE, max=MAX_SIDE, step=1,
                                        hint=f"{MIN_SIDE} to {MAX_SIDE} pixels")
            self.height = gui.add_number("Height (px)", DEFAULT_SIZE[1], min=MIN_SIDE, max=MAX_SIDE, step=1,
                                         hint=f"{MIN_SIDE} to {MAX_SIDE} pixels")
            self.background = gui.add_dropdown("Background", list(BACKGROUNDS), initial_value="white",
                                               hint="white for print and slides, dark for a dark slide")
            self.text_size = gui.add_dropdown("Text size", list(TEXT_SIZES), initial_value="slide",
                                              hint="slide: read from the back of a room; paper: 8 pt when "
                                                   "printed a column (3.5 in) wide")
            self.format = gui.add_dropdown("Format", list(FORMATS), initial_value="PNG",
                                           hint="PNG: the scene as rendered; SVG, PDF: vector, for papers")
            self.figure_button = gui.add_button("Save figure", hint="Downloads the figure in the chosen format")
            self.figure_button.on_click(ctx.guarded(lambda _: self.save_figure()))
            self.figure_md = gui.add_markdown("")
        with gui.add_folder("Export HTML", expand_by_default=True):
            gui.add_markdown("One .html file with this scene, the Δq/Δu animation and (when played on the Dynamics "
                             "tab, or ticked) the transient. It plays offline in any browser, no server needed.")
            self.with_transient = gui.add_checkbox("Include the transient", initial_value=False,
                                                   hint="The Dynamics tab's step response (included anyway once played)")
            self.dark_page = gui.add_checkbox("Dark page", initial_value=False)
            self.export_button = gui.add_button("Export HTML", hint="Downloads the .html file")
            self.export_button.on_click(ctx.guarded(lambda _: self.export()))
            self.export_md = gui.add_markdown("")

    # --------------------------------------------------------------- figure
    def save_figure(self) -> None:
        """Frame the tab's view on what the scene draws, compose the figure at the chosen size and format
        and send it to the browser."""
        ctx = self.ctx
        try:
            width, height = check_size(self.width.value, self.height.value)
        except ValueError as exc:
            raise InputError(str(exc)) from None
        background, fmt, text = str(self.background.value), str(self.format.value), str(self.text_size.value)
        if text not in TEXT_SIZES:
            raise InputError(f"Text size: choose one of {', '.join(TEXT_SIZES)}")
        if background not in BACKGROUNDS:
            raise InputError(f"Background: choose one of {', '.join(BACKGROUNDS)}")
        if fmt not in FORMATS:
            raise InputError(f"Format: choose one of {', '.join(FORMATS)}")
        if not self._busy.acquire(blocking=False):
            self.figure_md.content = "A figure or an export is being made: wait for it."
            return
        try:
            cam = ctx.client.camera
            try:
                look_at, up = np.asarray(cam.look_at, float), np.asarray(cam.up_direction, float)
                eye, wxyz = np.asarray(cam.position, float), np.asarray(cam.wxyz, float)
            except AssertionError:  # viser: the browser has not reported its camera yet
                raise InputError("Save figure: the browser has not reported its view yet; try again") from None
            box = scene_box(width, height)
            with ctx.lock:
                s, scene = ctx.session, ctx.scene
                if s.decomposition is None:
                    raise InputError("Save figure: the model is not complete yet (Build tab): nothing to draw")
                view = ctx.view_state
                cap = caption(s, view.arrows, dict(view.labels), compare=view.compare_t is not None,
                              coordinates=view.coordinates)
                name = file_name(s)
                picture = scene_picture(scene)
            # The browser's direction of view, the camera moved and zoomed onto what is drawn.
            position, look, fov = frame_camera(picture.points(), eye, look_at, up, box)
            fname = f"{name}_{width}x{height}_{background}.{FORMATS[fmt]}"
            t0 = time.monotonic()
            if fmt == "PNG":
                data = self._png(picture, cap, (width, height), (background, text), (position, look, up, fov, wxyz))
                if data is None:
                    return
            else:
                fig = vector_figure(picture, cap, width, height, (position, look, up, fov), background, text)
                data = fig.svg() if fmt == "SVG" else fig.pdf()
            ctx.client.send_file_download(fname, data, save_immediately=True)
            self.figure_md.content = (f"Saved **{md_text(fname)}** ({width}×{height} px, {len(data) / 1024:.0f} KiB, "
                                      f"{time.monotonic() - t0:.1f} s).")
        finally:
            self._busy.release()

    def _png(self, picture, cap, size: tuple[int, int], style: tuple[str, str], camera: tuple) -> Optional[bytes]:
        """The PNG: the browser's render from ``camera`` (position, look-at, up, fov, wxyz) with the floor
        grid hidden, composed with the caption (its legend what the picture draws) and the labels, on the
        background and with the text size ``style``; None (the panel says why) when the browser sends no
        render."""
        ctx = self.ctx
        width, height = size
        background, text = style
        position, look, up, fov, wxyz = camera
        box = scene_box(width, height)
        where, ahead = project([p for _, _, p in picture.labels], position, look, up, fov, box)
        labels = [(label, float(x), float(y)) for (_, label, _), (x, y), ok in zip(picture.labels, where, ahead) if ok]
        self.figure_md.content = f"Rendering {width}×{height} …"
        grid = ctx.scene.nodes.get("/world/grid")
        hid = grid is not None and bool(grid.visible)
        try:
            if hid:
                grid.visible = False
            render = ctx.client.get_render(box[1], box[0], wxyz=wxyz, position=position, fov=fov,
                                           transport_format="png", timeout=RENDER_TIMEOUT_S)
        except TimeoutError:
            self.figure_md.content = (f"**No figure:** the browser did not send its render within "
                                      f"{RENDER_TIMEOUT_S:g} s. Try a smaller size, or again.")
            return None
        except RuntimeError as exc:  # the tab disconnected meanwhile
            self.figure_md.content = f"**No figure:** {md_text(exc, MAX_MESSAGE)}"
            return None
        finally:
            if hid:
                grid.visible = True
        figure = compose(render, width, height, cap.drawn_only(picture.drawn()), background, labels, text)
        self.last_labels = figure.labels
        return figure.png()

    # --------------------------------------------------------------- export
    def request(self) -> ExportRequest:
        """The tab's state as an export: model, y, z, wrench, arrows, labels, camera, magnification, the
        set-point ghost and the transient (the Dynamics tab's last run, or its settings when ticked)."""
        ctx = self.ctx
        with ctx.lock:
            s = ctx.session
            if s.decomposition is None:
                raise InputError("Export HTML: the model is not complete yet (Build tab): nothing to export")
            cam = ctx.client.camera
            try:
                view = CameraView(tuple(map(float, cam.position)), tuple(map(float, cam.look_at)),
                                  tuple(map(float, cam.up_direction)))
            except Exception:  # noqa: BLE001 - no camera report yet: the fitted view
                view = None
            animate = getattr(ctx, "animate", None)
            magnification, ghost = None, False
            if animate is not None:
                ghost = animate.set_point()
                if not animate.auto.value:
                    magnification = float(animate.gain(s.response()))
            dynamics = getattr(ctx, "dynamics", None)
            transient = None
            run = getattr(dynamics, "run", None)
            if run is not None:
                tr = run.transient
                transient = TransientSpec(set_points=bool(np.any(run.dq_ref)),
                                          wrench_step=tuple(float(v) for v in run.wrench_step) if np.any(run.wrench_step)
                                          else None, horizon=float(tr.time[-1]), samples=int(tr.time.size))
            elif self.with_transient.value:
                transient = TransientSpec()
            shown = ctx.view_state
            compare = shown.compare_t
            basis = link_basis(s, shown.coordinates)  # y and z as the sliders show them, as a link gives them
            return ExportRequest(model=copy.deepcopy(s.model), preset=s.preset, y=s.y_in(basis).tolist(),
                                 z=s.z_in(basis).tolist() if s.z.any() else None, basis=basis,
                                 wrench=None if s.wrench is None else list(map(float, s.wrench)),
                                 arrows=shown.arrows, labels=dict(shown.labels), camera=view,
                                 magnification=magnification, ghost=ghost, transient=transient,
                                 dark=bool(self.dark_page.value),
                                 compare_t=None if compare is None else list(map(float, compare)))

    def export(self) -> None:
        """Export the tab's state as one .html file and send it to the browser."""
        ctx = self.ctx
        if not self._busy.acquire(blocking=False):
            self.export_md.content = "A figure or an export is being made: wait for it."
            return
        try:
            req = self.request()
            self.export_md.content = "Exporting …"
            try:  # in a worker, under the server's bounds (the REST API's slots and deadline)
                result = ctx.export(req)
            except (ExportBusy, ModelError, PhysicsError) as exc:
                self.export_md.content = f"**Not exported:** {md_text(error_text(exc), MAX_MESSAGE)}"
                return
            except ComputeRefused as exc:
                self.export_md.content = f"**Not exported:** {md_text(exc, MAX_MESSAGE)}"
                return
            name = f"{file_name(ctx.session)}.html"
            ctx.client.send_file_download(name, result.html.encode("utf-8"), save_immediately=True)
            what = "the scene, the Δq/Δu animation" + (" and the transient" if req.transient else "")
            self.export_md.content = (f"Saved **{md_text(name)}** ({result.size / 1e6:.2f} MB: {what}, a "
                                      f"{result.duration:.1f} s loop; made in {result.seconds:.2f} s).")
        finally:
            self._busy.release()

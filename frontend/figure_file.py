"""A figure for a paper without a browser: :func:`figure_file` draws an :class:`~grasp_explorer.frontend.export.ExportRequest`'s
state (model, y, z, wrench, arrows, labels, view) as the explorer's Share tab does, as SVG or PDF
(:mod:`grasp_explorer.frontend.figure_vector`): the scene drawn on the exporter's private Viser server (no
one connects to it), its primitives read back (:func:`~grasp_explorer.frontend.scene.scene_picture`), the
camera looking as the request's view does and framed on the object, mechanism and arrows.  ``grasp-explorer
figure`` writes one.  A PNG needs a browser's render: the Share tab makes those.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from grasp_explorer.engine import Limits, ModelError

from .export import EXPORTER, ExportRequest, _labels, caption, session_for
from .figure import TEXT_SIZES, check_size, frame_camera, scene_box
from .figure_vector import vector_figure
from .scene import Scene, scene_picture
from .session import Session
from .view_state import ViewState

#: The formats drawn without a browser, and their media types.
FILE_FORMATS = {"svg": "image/svg+xml", "pdf": "application/pdf"}


def figure_file(req: ExportRequest, fmt: str = "svg", size: tuple[int, int] = (1000, 640), text: str = "paper",
                session: Optional[Session] = None, limits: Optional[Limits] = None) -> bytes:
    """The figure of ``req`` as ``fmt`` ("svg" or "pdf") bytes, ``size`` = (width, height) px, its text
    sized for ``text`` (slide or paper), on a dark background when ``req.dark``; ModelError naming the
    field for bad input."""
    if fmt not in FILE_FORMATS:
        raise ModelError.single(("format",), f"must be one of {', '.join(FILE_FORMATS)}, not {fmt!r}")
    if text not in TEXT_SIZES:
        raise ModelError.single(("text",), f"must be one of {', '.join(TEXT_SIZES)}, not {text!r}")
    try:
        width, height = check_size(*size)
    except ValueError as exc:
        raise ModelError.single(("size",), str(exc)) from None
    s = session if session is not None else session_for(req, limits)
    with EXPORTER.scene_client() as client:
        view_state = ViewState(arrows=req.arrows)
        scene = Scene(client, s, view_state, lambda fn: fn, lambda event: None)
        scene.draw_static(camera=True)
        for group, on in _labels(req, s).items():
            if view_state.labels.get(group) != on:
                scene.set_labels(group, on)
        view = req.camera if req.camera is not None else scene.named_view(req.view or "fit")
        compare = None if req.compare_t is None else np.asarray(req.compare_t, float)
        scene.draw_forces(s.force_frame(s.response().t, compare), req.arrows)
        picture = scene_picture(scene)
    up = np.asarray(view.up, float)
    position, look, fov = frame_camera(picture.points(), view.position, view.target, up, scene_box(width, height))
    cap = caption(s, req.arrows, _labels(req), compare=compare is not None)
    fig = vector_figure(picture, cap, width, height, (position, look, up, fov), "dark" if req.dark else "white", text)
    return fig.svg() if fmt == "svg" else fig.pdf()

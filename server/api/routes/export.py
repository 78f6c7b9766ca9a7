"""``POST /api/export/html``: a state of the explorer as one self-contained HTML file; ``POST
/api/export/figure``: the Share tab's vector figure of it (SVG or PDF).

The file is drawn with the explorer's scene, which the API does not import (it imports nothing of
the frontend): the composition root (:mod:`grasp_explorer.main`) gives the application an
:class:`HtmlExport` as ``app.state.html_export`` and includes :data:`router`; the route gets it as a
dependency (:func:`html_export`).  An application without one has no export route.
"""

from typing import Annotated, Any, Callable, Literal, Optional, Protocol

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field

from ...engine import Limits, ModelError
from ..errors import ERROR_RESPONSES
from ..responses import BOUNDED_RESPONSES
from ..schemas import Basis, PresetId, Vector

router = APIRouter(prefix="/api", tags=["export"])

#: What to ask for less of, when an export is past the deadline.
EXPORT_ASK = "fewer contacts and joints, fewer transient samples, or no transient"


class ExportHtmlOptions(BaseModel):
    """What ``POST /api/export/html`` draws and records besides the state."""

    model_config = ConfigDict(extra="forbid")
    #: Also record the closed loop's step response to the set-point step Δq(y) (the Dynamics tab's transient).
    transient: bool = False
    #: Its horizon in seconds (None: until the slowest mode has decayed by e^-8) and samples.
    horizon: Optional[float] = Field(default=None, ge=1e-3, le=1e4)
    samples: int = Field(default=300, ge=20, le=2000)
    #: The arrow families drawn: t, t_p, E, P.
    arrows: list[Literal["t", "t_p", "E", "P"]] = Field(default_factory=lambda: ["t"], max_length=4)
    #: The Δq/Δu magnification (None: automatic, as the Animate tab).
    magnification: Optional[float] = Field(default=None, ge=0, le=1e12)
    #: The label groups shown (the others hidden); None: the explorer's defaults (all but moving links
    #: and force magnitudes).
    labels: Optional[list[Literal["contacts", "joints", "fixed", "links", "forces", "magnitudes"]]] = Field(
        default=None, max_length=6)
    #: The camera: one of the View panel's views (None: the fitted view, as the explorer opens a model).
    view: Optional[Literal["fit", "front", "side", "top", "model"]] = None
    #: Viser's dark page.
    dark: bool = False


class ExportHtmlRequest(BaseModel):
    """A state of the explorer to export: exactly one of ``model`` (a model object) or ``preset``, the
    active internal forces y, the preloads z (in ``basis``: the engine's E and P, or the model's printed
    ``paper_basis``) and the wrench (default: zeros, zeros, the model's load)."""

    # The schema says "exactly one of" as api.schemas.exactly_one_of(model="object", preset="string") does.
    model_config = ConfigDict(extra="forbid", json_schema_extra={"oneOf": [
        {"required": ["model"], "properties": {"model": {"type": "object"}}},
        {"required": ["preset"], "properties": {"preset": {"type": "string"}}}]})
    model: Optional[dict[str, Any]] = None
    preset: Optional[PresetId] = None
    y: Optional[Vector] = None
    z: Optional[Vector] = None
    wrench: Optional[Vector] = Field(default=None, max_length=6)
    basis: Basis = "engine"
    options: ExportHtmlOptions = Field(default_factory=ExportHtmlOptions)

    def model_post_init(self, context: Any) -> None:
        """A ``model`` nested deeper than a model may be is a 422 (the route would fail to send it to a
        worker: pickling recurses), as JSON nested too deeply for the decoder is."""
        from ...engine.errors import MAX_JSON_DEPTH, json_depth, nested_json_text

        if self.model is not None and json_depth(self.model, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
            raise ValueError(nested_json_text("the model", f"the {MAX_JSON_DEPTH} levels a model may have", "a model"))


#: The figure's formats and their media types.
FIGURE_TYPES = {"svg": "image/svg+xml", "pdf": "application/pdf"}


class ExportFigureOptions(BaseModel):
    """What ``POST /api/export/figure`` draws besides the state, and how."""

    model_config = ConfigDict(extra="forbid")
    #: SVG or PDF (vector paths and real text; 1 px = 0.75 pt in a PDF).
    format: Literal["svg", "pdf"] = "svg"
    #: The figure's size in px.
    width: int = Field(default=1000, ge=320, le=4096)
    height: int = Field(default=640, ge=320, le=4096)
    #: Text for a paper (7 pt at a 3.5 in column) or for a slide.
    text: Literal["paper", "slide"] = "paper"
    arrows: list[Literal["t", "t_p", "E", "P"]] = Field(default_factory=lambda: ["t"], max_length=4)
    labels: Optional[list[Literal["contacts", "joints", "fixed", "links", "forces", "magnitudes"]]] = Field(
        default=None, max_length=6)
    #: The direction of view: one of the View panel's views (None: the fitted view); framed on what is drawn.
    view: Optional[Literal["fit", "front", "side", "top", "model"]] = None
    #: A dark background.
    dark: bool = False


class ExportFigureRequest(ExportHtmlRequest):
    """A state of the explorer to draw as a figure (as :class:`ExportHtmlRequest`), with its options."""

    options: ExportFigureOptions = Field(default_factory=ExportFigureOptions)  # type: ignore[assignment]


class HtmlExport(Protocol):
    """The explorer's exporter as the route uses it (given by the composition root)."""

    #: A top-level function (it is sent to a worker process): ``(request, limits, max_bytes)`` to
    #: ``(result, name)``, where ``result.html`` is the file and ``name`` its name without ``.html``.
    worker: Callable[[Any, Limits, int], tuple[Any, str]]

    #: The same for a figure: ``(request, limits, (format, width, height, text))`` to ``(bytes, name)``.
    figure_worker: Callable[[Any, Limits, tuple], tuple[bytes, str]]

    def request(self, body: ExportHtmlRequest, model: dict[str, Any]) -> Any:
        """The exporter's request for ``body`` drawn on ``model``, its size checked (a ModelError
        before any work is admitted)."""


def html_export(request: Request) -> HtmlExport:
    """The application's exporter (``app.state.html_export``, set by the composition root)."""
    return request.app.state.html_export


@router.post("/export/html", response_class=Response,
             responses={200: {"description": "One self-contained HTML file (an attachment) that draws the scene "
                                             "and plays its animation offline, with no server",
                              "content": {"text/html": {"schema": {"type": "string"}}}},
                        **BOUNDED_RESPONSES, **ERROR_RESPONSES})
async def export_html(body: ExportHtmlRequest, request: Request,
                      exporter: Annotated[HtmlExport, Depends(html_export)]) -> Response:
    """The scene of a model at (y, z, wrench) with the Δq/Δu animation (and, with ``options.transient``,
    the closed loop's step response) as ONE self-contained HTML file that plays offline in any browser
    (Viser's embedded player and scene recording, with the model's name, the state, what is shown and
    the legend over it). About 0.85-1 MB for the presets; models of at most 100 contacts and 100 joints;
    files over the server's response limit get 422."""
    req = exporter.request(body, _model_of(body, request))
    settings = request.app.state.settings
    result, name = await request.app.state.bounds.run(request, exporter.worker, req, settings.limits,
                                                      settings.max_response_bytes, ask=EXPORT_ASK)
    return Response(result.html, media_type="text/html; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{name}.html"'})


def _model_of(body: ExportHtmlRequest, request: Request) -> dict[str, Any]:
    """The model a body names: its ``model`` or its ``preset`` (a ModelError unless exactly one is given)."""
    given = [name for name in ("model", "preset") if getattr(body, name) is not None]
    if len(given) != 1:
        raise ModelError.single((), "give exactly one of 'model' or 'preset'"
                                    + (f" (got {', '.join(given)})" if given else ""))
    presets = request.app.state.presets
    if body.preset is not None and body.preset not in presets.raw:
        raise ModelError.single(("preset",), f"no preset {body.preset!r} (see GET /api/models)")
    return body.model if body.model is not None else presets.raw[body.preset]


@router.post("/export/figure", response_class=Response,
             responses={200: {"description": "The figure (an attachment): the scene framed on the object, "
                                             "mechanism and arrows, with the legend of what is drawn and the "
                                             "state, as SVG or PDF (vector paths and real text)",
                              "content": {t: {"schema": {"type": "string"}} for t in FIGURE_TYPES.values()}},
                        **BOUNDED_RESPONSES, **ERROR_RESPONSES})
async def export_figure(body: ExportFigureRequest, request: Request,
                        exporter: Annotated[HtmlExport, Depends(html_export)]) -> Response:
    """The Share tab's vector figure of a model at (y, z, wrench): the scene seen from ``options.view``,
    framed on what is drawn, with the caption (name, state, the legend of what is drawn) as SVG or PDF,
    ``options.width`` × ``options.height`` px, text for a paper or a slide. Models of at most 100
    contacts and 100 joints."""
    req = exporter.request(body, _model_of(body, request))
    opts = body.options
    settings = request.app.state.settings
    data, name = await request.app.state.bounds.run(request, exporter.figure_worker, req, settings.limits,
                                                    (opts.format, opts.width, opts.height, opts.text), ask=EXPORT_ASK)
    return Response(data, media_type=FIGURE_TYPES[opts.format],
                    headers={"Content-Disposition": f'attachment; filename="{name}.{opts.format}"'})

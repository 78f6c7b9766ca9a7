"""``POST /api/export/html``: a state of the explorer as one self-contained HTML file.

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


class HtmlExport(Protocol):
    """The explorer's exporter as the route uses it (given by the composition root)."""

    #: A top-level function (it is sent to a worker process): ``(request, limits, max_bytes)`` to
    #: ``(result, name)``, where ``result.html`` is the file and ``name`` its name without ``.html``.
    worker: Callable[[Any, Limits, int], tuple[Any, str]]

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
    given = [name for name in ("model", "preset") if getattr(body, name) is not None]
    if len(given) != 1:
        raise ModelError.single((), "give exactly one of 'model' or 'preset'"
                                    + (f" (got {', '.join(given)})" if given else ""))
    presets = request.app.state.presets
    if body.preset is not None and body.preset not in presets.raw:
        raise ModelError.single(("preset",), f"no preset {body.preset!r} (see GET /api/models)")
    req = exporter.request(body, body.model if body.model is not None else presets.raw[body.preset])
    settings = request.app.state.settings
    result, name = await request.app.state.bounds.run(request, exporter.worker, req, settings.limits,
                                                      settings.max_response_bytes, ask=EXPORT_ASK)
    return Response(result.html, media_type="text/html; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{name}.html"'})

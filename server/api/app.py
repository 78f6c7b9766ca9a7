"""The engine over HTTP: a FastAPI application under ``/api``.

Layering: this module imports the engine (``grasp_explorer.engine``) and nothing of the
frontend; the process that serves both composes them (``grasp_explorer.main``).
Engine calls are synchronous numpy work, so every route is a plain ``def``:
FastAPI runs it in its thread pool and the event loop keeps serving others.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Optional

import numpy as np
import orjson
from fastapi import Body, FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response

from ..engine import Limits, Model, ModelError, PhysicsError, command, decompose, load_model, respond
from ..engine.linalg import DEFAULT_RTOL
from ..presets import DEFAULT_MODEL, models_dir, preset_ids, read_preset
from .limits import BodySizeLimit
from ..engine.dynamics import dynamic_model, dynamics_analysis, step_response
from ..engine.optimize import optimize
from .schemas import (
    CommandRequest, DecomposeRequest, DecompositionOut, DynamicsOut, DynamicsRequest, Health, OptimizeOut,
    OptimizeRequest, PresetSummary, ResponseOut, SimulateOut, SimulateRequest, SystemSpec, ValidationOut,
)

try:
    __version__ = version("grasp-explorer")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0"


@dataclass(frozen=True)
class ApiSettings:
    """What a deployment may configure."""

    #: Bodies over this many bytes get 413.
    max_body_bytes: int = 1 << 20
    #: Models over these limits get 422.
    limits: Limits = field(default_factory=lambda: Limits(max_contacts=200, max_joints=200))
    #: Where the presets are read from (once, at start-up).
    models_dir: Path = field(default_factory=models_dir)
    #: Origins allowed to call the API from another site's pages (CORS). Empty: CORS is off, so
    #: browsers only let pages served by this server itself use it.
    cors_origins: tuple[str, ...] = ()


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    413: {"description": "Request body too large", "content": {"application/json": {"schema": {
        "type": "object", "properties": {"detail": {"type": "string"}}, "required": ["detail"]}}}},
    422: {"description": "Invalid input (a list of problems, each naming its field) or a physically "
                         "impossible system (a plain message)",
          "content": {"application/json": {"schema": {
              "type": "object", "required": ["detail"], "properties": {"detail": {"anyOf": [
                  {"type": "string"},
                  {"type": "array", "items": {"type": "object", "required": ["loc", "msg", "type"], "properties": {
                      "loc": {"type": "array", "items": {"anyOf": [{"type": "string"}, {"type": "integer"}]}},
                      "msg": {"type": "string"}, "type": {"type": "string"}}}}]}}}}}},
}


class _Presets:
    """The preset models, read and validated once."""

    def __init__(self, folder: Path, limits: Limits):
        self.raw: dict[str, dict] = {}
        self.models: dict[str, Model] = {}
        self.summaries: list[PresetSummary] = []
        for pid in preset_ids(folder):
            raw = read_preset(pid, folder)
            model = Model.model_validate(raw)
            dec = decompose(load_model(model, limits))
            self.raw[pid] = raw
            self.models[pid] = model
            self.summaries.append(PresetSummary(
                id=pid, name=model.name, source=model.source, summary=_one_line(model.lesson, dec.dims),
                dims=dec.dims, default=pid == DEFAULT_MODEL))


def _one_line(lesson: Optional[str], dims: dict) -> str:
    """First sentence of the lesson, markdown removed (or the dimensions)."""
    if not lesson:
        return "t={t} q={q} h={h} e={e} p={p}".format(**dims)
    text = re.sub(r"[*_`#>]", "", lesson).strip()
    first = re.split(r"(?<=[.!?])\s", text, maxsplit=1)[0]
    return first[:240]


def _problems(err: ModelError, prefix: tuple) -> list[dict[str, Any]]:
    return [{"loc": list(prefix + tuple(e["loc"])), "msg": e["msg"], "type": e["type"]} for e in err.errors]


def _load(model: Any, limits: Limits, prefix: tuple):
    """``load_model`` of a dict or :class:`Model` (never a str: that would be a path), errors under ``prefix``."""
    if not isinstance(model, (dict, Model)):
        raise ModelError.single(prefix, "a model must be a JSON object")
    try:
        return load_model(model, limits)
    except ModelError as err:
        raise ModelError({**e, "loc": prefix + tuple(e["loc"])} for e in err.errors) from None


def _resolve(spec: SystemSpec, presets: _Presets, limits: Limits):
    """The :class:`System` a request names (errors name fields relative to the body)."""
    given = [name for name in ("model", "matrices", "preset") if getattr(spec, name) is not None]
    if len(given) != 1:
        raise ModelError.single((), "give exactly one of 'model', 'matrices' or 'preset'"
                                    + (f" (got {', '.join(given)})" if given else ""))
    if spec.load is not None and spec.matrices is None:
        raise ModelError.single(("load",), "'load' goes with 'matrices' (a model has its own load)")
    if spec.model is not None:
        return _load(spec.model, limits, ("model",))
    if spec.matrices is not None:
        return _load(Model(matrices=spec.matrices, load=spec.load), limits, ())
    if spec.preset not in presets.models:
        raise ModelError.single(("preset",), f"no preset {spec.preset!r} (see GET /api/models)")
    return _load(presets.models[spec.preset], limits, ("preset",))


def _json(doc: dict, *arrays: np.ndarray) -> Response:
    """A JSON response (orjson); refuses to send a non-finite number, which is not JSON.

    The documents are the engine's ``to_dict()`` output, described in the
    OpenAPI schema by the models of :mod:`grasp_explorer.api.schemas`.
    """
    if arrays and not np.isfinite(sum(float(a.sum()) for a in arrays)):
        raise PhysicsError("model", "the result is not finite: the system is too ill-conditioned")
    return Response(orjson.dumps(doc), media_type="application/json")


def _ok(model: type) -> dict:
    return {200: {"model": model, "description": "Successful Response"}, **ERROR_RESPONSES}


def _examples(presets: _Presets, extra: dict) -> dict[str, dict]:
    return {pid: {"summary": presets.models[pid].name, "value": {"model": presets.raw[pid], **extra}}
            for pid in presets.raw}


def create_app(settings: ApiSettings = ApiSettings()) -> FastAPI:
    """The REST API as an ASGI application (mount it, or serve it with uvicorn)."""
    presets = _Presets(settings.models_dir, settings.limits)
    limits = settings.limits
    app = FastAPI(
        title="Grasp Explorer API",
        version=__version__,
        description=(
            "Force decomposition in whole-limb manipulation (Bicchi 1993; Prattichizzo & Bicchi 1996): "
            "t = -G_K^R w + E y + P z. Models in the version 1 format (see the README). Errors: 422 "
            "with a list of problems naming their fields, or a plain message for physically impossible "
            f"systems; 413 for bodies over {settings.max_body_bytes} bytes."
        ),
    )
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    if settings.cors_origins:
        from fastapi.middleware.cors import CORSMiddleware

        app.add_middleware(CORSMiddleware, allow_origins=list(settings.cors_origins), allow_methods=["GET", "POST"],
                           allow_headers=["content-type"])
    app.state.settings = settings
    app.state.presets = presets

    @app.exception_handler(RequestValidationError)
    async def _invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        detail = [{"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": str(e.get("type", ""))}
                  for e in exc.errors()]
        return JSONResponse(status_code=422, content={"detail": detail})

    @app.exception_handler(PhysicsError)
    async def _impossible(_: Request, exc: PhysicsError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": str(exc)})

    @app.get("/api/health", response_model=Health, tags=["service"])
    def health() -> dict:
        """Liveness: the service answers and has its presets."""
        return {"status": "ok", "version": __version__, "presets": len(presets.raw)}

    @app.get("/api/models", response_model=list[PresetSummary], tags=["models"])
    def list_models() -> list[PresetSummary]:
        """The preset models: id, name, source, a one-line summary and the dimensions."""
        return presets.summaries

    @app.get("/api/models/{model_id}", tags=["models"],
             responses={200: {"description": "The model file (version 1 format)",
                              "content": {"application/json": {"schema": {"type": "object"}}}},
                        404: {"description": "No such preset", "content": {"application/json": {"schema": {
                            "type": "object", "properties": {"detail": {"type": "string"}}}}}}})
    def get_model(model_id: str) -> JSONResponse:
        """One preset's model file. Only the ids listed by ``GET /api/models`` exist."""
        if model_id not in presets.raw:
            raise HTTPException(status_code=404, detail=f"no preset {model_id!r}")
        return JSONResponse(presets.raw[model_id])

    @app.post("/api/decompose", response_class=Response, responses=_ok(DecompositionOut), tags=["analysis"])
    def post_decompose(
        body: DecomposeRequest = Body(openapi_examples=_examples(presets, {})),
    ) -> Response:
        """The Decomposition JSON of a system (keys as in the README)."""
        try:
            system = _resolve(body, presets, limits)
        except ModelError as err:
            raise RequestValidationError(_problems(err, ("body",))) from None
        dec = decompose(system, rtol=body.rtol or DEFAULT_RTOL)
        return _json(dec.to_dict(extras=body.extras))  # decompose() checked it is finite

    @app.post("/api/command", response_class=Response, responses=_ok(ResponseOut), tags=["analysis"])
    def post_command(
        body: CommandRequest = Body(openapi_examples=_examples(presets, {"y": None})),
    ) -> Response:
        """What a command does: from ``y`` (or an ``active_force``, projected onto R(E)) to Δq, Δu and t
        (eq. 26, 31); or, with ``dq``, the forward map (eq. 22-23)."""
        try:
            system = _resolve(body, presets, limits)
            dec = decompose(system, rtol=body.rtol or DEFAULT_RTOL)
            chosen = [name for name in ("y", "active_force", "dq") if getattr(body, name) is not None]
            if len(chosen) > 1:
                raise ModelError.single((), f"give one of 'y', 'active_force' or 'dq', not {' and '.join(chosen)}")
            residual = None
            if body.dq is not None:
                if body.z is not None:
                    raise ModelError.single(("z",), "'z' goes with 'y' or 'active_force', not with 'dq'")
                resp = respond(system, body.dq, wrench=body.wrench, decomposition=dec)
            else:
                if body.active_force is not None:
                    f = np.asarray(body.active_force, dtype=float)
                    if f.size != dec.dims["t"]:
                        raise ModelError.single(("active_force",), f"must have {dec.dims['t']} entries, got {f.size}")
                    y = dec.E.T @ f  # E is orthonormal: the orthogonal projection onto R(E)
                    residual = f - dec.E @ y
                else:
                    y = body.y if body.y is not None else np.zeros(dec.dims["e"])
                resp = command(system, dec, y, z=body.z, wrench=body.wrench)
        except ModelError as err:
            raise RequestValidationError(_problems(err, ("body",))) from None
        doc = resp.to_dict()
        if residual is not None:
            doc["active_force_residual"] = residual.tolist()
            norm, total = float(np.linalg.norm(residual)), float(np.linalg.norm(body.active_force))
            if norm > 1e-9 * max(total, 1e-300):
                doc["warnings"].append(
                    f"projected: active_force has a part of norm {norm:.3g} (of {total:.3g}) outside R(E), "
                    "which no joint command can produce; it is reported as active_force_residual")
        return _json(doc, resp.t, resp.dq, resp.du, resp.tau)

    @app.post("/api/optimize", response_class=Response, responses=_ok(OptimizeOut), tags=["analysis"])
    def post_optimize(
        body: OptimizeRequest = Body(openapi_examples=_examples(presets, {"objective": "torque"})),
    ) -> Response:
        """The active internal force y that keeps every contact compressive and inside its friction cone at
        least cost (§6): objective, cone (pyramid with ``facets`` or exact), bounds, solver; with
        ``compare`` also the optimum over all of ker G and whether the joints can realise it."""
        try:
            system = _resolve(body, presets, limits)
            dec = decompose(system, rtol=body.rtol or DEFAULT_RTOL)
            kwargs = dict(objective=body.objective, cone=body.cone, facets=body.facets, f_min=body.f_min,
                          f_max=body.f_max, z=body.z, wrench=body.wrench, solver=body.solver,
                          W=None if body.W is None else np.asarray(body.W, dtype=float))
            result = optimize(system, dec, space=body.space, **kwargs)
            doc = result.to_dict()
            if body.compare:
                doc["over_A"] = optimize(system, dec, space="A", **kwargs).to_dict()
        except ModelError as err:
            raise RequestValidationError(_problems(err, ("body",))) from None
        return _json(doc, result.t, result.y)

    @app.post("/api/dynamics", response_class=Response, responses=_ok(DynamicsOut), tags=["dynamics"])
    def post_dynamics(body: DynamicsRequest = Body(openapi_examples=_examples(presets, {}))) -> Response:
        """The linearised dynamics: eigenvalues of the open and closed loops, Lemma 1, the rigid-body
        motions Γ, Γ_r, Γ_qc, Γ_uc (eq. 4), F_hr (eq. 2), U_r (eq. 3) and Theorem 1's output matrix C."""
        try:
            system = _resolve(body, presets, limits)
            analysis = dynamics_analysis(system)
        except ModelError as err:
            raise RequestValidationError(_problems(err, ("body",))) from None
        rp = analysis.reproducible
        doc = analysis.to_dict()
        return _json(doc, rp.C, rp.F_hr)

    @app.post("/api/simulate", response_class=Response, responses=_ok(SimulateOut), tags=["dynamics"])
    def post_simulate(body: SimulateRequest = Body(openapi_examples=_examples(presets, {}))) -> Response:
        """Step response of the closed loop (exact discretisation), with limits on the horizon (1e4) and
        the number of samples (5000); the final values equal the quasi-static results."""
        try:
            system = _resolve(body, presets, limits)
            if body.y is not None and body.dq is not None:
                raise ModelError.single((), "give 'y' or 'dq', not both")
            dq = body.dq
            if body.y is not None:
                dec = decompose(system, rtol=body.rtol or DEFAULT_RTOL)
                dq = command(system, dec, body.y).dq.tolist()
            tr = step_response(dynamic_model(system), dq, body.wrench_step, body.horizon, body.samples)
        except ModelError as err:
            raise RequestValidationError(_problems(err, ("body",))) from None
        doc = {"time": tr.time.tolist(), "dq": tr.dq.tolist(), "du": tr.du.tolist(), "t": tr.t.tolist(),
               "final": {k: v.tolist() for k, v in tr.final.items()},
               "dq_ref": list(dq) if dq is not None else [0.0] * system.J.shape[1]}
        return _json(doc, tr.t, tr.dq)

    @app.post("/api/validate", response_model=ValidationOut, responses={413: ERROR_RESPONSES[413]},
              tags=["models"])
    def post_validate(
        body: dict[str, Any] = Body(openapi_examples=_examples(presets, {})),
    ) -> dict:
        """Check a model (``{"model": …}``, ``{"matrices": …, "load": …}`` or a bare model) and list every
        problem found with its field path; ``valid`` is true when it can be decomposed."""
        if "model" in body:
            candidate, prefix = body["model"], ["model"]
            extra = sorted(set(body) - {"model"})
        else:
            candidate, prefix, extra = body, [], []
        errors = [{"loc": [k], "msg": "unexpected field next to 'model'", "type": "extra_forbidden"} for k in extra]
        try:
            dec = decompose(_load(candidate, limits, tuple(prefix)))
        except ModelError as err:
            errors += [{"loc": list(e["loc"]), "msg": e["msg"], "type": e["type"]} for e in err.errors]
            return {"valid": False, "errors": errors, "warnings": []}
        except PhysicsError as err:
            errors.append({"loc": prefix + err.field.split("."), "msg": err.msg, "type": "physics"})
            return {"valid": False, "errors": errors, "warnings": []}
        return {"valid": not errors, "errors": errors, "warnings": dec.warnings, "dims": dec.dims}

    return app

"""What the routes are given: the presets (read once), and the System a request names.

:func:`system_of` resolves a body's system fields (``model`` | ``matrices`` + ``load`` |
``preset``) to a :class:`~grasp_explorer.engine.System`, in the server or in a worker
(:mod:`grasp_explorer.api.admission`); :func:`decomposition` decomposes it at the body's ``rtol``.
Problems raise :class:`~grasp_explorer.engine.ModelError` with field paths relative to the body,
which :mod:`grasp_explorer.api.errors` turns into a 422 under ``"body"``.
"""

import re
from pathlib import Path
from typing import Any, Optional

from fastapi import Request

from ..engine import Decomposition, Limits, Model, ModelError, System, decompose, load_model
from ..engine.linalg import DEFAULT_RTOL
from ..presets import DEFAULT_MODEL, preset_ids, read_preset
from .schemas import PresetSummary, SystemSpec


class Presets:
    """The preset models, read and validated once (at start-up)."""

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


def app_presets(request: Request) -> Presets:
    """The application's presets (``app.state.presets``)."""
    return request.app.state.presets


def app_limits(request: Request) -> Limits:
    """The application's model limits (``app.state.settings.limits``)."""
    return request.app.state.settings.limits


def load_under(model: Any, limits: Limits, prefix: tuple) -> System:
    """``load_model`` of a dict or :class:`Model` (never a str: that would be a path), errors under ``prefix``."""
    if not isinstance(model, (dict, Model)):
        raise ModelError.single(prefix, "a model must be a JSON object")
    try:
        return load_model(model, limits)
    except ModelError as err:
        raise err.prefixed(prefix) from None


def system_of(spec: SystemSpec, presets: Presets, limits: Limits) -> System:
    """The :class:`System` a request names (errors name fields relative to the body)."""
    given = [name for name in ("model", "matrices", "preset") if getattr(spec, name) is not None]
    if len(given) != 1:
        raise ModelError.single((), "give exactly one of 'model', 'matrices' or 'preset'"
                                    + (f" (got {', '.join(given)})" if given else ""))
    if spec.load is not None and spec.matrices is None:
        raise ModelError.single(("load",), "'load' goes with 'matrices' (a model has its own load)")
    if spec.model is not None:
        return load_under(spec.model, limits, ("model",))
    if spec.matrices is not None:
        return load_under(Model(matrices=spec.matrices, load=spec.load), limits, ())
    if spec.preset not in presets.models:
        raise ModelError.single(("preset",), f"no preset {spec.preset!r} (see GET /api/models)")
    return load_under(presets.models[spec.preset], limits, ("preset",))


def decomposition(body: Any, system: System) -> Decomposition:
    """The decomposition of the ``system`` a body names at the body's ``rtol`` (or the default)."""
    return decompose(system, rtol=body.rtol or DEFAULT_RTOL)

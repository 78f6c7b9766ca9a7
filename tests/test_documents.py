"""The engine's result documents and the API's response models, which are derived from the same
result classes: on every preset each document has exactly the keys of its model, in the model's
order, nested documents included, and validates against it."""

from __future__ import annotations

import json
import typing
from collections import defaultdict

import numpy as np
import pytest
from pydantic import BaseModel

from grasp_explorer.api import schemas
from grasp_explorer.engine import command, decompose, load_model, project_active_force, respond
from grasp_explorer.engine.dynamics import dynamic_model, dynamics_analysis, step_response
from grasp_explorer.engine.optimize import optimize
from grasp_explorer.presets import preset_ids, preset_path

PRESETS = preset_ids()


def _nested(annotation) -> type[BaseModel] | None:
    """The model inside ``Optional[...]`` / ``list[...]`` of a field's annotation, if any."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    return next((m for m in map(_nested, typing.get_args(annotation)) if m is not None), None)


def check(doc: dict, model: type[BaseModel], seen: dict, path: str = "") -> None:
    """``doc`` has the required keys of ``model`` and no others, in its order; likewise nested."""
    fields = model.model_fields
    required = [name for name, f in fields.items() if f.is_required()]
    assert set(required) <= set(doc) <= set(fields), (path, model.__name__, sorted(doc), list(fields))
    assert list(doc) == [name for name in fields if name in doc], (path, "key order")
    seen[model.__name__] |= set(doc)
    for name, value in doc.items():
        sub = _nested(fields[name].annotation)
        if sub is None or value is None:
            continue
        for item in value if isinstance(value, list) else [value]:
            check(item, sub, seen, f"{path}.{name}")


def documents(pid: str):
    """(document, model) pairs of every engine result on one preset, optional parts included."""
    system = load_model(preset_path(pid))
    dec = decompose(system)
    yield dec.to_dict(), schemas.DecompositionOut
    yield dec.to_dict(extras=True), schemas.DecompositionOut
    e, q, t = dec.dims["e"], dec.dims["q"], dec.dims["t"]
    yield command(system, dec, np.ones(e)).to_dict(), schemas.ResponseOut
    yield respond(system, np.full(q, 0.01), decomposition=dec).to_dict(), schemas.ResponseOut
    projection = project_active_force(dec, np.ones(t))
    resp = command(system, dec, projection.y)
    resp.active_force_residual = projection.residual
    yield resp.to_dict(), schemas.ResponseOut
    over_E = optimize(system, dec)
    yield over_E.to_dict(), schemas.OptimizeOut
    over_E.over_A = optimize(system, dec, space="A")
    yield over_E.to_dict(), schemas.OptimizeOut
    yield dynamics_analysis(system).to_dict(), schemas.DynamicsOut
    yield step_response(dynamic_model(system), np.full(q, 0.01), None, 1.0, 5).to_dict(), schemas.SimulateOut


@pytest.mark.parametrize("pid", PRESETS)
def test_documents_have_the_keys_of_their_models(pid):
    seen = defaultdict(set)
    for doc, model in documents(pid):
        check(doc, model, seen)
        model.model_validate(doc)


def test_every_model_key_occurs_in_some_document():
    """No key of a derived model is one the engine never writes (an infeasible grasp adds 'violation')."""
    seen = defaultdict(set)
    for pid in PRESETS:
        for doc, model in documents(pid):
            check(doc, model, seen)
    raw = json.loads(preset_path("bicchi_7_1_simple_gripper").read_text())
    slippery = load_model({**raw, "contacts": [dict(c, friction=0.05) for c in raw["contacts"]]})
    result = optimize(slippery, decompose(slippery))
    assert result.violated
    check(result.to_dict(), schemas.OptimizeOut, seen)

    def models(model, out):
        if model.__name__ not in out:
            out[model.__name__] = model
            for f in model.model_fields.values():
                if (sub := _nested(f.annotation)) is not None:
                    models(sub, out)
        return out

    every = {}
    for top in (schemas.DecompositionOut, schemas.ResponseOut, schemas.OptimizeOut, schemas.DynamicsOut,
                schemas.SimulateOut):
        models(top, every)
    for name, model in every.items():
        assert seen[name] == set(model.model_fields), (name, set(model.model_fields) - seen[name])

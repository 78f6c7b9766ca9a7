"""Never a crash: random mutations of valid models give a result or a ModelError/PhysicsError."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grasp_explorer.engine import ModelError, PhysicsError, command, decompose, load_model

MODELS = Path(__file__).resolve().parents[1] / "models"
BASES = [json.loads(p.read_text()) for p in sorted(MODELS.glob("*.json"))]

leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.text(max_size=8),
    st.floats(allow_nan=True, allow_infinity=True), st.just([]), st.just({}),
    st.lists(st.floats(-1e3, 1e3), max_size=4), st.just("ground"), st.just("frictionless"),
)


def paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node[:6]):
            yield from paths(v, prefix + (i,))


def mutate(model, path, value, delete):
    m = copy.deepcopy(model)
    if not path:
        return value
    node = m
    for key in path[:-1]:
        node = node[key]
    if delete and isinstance(node, dict):
        node.pop(path[-1], None)
    else:
        node[path[-1]] = value
    return m


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.integers(0, len(BASES) - 1), pick=st.integers(0, 10**6), value=leaf, delete=st.booleans(),
       data=st.data())
def test_mutated_models_never_crash(base, pick, value, delete, data):
    model = BASES[base]
    all_paths = list(paths(model))
    path = all_paths[pick % len(all_paths)]
    m = mutate(model, path, value, delete)
    try:
        system = load_model(m)
        dec = decompose(system)
    except (ModelError, PhysicsError) as exc:
        assert str(exc)  # a message, naming a field
        return
    doc = dec.to_dict(extras=True)
    json.dumps(doc, allow_nan=False)
    y = data.draw(st.lists(st.floats(-10, 10), min_size=dec.dims["e"], max_size=dec.dims["e"]))
    r = command(system, dec, y)
    assert np.all(np.isfinite(r.t)) and np.all(np.isfinite(r.dq))

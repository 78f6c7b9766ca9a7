"""Property-based fuzzing of every POST endpoint with bad and degenerate matrices and vectors (hypothesis).

The bodies are built by hand, not from the OpenAPI schema (tests/test_api_schema.py does that): a
system (a preset, raw ``matrices`` or a preset's model with a field replaced) and the endpoint's own
fields, where any matrix or vector may be ragged, empty, NaN or infinite, out of range, of the wrong
shape or type, or degenerate (zero, rank-deficient, indefinite, nearly singular).  Whatever the body:

* never a 5xx (nor anything but 200 and 422);
* a 422 names what it is about: a list of problems, each with a field path under ``"body"``, or a
  plain message ``"<field or quantity>: ..."`` (a physically impossible system);
* a 200 holds finite numbers only (``/api/validate``: every problem with its field path).

In-process (``TestClient``), derandomised, a bounded number of examples per endpoint.
"""

from __future__ import annotations

import copy
import json
import math
import re

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.main import build_app
from grasp_explorer.presets import preset_ids, read_preset

PRESETS = sorted(preset_ids())
MODELS = {pid: read_preset(pid) for pid in PRESETS}
ENDPOINTS = ["decompose", "command", "optimize", "dynamics", "simulate", "validate"]
#: A PhysicsError's message: the field or quantity, a colon, what is wrong.
PLAIN = re.compile(r"^[A-Za-z_][\w\[\]*.]*: \S")

FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def client():
    with TestClient(build_app(explorer=False), base_url="http://127.0.0.1", raise_server_exceptions=False) as c:
        yield c


# ------------------------------------------------------------------------------- numbers and arrays
finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
awkward = st.sampled_from([0.0, -0.0, 1e-300, -1e-12, 1e-12, 1e12, -1e12, 1e13, 1e300, math.nan, math.inf,
                           -math.inf])
number = st.one_of(finite, awkward, st.integers(-5, 5))
not_a_number = st.sampled_from(["1", None, True, {}, [[1.0]], "NaN"])


def weighted(**weights: int):
    return st.sampled_from([k for k, w in weights.items() for _ in range(w)])


@st.composite
def matrix(draw, rows=None, cols=None, spd=False):
    """A matrix as a list of rows: mostly well formed (positive definite with ``spd``), else degenerate
    (zero, rank one, indefinite, nearly singular, badly scaled), of the wrong shape, ragged, empty, with
    an awkward entry, or not numbers at all."""
    r = draw(st.integers(0, 7)) if rows is None else rows
    c = draw(st.integers(0, 7)) if cols is None else cols
    kind = draw(weighted(random=3, identity=2, zero=1, rank_one=1, indefinite=1, near_singular=1, scaled=1,
                         mixed_scales=1, wrong_shape=1, ragged=1, empty=1, empty_rows=1, awkward_entry=1,
                         not_numbers=1))
    if kind == "wrong_shape":
        r, c = max(0, r + draw(st.sampled_from([-1, 1, 0]))), max(0, c + draw(st.sampled_from([-1, 1])))
    if kind == "empty":
        return []
    if kind == "empty_rows":
        return [[] for _ in range(max(r, 1))]
    if kind == "not_numbers":
        return draw(st.sampled_from([[1.0, 2.0], [["a"]], [[None]], "matrix", {"G": 1}, [[1.0], 2.0], 3.0]))
    diag = {"identity": 1.0, "indefinite": None, "near_singular": None}
    if kind == "zero":
        m = [[0.0] * c for _ in range(r)]
    elif kind in diag or kind in ("scaled", "mixed_scales"):
        scale = draw(st.sampled_from([1e-12, 1e-6, 1.0, 1e6, 1e12]))
        def entry(i):
            if kind == "identity":
                return 1.0
            if kind == "indefinite":
                return 1.0 if i % 2 == 0 else -1.0
            if kind == "near_singular":
                return 1e-17 if i == 0 else 1.0
            if kind == "mixed_scales":
                return 1e-12 if i % 2 else 1e6
            return scale
        m = [[entry(i) if i == j else 0.0 for j in range(c)] for i in range(r)]
    elif kind == "rank_one":
        u = draw(st.lists(finite, min_size=r, max_size=r))
        v = u if spd and r == c else draw(st.lists(finite, min_size=c, max_size=c))
        m = [[a * b for b in v] for a in u]
    else:
        m = [draw(st.lists(finite, min_size=c, max_size=c)) for _ in range(r)]
        if spd and r == c and kind == "random":  # M M^T + I: symmetric positive definite
            m = [[sum(a * b for a, b in zip(m[i], m[j])) / 1e3 + (1.0 if i == j else 0.0) for j in range(c)]
                 for i in range(r)]
    if kind == "ragged" and m:
        i = draw(st.integers(0, len(m) - 1))
        m[i] = m[i] + [1.0] if draw(st.booleans()) or not m[i] else m[i][:-1]
    if kind == "awkward_entry" and m and m[0]:
        m[draw(st.integers(0, len(m) - 1))][draw(st.integers(0, len(m[0]) - 1))] = draw(st.one_of(awkward,
                                                                                                    not_a_number))
    return m


@st.composite
def vector(draw, size=None):
    """A vector: mostly finite and of the right size, else zero, of the wrong size, with an awkward
    entry, nested, empty or not a list."""
    n = draw(st.integers(0, 8)) if size is None else size
    kind = draw(weighted(right=6, zero=1, wrong_size=1, awkward=1, nested=1, empty=1, not_a_list=1))
    if kind == "wrong_size":
        n = max(0, n + draw(st.sampled_from([-1, 1, 3])))
    if kind == "empty":
        return []
    if kind == "not_a_list":
        return draw(st.sampled_from([1.0, "y", None, {"y": 1}, True]))
    if kind == "zero":
        return [0.0] * n
    if kind == "nested":
        return [[x] for x in draw(st.lists(finite, min_size=1, max_size=max(n, 1)))]
    v = draw(st.lists(finite, min_size=n, max_size=n))
    if kind == "awkward" and v:
        v[draw(st.integers(0, len(v) - 1))] = draw(st.one_of(awkward, not_a_number))
    return v


def maybe(strategy):
    return st.one_of(st.none(), strategy)


# ------------------------------------------------------------------------------------------ systems
#: Each preset's sizes: object freedoms d, t, q, e, p.
DIMS = {pid: (lambda dec: {"d": dec.d, **dec.dims})(decompose(load_model(MODELS[pid]))) for pid in PRESETS}


@st.composite
def raw_matrices(draw):
    """``{"matrices": {G, J, K | Cs, Cq}, "load"?}`` of plausible sizes (d x t, t x q), each perhaps bad."""
    d = draw(st.sampled_from([1, 3, 6, 6, 7]))
    t = draw(st.integers(1, 8))
    q = draw(st.integers(0, 3))
    mats = {"G": draw(matrix(d, t))}
    if q or draw(st.booleans()):
        mats["J"] = draw(matrix(t, q))
    if draw(st.booleans()):
        mats["K"] = draw(matrix(t, t, spd=True))
    else:
        mats["Cs"] = draw(matrix(t, t, spd=True))
        mats["Cq"] = draw(st.one_of(matrix(q, q, spd=True), vector(q)))
    body = {"matrices": mats}
    if draw(st.booleans()):
        body["load"] = {"wrench": draw(vector(d))}
    return body, {"d": d, "t": t, "q": q, "e": draw(st.integers(0, q)), "p": draw(st.integers(0, t))}


@st.composite
def edited_model(draw):
    """``{"model": <a preset's model with one matrix, vector or number replaced>}``."""
    pid = draw(st.sampled_from(PRESETS))
    m = copy.deepcopy(MODELS[pid])
    dims = DIMS[pid]
    q, n, d = dims["q"], len(m.get("contacts") or []), dims["d"]
    field = draw(st.sampled_from(["stiffness", "stiffnesses", "compliance", "position", "normal", "axis",
                                  "wrench", "structural_compliance", "dynamics", "inertia", "none"]))
    robot = m.get("robot")
    if robot is not None and field in ("stiffness", "stiffnesses", "axis"):
        # A robot's joints come from its URDF: its stiffness default and overrides, its configuration
        # and its base pose are what a client can get wrong.
        joint = draw(st.sampled_from(sorted(robot["configuration"])))
        if field == "stiffness":
            robot["stiffness"].setdefault("joints", {})[joint] = draw(st.one_of(awkward, finite))
        elif field == "stiffnesses":
            robot["stiffness"]["default"] = draw(st.sampled_from([1e-12, 1e12, 1.0]))
        elif draw(st.booleans()):
            robot["configuration"][joint] = draw(st.one_of(awkward, finite))
        else:
            robot["base"]["wxyz"] = draw(vector(4))
    elif field == "stiffness" and q:
        m["joints"][draw(st.integers(0, q - 1))]["stiffness"] = draw(st.one_of(awkward, finite))
    elif field == "stiffnesses":  # every joint at an extreme, or mixed extremes
        values = draw(st.sampled_from([[1e-12], [1e12], [1e-12, 1e6], [1e-12, 1e12], [1e6, 1e-12, 1.0]]))
        for i, joint in enumerate(m.get("joints") or []):
            joint["stiffness"] = values[i % len(values)]
    elif field == "compliance" and n:
        m["contacts"][draw(st.integers(0, n - 1))]["compliance"] = {"force": draw(st.one_of(awkward, finite)),
                                                                    "torque": draw(st.one_of(awkward, finite))}
    elif field in ("position", "normal") and n:
        m["contacts"][draw(st.integers(0, n - 1))][field] = draw(vector(3))
    elif field == "axis" and q:
        m["joints"][draw(st.integers(0, q - 1))]["axis"] = draw(vector(3))
    elif field == "wrench":
        m["load"] = {"wrench": draw(vector(d))}
    elif field == "structural_compliance":
        m["structural_compliance"] = draw(matrix(dims["t"], dims["t"], spd=True))
    elif field == "dynamics":
        m["dynamics"] = {k: v for k, v in {
            "joint_inertia": draw(maybe(st.one_of(matrix(q, q, spd=True), vector(q)))),
            "contact_damping": draw(maybe(matrix(dims["t"], dims["t"], spd=True))),
            "servo_stiffness": draw(maybe(vector(q))),
            "servo_damping": draw(maybe(vector(q))),
            "object_inertia": draw(maybe(matrix(3, 3, spd=True))),
            "damping_ratio": draw(maybe(st.one_of(awkward, finite))),
        }.items() if v is not None}
    elif field == "inertia":
        m["object"] = {**(m.get("object") or {}), "inertia": draw(matrix(3, 3, spd=True)),
                       "mass": draw(st.one_of(awkward, finite))}
    return {"model": m}, dims


def system_spec():
    preset = st.sampled_from(PRESETS).map(lambda pid: ({"preset": pid}, DIMS[pid]))
    return st.one_of(preset, raw_matrices(), edited_model())


@st.composite
def body_for(draw, endpoint: str):
    body, dims = draw(system_spec())
    if endpoint == "validate" and "model" in body and draw(st.booleans()):
        body = body["model"]  # a bare model
    if endpoint == "decompose":
        body["extras"] = draw(st.booleans())
    elif endpoint == "command":
        which = draw(weighted(y=3, active_force=1, dq=2, none=1, two=1))
        sizes = {"y": dims["e"], "active_force": dims["t"], "dq": dims["q"]}
        for key in (["y", "dq"] if which == "two" else [] if which == "none" else [which]):
            body[key] = draw(vector(sizes[key]))
        if which != "dq" and draw(st.booleans()):
            body["z"] = draw(vector(dims["p"]))
        if draw(st.booleans()):
            body["wrench"] = draw(vector(dims["d"]))
    elif endpoint == "optimize":
        body.update({k: v for k, v in {
            "W": draw(maybe(matrix(dims["q"], dims["q"], spd=True))), "z": draw(maybe(vector(dims["p"]))),
            "wrench": draw(maybe(vector(dims["d"]))),
            "f_min": draw(maybe(st.one_of(awkward, st.floats(0.0, 10.0)))),
            "f_max": draw(maybe(st.one_of(awkward, st.floats(0.1, 1e3)))),
            "objective": draw(maybe(st.sampled_from(["torque", "min_squeeze", "max_margin"]))),
            "cone": draw(maybe(st.sampled_from(["pyramid", "exact"]))),
            "solver": draw(maybe(st.sampled_from(["daqp", "quadprog", "clarabel"]))),
            "facets": draw(maybe(st.sampled_from([3, 4, 8, 2, 65]))),
            "space": draw(maybe(st.sampled_from(["E", "A"]))), "compare": draw(maybe(st.booleans())),
        }.items() if v is not None})
    elif endpoint == "simulate":
        body.update({k: v for k, v in {
            "dq": draw(maybe(vector(dims["q"]))), "y": draw(maybe(vector(dims["e"]))),
            "wrench_step": draw(maybe(vector(dims["d"]))),
            "horizon": draw(maybe(st.one_of(awkward, st.floats(0.01, 10.0)))),
            "samples": draw(maybe(st.sampled_from([2, 10, 50, 1, 5001]))),
        }.items() if v is not None})
    if draw(weighted(no=9, yes=1)) == "yes":
        body["rtol"] = draw(st.one_of(awkward, st.sampled_from([1e-15, 1e-9, 1e-3, 1e-2])))
    return body


# ----------------------------------------------------------------------------------------- checks
def finite_numbers_only(doc, path="") -> None:
    if isinstance(doc, float):
        assert math.isfinite(doc), f"non-finite number at {path or 'the top'}"
    elif isinstance(doc, dict):
        for k, v in doc.items():
            finite_numbers_only(v, f"{path}.{k}")
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            finite_numbers_only(v, f"{path}[{i}]")


def check_answer(endpoint: str, body: dict, r) -> None:
    assert r.status_code in (200, 422), f"{endpoint} answered {r.status_code} to {json.dumps(body)[:2000]}: {r.text[:500]}"
    doc = json.loads(r.text)
    if r.status_code == 422:
        detail = doc["detail"]
        if isinstance(detail, str):
            assert PLAIN.match(detail), f"a 422 whose message names no field or quantity: {detail!r}"
        else:
            assert detail, "a 422 with no problems"
            for problem in detail:
                assert problem["loc"] and problem["loc"][0] == "body", problem
                assert problem["msg"], problem
        return
    finite_numbers_only(doc)
    if endpoint == "validate":
        assert isinstance(doc["valid"], bool)
        for problem in doc["errors"]:
            assert isinstance(problem["loc"], list) and problem["msg"], problem
        if doc["valid"]:
            assert doc["dims"] is not None


def post(client, endpoint: str, body: dict):
    # allow_nan: NaN and Infinity reach the server as JSON's non-standard tokens, which it must refuse.
    return client.post(f"/api/{endpoint}", content=json.dumps(body, allow_nan=True),
                       headers={"content-type": "application/json"})


@pytest.mark.parametrize("endpoint", ENDPOINTS)
def test_bad_and_degenerate_inputs_never_crash(client, endpoint):
    @FUZZ
    @given(body=body_for(endpoint))
    def check(body):
        check_answer(endpoint, body, post(client, endpoint, body))

    check()


# ------------------------------------------------------------------------- the examples
ZERO_G = {"matrices": {"G": [[0, 0]], "K": [[1, 0], [0, 1]]}}


@pytest.mark.parametrize("endpoint", ["decompose", "command", "optimize", "dynamics", "simulate"])
def test_a_rank_0_grasp_matrix_is_a_422_naming_G(client, endpoint):
    r = post(client, endpoint, ZERO_G)
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith("matrices.G: G has rank 0")


def test_validate_reports_a_rank_0_grasp_matrix(client):
    r = post(client, "validate", ZERO_G)
    assert r.status_code == 200 and r.json()["valid"] is False
    assert [e["loc"] for e in r.json()["errors"]] == [["matrices", "G"]] and "rank 0" in r.json()["errors"][0]["msg"]


@pytest.mark.parametrize("endpoint,body,loc", [
    ("optimize", {"preset": "bicchi_7_1_simple_gripper", "W": [[1], [1, 2]]}, ["body", "W"]),
    ("decompose", {"matrices": {"G": [[1, 0], [0, 1, 2]], "K": [[1, 0], [0, 1]]}}, ["body", "matrices", "G"]),
    ("decompose", {"matrices": {"G": [[1, 0]], "K": [[1, 0], [0]]}}, ["body", "matrices", "K"]),
    ("decompose", {"matrices": {"G": [[1, 0]], "Cs": [[1, 0], [0, 1]], "J": [[1], [1, 1]], "Cq": [1]}},
     ["body", "matrices", "J"]),
    ("decompose", {"matrices": {"G": [[1, 0]], "Cs": [[1, 0], [0, 1]], "J": [[1], [1]], "Cq": [[1], [1, 1]]}},
     ["body", "matrices", "Cq", "matrix"]),
])
def test_ragged_matrices_are_a_422_naming_the_field(client, endpoint, body, loc):
    r = post(client, endpoint, body)
    assert r.status_code == 422, r.text
    problems = r.json()["detail"]
    assert [p["loc"] for p in problems] == [loc], problems
    assert problems[0]["msg"].startswith("rows of different lengths") and problems[0]["type"] == "matrix_shape"


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, '{"a":' * 100_000 + "1" + "}" * 100_000])
@pytest.mark.parametrize("endpoint", ENDPOINTS)
def test_deeply_nested_json_is_a_422(client, endpoint, text):
    r = client.post(f"/api/{endpoint}", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["body"] and "nested too deeply" in problem["msg"] and problem["type"] == "json_invalid"


def test_a_body_that_is_not_utf8_is_a_422(client):
    r = client.post("/api/decompose", content=b'{"preset": "\xff"}', headers={"content-type": "application/json"})
    assert r.status_code == 422 and "UTF-8" in r.json()["detail"][0]["msg"]
    assert client.get("/api/models/no_such_model").status_code == 404  # other HTTP errors as before


@pytest.mark.parametrize("stiffness", ["soft", "mixed"])
@pytest.mark.parametrize("pid", ["bicchi_7_2_two_joint_hand", "bicchi_7_3_three_joint_limb", "two_arm_hug"])
@pytest.mark.parametrize("endpoint", ["decompose", "command", "optimize", "dynamics", "simulate"])
def test_the_smallest_joint_stiffness_is_answered(client, endpoint, stiffness, pid):
    """The documented minimum joint stiffness (1e-12), alone or beside 1e6: a 200 with finite numbers
    (and the decomposition's conditioning warning), where the eigenvalue test of C_s + J C_q J^T used
    to refuse it as "not positive definite".  One exception: the three-joint limb with every joint at
    1e-12 holds the object by its joints alone, and the closed loop's steady state is singular to
    rounding, which /api/simulate reports (a 422 naming the dynamics)."""
    model = copy.deepcopy(MODELS[pid])
    for i, joint in enumerate(model["joints"]):
        joint["stiffness"] = 1e-12 if stiffness == "soft" or i % 2 else 1e6
    r = post(client, endpoint, {"model": model})
    if (endpoint, pid, stiffness) == ("simulate", "bicchi_7_3_three_joint_limb", "soft"):
        assert r.status_code == 422 and r.json()["detail"].startswith("dynamics: the closed loop has no steady state")
        return
    assert r.status_code == 200, r.text
    finite_numbers_only(r.json())
    if endpoint == "decompose":
        assert any(w.startswith("ill-conditioned") for w in r.json()["warnings"])

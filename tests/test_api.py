"""The REST API through real HTTP, against a server the tests start on a free port."""

from __future__ import annotations

import copy
import json
import math
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest

from support import LiveServer
from grasp_explorer.api import ApiSettings
from grasp_explorer.engine import command, decompose, load_model, respond
from grasp_explorer.main import build_app
from grasp_explorer.presets import DEFAULT_MODEL, preset_ids, preset_path

PRESETS = preset_ids()
BASE = json.loads(preset_path("bicchi_7_3_three_joint_limb").read_text())


@pytest.fixture(scope="module")
def client(app_server):
    with httpx.Client(base_url=app_server[1].url, timeout=60) as c:
        yield c


def close(a, b, tol=1e-9):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), atol=tol, rtol=1e-9)


def test_health(client):
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok" and r.json()["presets"] == len(PRESETS)


def test_models_list(client):
    items = client.get("/api/models").json()
    assert [m["id"] for m in items] == PRESETS
    assert sum(m["default"] for m in items) == 1 and next(m for m in items if m["default"])["id"] == DEFAULT_MODEL
    for m in items:
        dec = decompose(load_model(preset_path(m["id"])))
        assert m["dims"] == dec.dims and m["name"] == dec.system.name and m["summary"]


@pytest.mark.parametrize("pid", PRESETS)
def test_model_file(client, pid):
    r = client.get(f"/api/models/{pid}")
    assert r.status_code == 200
    assert r.json() == json.loads(preset_path(pid).read_text())


@pytest.mark.parametrize("path", ["nope", "pyproject", "..%2Fpyproject.toml", "%2e%2e", "..%2F..%2Fetc%2Fpasswd",
                                  "bicchi_7_1_simple_gripper.json", "BICCHI_7_1_SIMPLE_GRIPPER"])
def test_unknown_model_is_404(client, path):
    assert client.get(f"/api/models/{path}").status_code == 404


@pytest.mark.parametrize("pid", PRESETS)
def test_every_preset_decomposes_like_the_engine(client, pid):
    raw = json.loads(preset_path(pid).read_text())
    ref = decompose(load_model(raw))
    want = ref.to_dict()
    for body in ({"model": raw}, {"preset": pid}):
        r = client.post("/api/decompose", json=body)
        assert r.status_code == 200, r.text
        got = r.json()
        assert set(got) == set(want)
        assert got["dims"] == want["dims"] and got["properties"] == want["properties"]
        assert got["layout"] == want["layout"] and got["warnings"] == want["warnings"]
        for key in ("G", "J", "K", "GKR", "A", "E", "P", "t_p"):
            close(got[key], want[key])
    extras = client.post("/api/decompose", json={"preset": pid, "extras": True}).json()["extras"]
    assert extras["rank_G"] == ref.rank_G and extras["E_anchors"] == ref.basis_labels("E")


@pytest.mark.parametrize("pid", PRESETS)
def test_every_preset_commands_like_the_engine(client, pid):
    system = load_model(preset_path(pid))
    dec = decompose(system)
    e, p, t = dec.dims["e"], dec.dims["p"], dec.dims["t"]
    y = np.linspace(-1, 1, e)
    z = np.linspace(0.5, 1.5, p)
    ref = command(system, dec, y, z).to_dict()
    r = client.post("/api/command", json={"preset": pid, "y": y.tolist(), "z": z.tolist()})
    assert r.status_code == 200, r.text
    got = r.json()
    for key in ("t", "dq", "du", "tau", "dq_actual", "dt", "y", "z", "wrench"):
        close(got[key], ref[key])
    # active_force: orthogonally projected onto R(E); the part outside is reported.
    preload = dec.P @ np.ones(p) if p else np.zeros(t)
    outside = preload - dec.E @ (dec.E.T @ preload)
    r = client.post("/api/command", json={"preset": pid, "active_force": (dec.E @ y + outside).tolist()})
    assert r.status_code == 200, r.text
    got = r.json()
    close(got["y"], y, 1e-9)
    close(got["active_force_residual"], outside, 1e-9)
    assert any(w.startswith("projected") for w in got["warnings"]) == bool(p)
    # dq: the forward map.
    dq = np.linspace(-0.01, 0.02, dec.dims["q"])
    r = client.post("/api/command", json={"preset": pid, "dq": dq.tolist()})
    assert r.status_code == 200, r.text
    ref = respond(system, dq, decomposition=dec).to_dict()
    for key in ("t", "du", "dt", "y", "dq_actual"):
        close(r.json()[key], ref[key])


def test_raw_matrices(client):
    s = load_model(BASE)
    body = {"matrices": {"G": s.G.tolist(), "J": s.J.tolist(), "Cs": s.Cs.tolist(), "Cq": np.diag(s.Cq).tolist()},
            "load": {"wrench": s.wrench.tolist()}}
    r = client.post("/api/decompose", json=body)
    assert r.status_code == 200, r.text
    close(r.json()["t_p"], decompose(s).t_p)
    assert client.post("/api/command", json={**body, "y": [1.0, 0.0]}).status_code == 200


def test_validate(client):
    r = client.post("/api/validate", json={"model": BASE})
    assert r.status_code == 200 and r.json()["valid"] and r.json()["dims"]["e"] == 2
    bad = copy.deepcopy(BASE)
    bad["contacts"][0]["link"] = "nowhere"
    bad["joints"][1]["axis"] = [0, 0, 0]
    bad["contacts"][2]["normal"] = [0, 0, 0]
    r = client.post("/api/validate", json={"model": bad})
    assert r.status_code == 200 and not r.json()["valid"]
    locs = {tuple(e["loc"]) for e in r.json()["errors"]}
    assert locs == {("model", "contacts", 0, "link"), ("model", "joints", 1, "axis"), ("model", "contacts", 2, "normal")}
    bad = copy.deepcopy(BASE)
    bad["joints"][0]["stiffness"] = -1
    bad["contacts"][1]["position"] = [1, 2]
    locs = {tuple(e["loc"]) for e in client.post("/api/validate", json={"model": bad}).json()["errors"]}
    assert locs == {("model", "joints", 0, "stiffness"), ("model", "contacts", 1, "position")}
    # A bare model (no "model" wrapper) and a singular stiffness.
    r = client.post("/api/validate", json=dict(BASE, structural_compliance=np.zeros((12, 12)).tolist()))
    assert not r.json()["valid"] and r.json()["errors"][0]["loc"] == ["structural_compliance"]
    assert client.post("/api/validate", json={"model": "models/x.json"}).json()["errors"][0]["loc"] == ["model"]


def edited(**changes):
    m = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = m
        keys = [int(k) if k.isdigit() else k for k in path.split("__")]
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return m


BAD_MODELS = [
    (edited(contacts__1__position=[0.0, math.inf, 1.0]), ["body", "model", "contacts", 1, "position", 1]),
    (edited(contacts__2__normal=[0, 0, 0]), ["body", "model", "contacts", 2, "normal"]),
    (edited(contacts__0__link="lnk"), ["body", "model", "contacts", 0, "link"]),
    (edited(contacts__2__name="c1"), ["body", "model", "contacts", 2, "name"]),
    (edited(joints__0__parent="link2"), ["body", "model", "joints", 0, "parent"]),
    (edited(contacts=[]), ["body", "model", "contacts"]),
    (edited(joints__1__stiffness=0), ["body", "model", "joints", 1, "stiffness"]),
    (edited(contacts__0__compliance__force=-0.1), ["body", "model", "contacts", 0, "compliance", "force"]),
    (edited(structural_compliance=np.eye(11).tolist()), ["body", "model", "structural_compliance"]),
    (edited(contacts=[dict(BASE["contacts"][0], name=f"c{i}") for i in range(201)]), ["body", "model", "contacts"]),
    (edited(joints__0__type="ball"), ["body", "model", "joints", 0, "type"]),
    (edited(contacts__0__typo=1), ["body", "model", "contacts", 0, "typo"]),
]


@pytest.mark.parametrize("model,loc", BAD_MODELS, ids=[str(i) for i in range(len(BAD_MODELS))])
def test_bad_models_are_422_naming_the_field(client, model, loc):
    for endpoint, extra in (("/api/decompose", {}), ("/api/command", {"y": [0, 0]})):
        r = client.post(endpoint, content=json.dumps({"model": model, **extra}), headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        assert loc in [e["loc"] for e in r.json()["detail"]], r.json()


def test_nan_in_the_body(client):
    text = json.dumps({"model": BASE}).replace("[0.0, 1.0, 0.0]", "[0.0, NaN, 0.0]", 1)
    r = client.post("/api/decompose", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert any(e["loc"][:4] == ["body", "model", "contacts", 0] for e in r.json()["detail"])


def test_singular_stiffness_is_422_with_a_plain_message(client):
    r = client.post("/api/decompose", json={"model": edited(structural_compliance=np.zeros((12, 12)).tolist())})
    assert r.status_code == 422
    assert isinstance(r.json()["detail"], str) and "singular" in r.json()["detail"]
    r = client.post("/api/decompose", json={"matrices": {"G": np.eye(6, 12).tolist(), "K": np.zeros((12, 12)).tolist()}})
    assert r.status_code == 422 and "matrices.K" in r.json()["detail"]


@pytest.mark.parametrize("body,loc", [
    ({"preset": "bicchi_7_3_three_joint_limb", "y": [1.0]}, ["body", "y"]),
    ({"preset": "bicchi_7_3_three_joint_limb", "y": [1.0, 2.0], "z": [1]}, ["body", "z"]),
    ({"preset": "bicchi_7_3_three_joint_limb", "y": [1.0, 2.0], "wrench": [1]}, ["body", "wrench"]),
    ({"preset": "bicchi_7_3_three_joint_limb", "dq": [1.0]}, ["body", "dq"]),
    ({"preset": "bicchi_7_3_three_joint_limb", "active_force": [1.0]}, ["body", "active_force"]),
    ({"preset": "bicchi_7_3_three_joint_limb", "y": [1, 2], "dq": [1, 2, 3]}, ["body"]),
    ({"preset": "bicchi_7_3_three_joint_limb", "y": [1e300, 0]}, ["body", "y", 0]),
    ({"preset": "no_such_preset"}, ["body", "preset"]),
    ({"preset": "../etc/passwd"}, ["body", "preset"]),
    ({}, ["body"]),
    ({"model": BASE, "preset": "bicchi_7_3_three_joint_limb"}, ["body"]),
    ({"model": BASE, "load": {"wrench": [0] * 6}}, ["body", "load"]),
    ({"model": "/etc/passwd"}, ["body", "model"]),
    ({"matrices": {"G": [[1, 2], [3]], "K": [[1]]}}, ["body", "matrices", "G"]),
])
def test_bad_command_arguments(client, body, loc):
    r = client.post("/api/command", json=body)
    assert r.status_code == 422, r.text
    assert loc in [e["loc"] for e in r.json()["detail"]], r.json()


def test_malformed_json_is_422(client):
    r = client.post("/api/decompose", content="{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"][0] == "body"


def test_body_over_the_limit_is_413(client):
    big = json.dumps({"model": BASE, "pad": "x" * (1 << 20)})
    r = client.post("/api/decompose", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413
    # Without a Content-Length (chunked), counted as it arrives.
    chunks = (big[i:i + 65536].encode() for i in range(0, len(big), 65536))
    r = client.post("/api/decompose", content=chunks, headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert client.get("/api/health").status_code == 200


def test_limits_are_configurable():
    settings = ApiSettings(max_body_bytes=1000)  # a §7 model is about 2 kB; a preset id is 50 bytes
    with LiveServer(build_app(settings)) as srv, httpx.Client(base_url=srv.url) as c:
        assert c.post("/api/decompose", json={"model": BASE}).status_code == 413
        assert c.post("/api/decompose", json={"preset": "bicchi_7_3_three_joint_limb"}).status_code == 200


def test_concurrent_clients_get_their_own_answers(client, app_server):
    jobs = [(pid, k) for pid in PRESETS for k in range(3)]

    def one(job):
        pid, k = job
        dec = decompose(load_model(preset_path(pid)))
        y = (k + 1) * np.ones(dec.dims["e"])
        with httpx.Client(base_url=app_server[1].url, timeout=60) as c:
            got = c.post("/api/command", json={"preset": pid, "y": y.tolist()}).json()
        return got, command(dec.system, dec, y).to_dict()

    with ThreadPoolExecutor(max_workers=16) as pool:
        for got, want in pool.map(one, jobs):
            close(got["t"], want["t"])
            close(got["dq"], want["dq"])


def test_openapi_has_the_presets_as_examples(client):
    spec = client.get("/openapi.json").json()
    body = spec["paths"]["/api/decompose"]["post"]["requestBody"]["content"]["application/json"]
    assert set(body["examples"]) == set(PRESETS)
    assert client.get("/docs").status_code == 200


@pytest.mark.parametrize("pid", PRESETS)
def test_every_preset_optimizes_like_the_engine(client, pid):
    from grasp_explorer.engine.optimize import optimize

    system = load_model(preset_path(pid))
    dec = decompose(system)
    for objective, cone in (("torque", "pyramid"), ("max_margin", "exact")):
        ref = optimize(system, dec, objective=objective, cone=cone)
        r = client.post("/api/optimize", json={"preset": pid, "objective": objective, "cone": cone, "compare": True})
        assert r.status_code == 200, r.text
        got = r.json()
        assert got["feasible"] == ref.feasible and got["objective"] == objective
        close(got["y"], ref.y, 1e-6)
        close(got["t"], ref.t, 1e-6)
        assert [c["contact"] for c in got["contacts"]] == [c["contact"] for c in ref.contacts]
        assert set(got["quality"]) >= {"sigma_min_G", "isotropy_G", "ferrari_canny_epsilon", "friction_margin"}
        assert got["over_A"]["space"] == "A" and isinstance(got["over_A"]["realisable"], bool)


@pytest.mark.parametrize("body,loc", [
    ({"preset": "kerr_roth_7_5", "objective": "fastest"}, ["body", "objective"]),
    ({"preset": "kerr_roth_7_5", "facets": 2}, ["body", "facets"]),
    ({"preset": "kerr_roth_7_5", "f_min": -1}, ["body", "f_min"]),
    ({"preset": "kerr_roth_7_5", "f_min": 5, "f_max": 1}, ["body", "f_max"]),
    ({"preset": "kerr_roth_7_5", "cone": "exact", "solver": "quadprog"}, ["body", "solver"]),
    ({"preset": "kerr_roth_7_5", "z": [1, 2, 3]}, ["body", "z"]),
    ({"preset": "kerr_roth_7_5", "W": [[1.0]]}, ["body", "W"]),
    ({"matrices": {"G": [[1, 0], [0, 1]], "K": [[1, 0], [0, 1]]}}, ["body", "matrices"]),
])
def test_bad_optimize_arguments(client, body, loc):
    r = client.post("/api/optimize", json=body)
    assert r.status_code == 422, r.text
    assert loc in [e["loc"] for e in r.json()["detail"]], r.json()


def test_infeasible_grasp_is_a_result(client):
    m = json.loads(preset_path("bicchi_7_1_simple_gripper").read_text())
    for c in m["contacts"]:
        c["friction"] = 0.05
    r = client.post("/api/optimize", json={"model": m})
    assert r.status_code == 200
    got = r.json()
    assert got["feasible"] is False and got["violated"]
    assert any(w.startswith("infeasible") for w in got["warnings"])


@pytest.mark.parametrize("pid", PRESETS)
def test_dynamics_and_simulate_like_the_engine(client, pid):
    from grasp_explorer.engine.dynamics import dynamic_model, reproducible, step_response

    system = load_model(preset_path(pid))
    r = client.post("/api/dynamics", json={"preset": pid})
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["closed_loop_asymptotically_stable"] and got["lemma_1"]["predicts_asymptotic_stability"]
    assert got["checks"]["count"]["holds"] and got["checks"]["Z_C0_full_row_rank"]
    rp = reproducible(dynamic_model(system))
    close(got["F_hr"], rp.F_hr)
    dq = np.full(system.J.shape[1], 0.01)
    r = client.post("/api/simulate", json={"preset": pid, "dq": dq.tolist(), "horizon": 2.0, "samples": 20})
    assert r.status_code == 200, r.text
    ref = step_response(dynamic_model(system), dq, None, 2.0, 20)
    close(r.json()["t"], ref.t, 1e-9)
    close(r.json()["final"]["t"], respond(system, dq).t, 1e-7)


@pytest.mark.parametrize("body,loc", [
    ({"preset": "kerr_roth_7_5", "samples": 1}, ["body", "samples"]),
    ({"preset": "kerr_roth_7_5", "samples": 100000}, ["body", "samples"]),
    ({"preset": "kerr_roth_7_5", "horizon": 0}, ["body", "horizon"]),
    ({"preset": "kerr_roth_7_5", "horizon": 1e9}, ["body", "horizon"]),
    ({"preset": "kerr_roth_7_5", "dq": [1.0]}, ["body", "dq"]),
    ({"preset": "kerr_roth_7_5", "y": [1.0], "dq": [0] * 6}, ["body"]),
    ({"matrices": {"G": [[1, 0], [0, 1]], "K": [[1, 0], [0, 1]]}}, ["body", "matrices", "G"]),
])
def test_bad_simulate_arguments(client, body, loc):
    r = client.post("/api/simulate", json=body)
    assert r.status_code == 422, r.text
    assert loc in [e["loc"] for e in r.json()["detail"]], r.json()


ZERO_NORMAL = {"loc": ["body", "model", "contacts", 2, "normal"], "msg": "a contact normal must not be zero",
               "type": "value_error.zero_vector"}


@pytest.mark.parametrize("endpoint,inside,loc", [
    ("/api/decompose", {"preset": "no_such_preset"}, ["body", "preset"]),
    ("/api/command", {"preset": "bicchi_7_3_three_joint_limb", "y": [1.0]}, ["body", "y"]),
    ("/api/optimize", {"preset": "kerr_roth_7_5", "z": [1, 2, 3]}, ["body", "z"]),
    ("/api/dynamics", {"matrices": {"G": [[1, 0], [0, 1]], "K": [[1, 0], [0, 1]]}}, ["body", "matrices", "G"]),
    ("/api/simulate", {"preset": "kerr_roth_7_5", "dq": [1.0]}, ["body", "dq"]),
])
def test_model_errors_in_every_analysis_route_are_422_naming_the_field(client, endpoint, inside, loc):
    """A ModelError, whether raised resolving the system or by the engine inside the route, is a 422
    listing problems {loc, msg, type} with the field under "body"."""
    r = client.post(endpoint, json={"model": edited(contacts__2__normal=[0, 0, 0])})
    assert r.status_code == 422 and r.json() == {"detail": [ZERO_NORMAL]}, r.text
    r = client.post(endpoint, json=inside)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert all(list(e) == ["loc", "msg", "type"] and isinstance(e["msg"], str) for e in detail), detail
    assert loc in [e["loc"] for e in detail], detail


def test_a_404_echoes_only_a_short_prefix_of_the_id(client):
    long_id = "x" * 60_000
    r = client.get(f"/api/models/{long_id}")
    assert r.status_code == 404
    detail = r.json()["detail"]
    assert "x" * 64 in detail and "x" * 65 not in detail and len(r.content) < 300, len(r.content)
    assert "'nope'" in client.get("/api/models/nope").json()["detail"]  # a short id is echoed whole

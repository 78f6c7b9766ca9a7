"""The robots over HTTP (issue 25): ``GET /api/robots``, ``POST /api/robots/pose``, ``POST /api/robots/inspect``,
and robot models on the analysis endpoints.  Every bad input is a 422 naming the element (or a 413),
and an upload leaves no file behind."""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np
import pytest
from fastapi.testclient import TestClient

from grasp_explorer.api import ApiSettings, create_app
from grasp_explorer.engine import decompose, load_model
from grasp_explorer.engine import robot_package as rp
from grasp_explorer.engine.robot import shipped_robots
from grasp_explorer.engine.urdf import parse_cached
from grasp_explorer.presets import models_dir, preset_path, read_preset
from support.robot_files import BASE_MESH, UPPER_MESH, arm_urdf, arm_zip, make_zip, shipped_zip, stl

ROBOT_PRESETS = ["allegro_fingertip_sphere", "allegro_power_cylinder", "human_hug_box"]
#: A small upload limit for the 413 (the default, 16 MiB, is not worth sending).
UPLOAD_LIMIT = 8 << 20
ZIP = {"content-type": "application/zip"}
XML = {"content-type": "application/xml"}
GOOD = {"r/robot.urdf": b"<robot name='r'><link name='a'/></robot>"}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """The server's temporary folder (where uploads are unpacked), empty after every test."""
    folder = tmp_path_factory.mktemp("server-tmp")
    saved = tempfile.tempdir
    tempfile.tempdir = str(folder)
    yield folder
    tempfile.tempdir = saved


@pytest.fixture(scope="module")
def client(workdir):
    app = create_app(ApiSettings(max_robot_upload_bytes=UPLOAD_LIMIT, worker_processes=1, max_heavy=1))
    with TestClient(app) as c:
        yield c


@pytest.fixture(autouse=True)
def nothing_left(workdir):
    yield
    left = [p.name for p in workdir.iterdir() if not p.name.startswith("pymp-")]  # (multiprocessing's own)
    assert left == [], "an upload left files in the server's temporary folder"


def problem_of(r, status: int = 422) -> dict:
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, list) and detail, detail
    return detail[0]


# ------------------------------------------------------------------ GET /api/robots
def test_the_shipped_robots_are_listed_with_their_joints_and_limits(client):
    robots = client.get("/api/robots").json()
    assert {r["urdf"] for r in robots} == {"robots/allegro_hand_description/urdf/allegro_right_hand.urdf",
                                          "robots/human_description/robots/human.urdf"}
    for r in robots:
        assert (models_dir() / r["urdf"]).is_file() and (models_dir() / r["license"]).is_file()
        tree = parse_cached((models_dir() / r["urdf"]).read_text())
        assert [link["name"] for link in r["links"]] == list(tree.links)
        assert [j["name"] for j in r["joints"]] == [j.name for j in tree.joints]
        for j in r["joints"]:
            if j["type"] == "revolute":
                lo, hi = j["limits"]
                assert lo <= hi and (lo, hi) == (tree.joint(j["name"]).lower, tree.joint(j["name"]).upper)
        assert r["actuated"] == [j.name for j in tree.moving_joints if j.mimic is None]
    assert robots == json.loads(json.dumps(shipped_robots()))  # as the engine lists them


# ------------------------------------------------------------------ POST /api/robots/pose and the analyses
@pytest.mark.parametrize("pid", ROBOT_PRESETS)
def test_pose_gives_the_links_the_contacts_and_the_columns_of_J(client, pid):
    model = read_preset(pid)
    r = client.post("/api/robots/pose", json={"model": model})
    assert r.status_code == 200, r.text
    pose = r.json()
    dec = client.post("/api/decompose", json={"model": model}).json()
    assert len(pose["joints"]) == len(dec["J"][0]) == dec["dims"]["q"]
    expected = model["robot"].get("actuated")
    if expected is not None:  # the actuated joints, in the order the URDF lists them
        tree = parse_cached((models_dir() / model["robot"]["urdf"]).read_text())
        assert pose["joints"] == [j.name for j in tree.moving_joints if j.name in set(expected)]
    assert [c["name"] for c in pose["contacts"]] == [c["name"] for c in model["contacts"]]
    for c, doc in zip(pose["contacts"], model["contacts"]):
        assert c["link"] == doc["link"] and c["link"] in pose["links"]
        assert np.allclose(c["position"], doc["position"], rtol=0, atol=1e-12 * np.abs(doc["position"]).max())
        n = np.asarray(doc["normal"], float)
        assert np.allclose(c["normal"], n / np.linalg.norm(n), atol=1e-12)
    for frame in pose["links"].values():
        assert abs(np.linalg.norm(frame["wxyz"]) - 1) < 1e-12 and frame["wxyz"][0] >= 0
    base = pose["links"][parse_cached(_urdf_text(model)).root]
    assert np.allclose(base["position"], model["robot"]["base"]["position"], atol=1e-9)


def _urdf_text(model: dict) -> str:
    return (models_dir() / model["robot"]["urdf"]).read_text()


@pytest.mark.parametrize("pid", ROBOT_PRESETS)
def test_decompose_of_a_robot_model_gives_J_and_the_layout_in_world_axes(client, pid):
    model = read_preset(pid)
    dec = client.post("/api/decompose", json={"model": model}).json()
    engine = decompose(load_model(preset_path(pid)))
    t, q = engine.dims["t"], engine.dims["q"]
    assert np.asarray(dec["J"]).shape == (t, q) and dec["dims"] == engine.dims
    scale = np.abs(engine.system.J).max()
    assert np.allclose(dec["J"], engine.system.J, rtol=0, atol=1e-12 * scale)
    forces = [e for e in dec["layout"] if e["kind"] == "force"]
    for c in model["contacts"]:
        mine = [e["component"] for e in forces if e["contact"] == c["name"]]
        assert mine == ["fx", "fy", "fz"], (c["name"], mine)


@pytest.mark.parametrize("endpoint,extra", [("command", {}), ("optimize", {}), ("dynamics", {}),
                                            ("simulate", {"samples": 20}), ("validate", {})])
@pytest.mark.parametrize("pid", ROBOT_PRESETS[:2])
def test_robot_models_work_on_every_analysis(client, endpoint, extra, pid):
    r = client.post(f"/api/{endpoint}", json={"model": read_preset(pid), **extra})
    assert r.status_code == 200, r.text
    if endpoint == "validate":
        assert r.json()["valid"], r.json()


def test_pose_of_a_model_without_a_robot_or_with_unknown_names_names_the_field(client):
    r = client.post("/api/robots/pose", json={"model": read_preset("bicchi_7_1_simple_gripper")})
    assert problem_of(r)["loc"] == ["body", "model", "robot"]
    model = read_preset("allegro_fingertip_sphere")
    model["robot"]["configuration"]["joint_99"] = 0.1
    p = problem_of(client.post("/api/robots/pose", json={"model": model}))
    assert p["loc"] == ["body", "model", "robot", "configuration", "joint_99"] and "unknown joint" in p["msg"]
    model = read_preset("allegro_fingertip_sphere")
    model["contacts"][0]["link"] = "no_such_link"
    p = problem_of(client.post("/api/robots/pose", json={"model": model}))
    assert p["loc"] == ["body", "model", "contacts", 0, "link"] and "no_such_link" in p["msg"]


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
@pytest.mark.parametrize("endpoint", ["robots/pose", "decompose"])
def test_a_configuration_value_that_is_not_finite_is_a_422_naming_the_joint(client, literal, endpoint):
    """JSON has no NaN; Python's decoder reads the literals NaN and Infinity (and 1e999 as inf): refused."""
    model = read_preset("allegro_fingertip_sphere")
    model["robot"]["configuration"]["joint_1.0"] = "@"
    text = json.dumps({"model": model}).replace('"@"', literal)
    r = client.post(f"/api/{endpoint}", content=text, headers={"content-type": "application/json"})
    p = problem_of(r)
    assert p["loc"] == ["body", "model", "robot", "configuration", "joint_1.0"] and "finite" in p["msg"], p


# ------------------------------------------------------------------ POST /api/robots/inspect
def test_inspect_reads_a_zip_of_a_shipped_robot(client):
    r = client.post("/api/robots/inspect?name=allegro.zip", content=shipped_zip("allegro_hand_description"),
                    headers=ZIP)
    assert r.status_code == 200, r.text
    doc = r.json()
    shipped = next(x for x in client.get("/api/robots").json() if "allegro" in x["urdf"])
    assert doc["summary"]["actuated"] == shipped["actuated"] and doc["warnings"] == []
    assert len(doc["summary"]["meshes"]) == 11 and doc["summary"]["triangles"] == sum(
        m["triangles"] for m in doc["summary"]["meshes"])
    limits = {j["name"]: j["limits"] for j in shipped["joints"] if j["type"] != "fixed"}
    for name, value in doc["robot"]["configuration"].items():  # 0 clipped to the joint's limits
        lo, hi = limits[name]
        assert value == min(max(0.0, lo), hi)
    assert doc["robot"]["configuration"]["joint_12.0"] == limits["joint_12.0"][0] > 0


def test_the_section_inspect_gives_decomposes_once_it_has_a_contact(client):
    doc = client.post("/api/robots/inspect", content=arm_zip(), headers=ZIP).json()
    model = {"version": 1, "units": {"length": "mm", "force": "N"}, "robot": doc["robot"],
             "contacts": [{"name": "c", "link": "tip", "position": [0, 0, 400], "normal": [0, 0, -1],
                           "model": "hard_finger", "compliance": {"force": 0.01}}]}
    dec = client.post("/api/decompose", json={"model": model})
    assert dec.status_code == 200 and dec.json()["dims"]["q"] == 2, dec.text
    assert client.post("/api/robots/pose", json={"model": model}).json()["joints"] == ["shoulder", "slide"]


def test_inspect_reads_a_bare_urdf_and_warns_of_its_meshes(client):
    r = client.post("/api/robots/inspect", content=arm_urdf().encode(), headers=XML)
    assert r.status_code == 200, r.text
    assert r.json()["summary"]["meshes"] == [] and "2 mesh files" in r.json()["warnings"][0]


BAD = {
    "malformed XML": (b"<robot name='x'><link name='a'></robot>", XML, ["robot", "urdf"], "malformed XML"),
    "DTD": (b"<!DOCTYPE robot [<!ENTITY x SYSTEM 'file:///etc/passwd'>]><robot name='&x;'/>", XML,
            ["robot", "urdf"], "DTD"),
    "unknown link": (b"<robot name='x'><link name='a'/><joint name='j' type='fixed'><parent link='a'/>"
                     b"<child link='b'/></joint></robot>", XML, ["robot", "urdf"], "joint 'j': unknown child link 'b'"),
    "cycle": (b"<robot name='x'><link name='a'/><link name='b'/><joint name='j1' type='fixed'><parent link='a'/>"
              b"<child link='b'/></joint><joint name='j2' type='fixed'><parent link='b'/><child link='a'/></joint>"
              b"</robot>", XML, ["robot", "urdf"], "cycle"),
    "missing mesh": (make_zip({"a/urdf/arm.urdf": arm_urdf().encode(), "a/meshes/base.stl": stl()}), ZIP,
                     ["robot", "urdf"], "link 'upper'"),
    "dot-dot": (make_zip({**GOOD, "../evil.txt": b"x"}), ZIP, ["robot", "zip", "../evil.txt"], "'..'"),
    "absolute": (make_zip({**GOOD, "/etc/evil.txt": b"x"}), ZIP, ["robot", "zip", "/etc/evil.txt"], "absolute"),
    "symlink": (make_zip(GOOD, symlinks={"r/l.stl": "/etc/passwd"}), ZIP, ["robot", "zip", "r/l.stl"], "symbolic link"),
    "bomb": (make_zip({**GOOD, "r/bomb.stl": bytes(rp.MAX_MEMBER_BYTES - 1)}), ZIP, ["robot", "zip", "r/bomb.stl"],
             "expands"),
    "file count": (make_zip({**GOOD, **{f"r/{i}": b"" for i in range(rp.MAX_MEMBERS)}}), ZIP, ["robot", "zip"],
                   "files, more than"),
    "not a zip": (b"PK\x03\x04nonsense", ZIP, ["robot", "zip"], "not a zip file"),
    "no urdf": (make_zip({"r/readme.txt": b"hi"}), ZIP, ["robot", "zip"], "no .urdf"),
    "empty": (b"", XML, ["robot", "upload"], "empty"),
    "json": (b"{}", {"content-type": "application/json"}, ["robot", "upload"], "application/xml"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_inspect_refuses_bad_input_naming_the_element(client, case):
    data, headers, loc, says = BAD[case]
    p = problem_of(client.post("/api/robots/inspect?name=up.zip", content=data, headers=headers))
    assert p["loc"] == ["body", *loc] and says in p["msg"], p


def test_a_mesh_too_large_is_a_422_naming_the_file(client):
    big = stl(subdivisions=7)  # 327,680 triangles: over MAX_MESH_TRIANGLES, its count read from the header
    assert rp.MAX_MESH_TRIANGLES < 327_680
    data = arm_zip(**{"arm_description/meshes/upper.stl": big})
    assert len(data) < UPLOAD_LIMIT
    p = problem_of(client.post("/api/robots/inspect", content=data, headers=ZIP))
    assert p["loc"] == ["body", "robot", "meshes", UPPER_MESH] and "327,680 triangles" in p["msg"], p
    assert "link 'upper'" in p["msg"]


def test_an_upload_over_its_limit_is_a_413_and_other_bodies_keep_theirs(client):
    r = client.post("/api/robots/inspect", content=b"x" * (UPLOAD_LIMIT + 1), headers=XML)
    assert r.status_code == 413 and str(UPLOAD_LIMIT) in r.json()["detail"]
    ok = client.post("/api/robots/inspect", content=arm_zip(**{"arm_description/pad.bin": os.urandom(2 << 20)}),
                     headers=ZIP)
    assert ok.status_code == 200, ok.text  # over 1 MiB (max_body_bytes), under the upload limit
    r = client.post("/api/decompose", content=b" " * ((1 << 20) + 1), headers={"content-type": "application/json"})
    assert r.status_code == 413  # the other routes keep max_body_bytes


def test_a_name_with_a_path_is_refused(client):
    p = problem_of(client.post("/api/robots/inspect?name=../x.zip", content=arm_zip(), headers=ZIP))
    assert p["loc"] == ["body", "robot", "name"]


def test_an_upload_is_heavy_work_and_one_stopped_at_the_deadline_leaves_no_file(workdir):
    """Reading an upload is admitted as heavy work (a worker, a slot, the deadline); past the deadline the
    worker is killed mid-read, and the server still removes the folder it was unpacking into."""
    app = create_app(ApiSettings(deadline_seconds=0.02, worker_processes=1, max_heavy=1))
    from grasp_explorer.api.routes.robots import ROBOT_UPLOAD_PATH

    assert app.state.bounds.heavy_json(ROBOT_UPLOAD_PATH, None)
    with TestClient(app) as c:
        c.post("/api/robots/inspect", content=arm_zip(), headers=ZIP)  # starts the worker (not timed)
        r = c.post("/api/robots/inspect", content=shipped_zip("human_description"), headers=ZIP)
        assert r.status_code == 504 and "fewer or smaller meshes" in r.json()["detail"], r.text


def test_pose_in_a_worker_answers_as_in_the_server(client):
    """A large model's pose is computed in a worker (here every one: in_process_components=0), the same."""
    model = read_preset("human_hug_box")
    here = client.post("/api/robots/pose", json={"model": model}).json()
    with TestClient(create_app(ApiSettings(in_process_components=0, worker_processes=1, max_heavy=1))) as c:
        assert c.post("/api/robots/pose", json={"model": model}).json() == here
        model["robot"]["configuration"]["nope"] = 1.0
        p = problem_of(c.post("/api/robots/pose", json={"model": model}))
        assert p["loc"] == ["body", "model", "robot", "configuration", "nope"]


def test_random_configurations_are_answered_or_named_never_a_crash(client):
    """Hypothesis: any configuration (known and unknown joints, any JSON number, NaN and infinities as the
    decoder reads them) is a 200 of finite numbers or a 422 naming robot.configuration."""
    from hypothesis import HealthCheck, given, settings, strategies as st

    base = read_preset("allegro_fingertip_sphere")
    names = st.sampled_from(sorted(base["robot"]["configuration"]) + ["joint_3.0_tip", "nope", ""])
    values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30))

    @given(config=st.dictionaries(names, values, max_size=6))
    @settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
    def check(config):
        model = json.loads(json.dumps(base))
        model["robot"]["configuration"].update(config)
        r = client.post("/api/robots/pose", content=json.dumps({"model": model}, allow_nan=True),
                        headers={"content-type": "application/json"})
        assert r.status_code in (200, 422), r.text
        if r.status_code == 200:
            frames = r.json()["links"].values()
            assert all(np.isfinite(f["position"]).all() and np.isfinite(f["wxyz"]).all() for f in frames)
        else:
            assert all(p["loc"][:4] == ["body", "model", "robot", "configuration"] for p in r.json()["detail"]), r.text

    check()

"""Bringing a robot in (issue 25): an uploaded URDF or a zip of one with its meshes, read within limits
(grasp_explorer.engine.robot_package), through the explorer's upload (the Build tab, offline) and
``grasp-explorer robot``.  Every bad input is refused naming the element, and no file is left behind."""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from grasp_explorer import cli
from grasp_explorer.engine import ModelError, decompose, load_model
from grasp_explorer.engine import robot_package as rp
from grasp_explorer.engine.robot import shipped_robots
from grasp_explorer.engine.urdf import MAX_URDF_BYTES, parse_cached
from grasp_explorer.presets import preset_path
from grasp_explorer.frontend.uploads import UploadGuard, is_robot_file, read_model_upload, uploaded_meshes
from support.robot_files import (BASE_MESH, ROBOTS, UPPER_MESH, arm_urdf, arm_zip, make_zip, shipped_zip, stl,
                                 stl_triangles)


@pytest.fixture
def tmpdir_watched(tmp_path, monkeypatch):
    """The system's temporary folder, made a fresh empty one: the test checks it is empty afterwards."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    yield folder
    assert list(folder.iterdir()) == [], "a robot upload left files in the temporary folder"


def refusal(data: bytes, name: str) -> dict:
    """The one problem reading ``data`` raises (a ModelError)."""
    with pytest.raises(ModelError) as err:
        rp.read_robot_package(data, name)
    assert len(err.value.errors) >= 1
    problem = err.value.errors[0]
    assert problem["loc"][0] == "robot", problem
    return problem


# ------------------------------------------------------------------ what a good upload gives
def test_a_zipped_package_is_read_into_memory(tmpdir_watched):
    package = rp.read_robot_package(arm_zip(), "arm.zip")
    assert package.urdf_name == "arm_description/urdf/arm.urdf"
    assert package.urdf_xml == arm_urdf()
    assert package.tree.folder is None  # as a model's urdf_xml is parsed: no file behind it
    assert sorted(package.meshes) == sorted([BASE_MESH, UPPER_MESH])
    for name, extent in ((BASE_MESH, 0.05), (UPPER_MESH, 0.02)):
        mesh = package.mesh(name)
        assert isinstance(mesh, trimesh.Trimesh)
        assert np.allclose(mesh.extents, extent, rtol=1e-6)  # the file's own mesh, unscaled
    assert package.mesh("meshes/other.stl") is None
    assert package.triangles == 24  # two boxes of 12
    summary = package.summary
    assert summary["actuated"] == ["shoulder", "slide"]
    assert {m["filename"]: m["triangles"] for m in summary["meshes"]} == {BASE_MESH: 12, UPPER_MESH: 12}


def test_the_robot_section_starts_at_zero_clipped_to_the_limits_and_decomposes():
    package = rp.read_robot_package(arm_zip(), "arm.zip")
    section = package.robot_section()
    # shoulder's range [0.2, 1.5] excludes 0: it starts at its lower limit; the slide's holds 0.
    assert section["configuration"] == {"shoulder": 0.2, "slide": 0.0}
    assert section["stiffness"] == {"default": rp.DEFAULT_STIFFNESS} and section["urdf_xml"] == package.urdf_xml
    model = {"version": 1, "units": {"length": "mm", "force": "N"}, "robot": section,
             "contacts": [{"name": "c", "link": "tip", "position": [0, 0, 400], "normal": [0, 0, -1],
                           "model": "hard_finger", "compliance": {"force": 0.01}}]}
    dec = decompose(load_model(model))
    assert dec.dims["q"] == 2 and dec.dims["t"] == 3


@pytest.mark.parametrize("folder,urdf", [("allegro_hand_description", "allegro_hand_description/urdf/allegro_right_hand.urdf"),
                                         ("human_description", "human_description/robots/human.urdf")])
def test_the_shipped_robots_zipped_are_read_as_shipped(tmpdir_watched, folder, urdf):
    package = rp.read_robot_package(shipped_zip(folder), f"{folder}.zip")
    assert package.urdf_name == urdf
    shipped = next(r for r in shipped_robots() if r["urdf"] == f"robots/{urdf}")
    assert package.summary["actuated"] == shipped["actuated"]
    assert [j["name"] for j in package.summary["joints"]] == [j["name"] for j in shipped["joints"]]
    # Every mesh the URDF names is read, each as many triangles as its STL declares.
    named = {v.filename for v in package.tree.visuals if v.kind == "mesh"}
    assert set(package.meshes) == named
    for filename, mesh in package.meshes.items():
        data = (ROBOTS / folder / "meshes" / Path(filename).name).read_bytes()
        assert len(mesh.faces) == stl_triangles(data), filename


def test_a_bare_urdf_is_read_without_its_meshes_and_says_so():
    package = rp.read_robot_package(arm_urdf().encode(), "arm.urdf")
    assert package.meshes == {} and package.summary["actuated"] == ["shoulder", "slide"]
    assert len(package.warnings) == 1 and "2 mesh files" in package.warnings[0] and ".zip" in package.warnings[0]


def test_several_urdfs_the_shallowest_one_or_a_message_listing_them():
    two_deep = arm_zip(**{"arm_description/urdf/extra/other.urdf": b"<robot name='x'/>"})
    assert rp.read_robot_package(two_deep, "arm.zip").urdf_name == "arm_description/urdf/arm.urdf"
    same_depth = arm_zip(**{"arm_description/urdf/left.urdf": arm_urdf().encode()})
    problem = refusal(same_depth, "arm.zip")
    assert "arm_description/urdf/arm.urdf" in problem["msg"] and "arm_description/urdf/left.urdf" in problem["msg"]


# ------------------------------------------------------------------ every bad URDF names its element
BAD_URDFS = {
    "malformed XML": (b"<robot name='x'><link name='a'></robot>", "malformed XML"),
    "DTD": (b"<?xml version='1.0'?><!DOCTYPE robot [<!ENTITY x SYSTEM 'file:///etc/passwd'>]>"
            b"<robot name='x'><link name='&x;'/></robot>", "DTD"),
    "unknown link": (b"<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>"
                     b"<child link='b'/><axis xyz='0 0 1'/></joint></robot>", "joint 'j': unknown child link 'b'"),
    "unknown mimicked joint": (b"<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
                               b"<parent link='a'/><child link='b'/><axis xyz='0 0 1'/><mimic joint='nope'/>"
                               b"</joint></robot>", "mimics unknown joint 'nope'"),
    "cycle": (b"<robot name='x'><link name='a'/><link name='b'/>"
              b"<joint name='j1' type='fixed'><parent link='a'/><child link='b'/></joint>"
              b"<joint name='j2' type='fixed'><parent link='b'/><child link='a'/></joint></robot>", "cycle"),
    "not UTF-8": (b"<robot name='\xff'/>", "not UTF-8"),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_a_bad_urdf_is_refused_naming_the_element(tmpdir_watched, case):
    data, says = BAD_URDFS[case]
    assert says in refusal(data, "bad.urdf")["msg"]
    zipped = make_zip({"bad/robot.urdf": data})  # the same inside a zip
    assert says in refusal(zipped, "bad.zip")["msg"]


def test_a_missing_mesh_names_the_link_and_the_file(tmpdir_watched):
    data = make_zip({"arm_description/urdf/arm.urdf": arm_urdf().encode(),
                     "arm_description/meshes/base.stl": stl()})
    problem = refusal(data, "arm.zip")
    assert "link 'upper'" in problem["msg"] and UPPER_MESH in problem["msg"], problem


def test_a_mesh_outside_the_zip_is_not_looked_for(tmpdir_watched, tmp_path):
    outside = tmp_path / "secret.stl"
    outside.write_bytes(stl())
    for name in (str(outside), "file://" + str(outside), "../../../" + outside.name, "http://example.invalid/m.stl"):
        data = make_zip({"arm_description/urdf/arm.urdf": arm_urdf(upper=name).encode(),
                         "arm_description/meshes/base.stl": stl()})
        problem = refusal(data, "arm.zip")
        assert "link 'upper'" in problem["msg"], (name, problem)


def test_a_mesh_too_large_is_refused_naming_the_file(tmpdir_watched, monkeypatch):
    sphere = stl(subdivisions=2)  # 320 triangles
    data = arm_zip(**{"arm_description/meshes/upper.stl": sphere})
    monkeypatch.setattr(rp, "MAX_MESH_TRIANGLES", 319)
    problem = refusal(data, "arm.zip")
    assert problem["loc"] == ("robot", "meshes", UPPER_MESH)
    assert "link 'upper'" in problem["msg"] and "arm_description/meshes/upper.stl" in problem["msg"]
    assert "320 triangles" in problem["msg"]
    monkeypatch.setattr(rp, "MAX_MESH_TRIANGLES", 320)
    assert rp.read_robot_package(data, "arm.zip").mesh(UPPER_MESH) is not None
    monkeypatch.setattr(rp, "MAX_TOTAL_TRIANGLES", 320 + 11)  # the base's 12 more: over
    assert "together" in refusal(data, "arm.zip")["msg"]
    monkeypatch.setattr(rp, "MAX_MESH_BYTES", len(sphere) - 1)
    problem = refusal(data, "arm.zip")
    assert f"{len(sphere):,} bytes" in problem["msg"] and "upper.stl" in problem["msg"]


def test_a_mesh_trimesh_cannot_read_is_refused_naming_the_file(tmpdir_watched):
    data = arm_zip(**{"arm_description/meshes/upper.stl": b"solid nonsense\nthis is no facet\n"})
    problem = refusal(data, "arm.zip")
    assert "link 'upper'" in problem["msg"] and "upper.stl" in problem["msg"], problem


# ------------------------------------------------------------------ every bad zip names its member
GOOD = {"r/robot.urdf": b"<robot name='r'><link name='a'/></robot>"}


@pytest.mark.parametrize("member,says", [
    ("../evil.txt", "'..'"), ("r/../../evil.txt", "'..'"), ("/etc/evil.txt", "absolute path"),
    ("C:/evil.txt", "drive letter"), ("r\\..\\evil.txt", "backslash"),
])
def test_a_zip_whose_paths_leave_its_folder_is_refused(tmpdir_watched, member, says):
    problem = refusal(make_zip({**GOOD, member: b"x"}), "evil.zip")
    assert problem["loc"] == ("robot", "zip", member) and says in problem["msg"] and repr(member) in problem["msg"]
    assert not (tmpdir_watched.parent / "evil.txt").exists()


def test_a_zip_with_a_symbolic_link_is_refused(tmpdir_watched):
    problem = refusal(make_zip(GOOD, symlinks={"r/meshes/link.stl": "/etc/passwd"}), "evil.zip")
    assert problem["loc"] == ("robot", "zip", "r/meshes/link.stl") and "symbolic link" in problem["msg"]


def test_a_zip_listing_a_member_twice_is_refused(tmpdir_watched):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("r/robot.urdf", GOOD["r/robot.urdf"])
        with pytest.warns(UserWarning):
            zf.writestr("r/robot.urdf", b"<robot name='other'/>")
    assert "twice" in refusal(buf.getvalue(), "twice.zip")["msg"]


def test_a_zip_over_the_file_count_is_refused_before_unpacking(tmpdir_watched):
    members = {**GOOD, **{f"r/f{i}.txt": b"" for i in range(rp.MAX_MEMBERS)}}
    problem = refusal(make_zip(members), "many.zip")
    assert f"{rp.MAX_MEMBERS + 1:,} files" in problem["msg"] and str(rp.MAX_MEMBERS) in problem["msg"]


def test_a_zip_bomb_is_refused_before_unpacking(tmpdir_watched):
    bomb = make_zip({**GOOD, "r/meshes/bomb.stl": bytes(rp.MAX_MEMBER_BYTES - 1)})  # ~16 MiB of zeros: ~16 kB
    assert len(bomb) < rp.MAX_MEMBER_BYTES / 500
    problem = refusal(bomb, "bomb.zip")
    assert problem["loc"] == ("robot", "zip", "r/meshes/bomb.stl") and "expands" in problem["msg"]
    too_big = make_zip({**GOOD, "r/big.bin": bytes(rp.MAX_MEMBER_BYTES + 1)})
    assert "unpacks to" in refusal(too_big, "big.zip")["msg"]


def test_a_zip_over_the_unpacked_total_is_refused(tmpdir_watched, monkeypatch):
    monkeypatch.setattr(rp, "MAX_UNCOMPRESSED_BYTES", 1000)
    problem = refusal(make_zip({**GOOD, "r/a.bin": os.urandom(600), "r/b.bin": os.urandom(600)}), "total.zip")
    assert problem["loc"] == ("robot", "zip") and "1,000" in problem["msg"]


def test_a_zip_that_understates_a_member_is_refused(tmpdir_watched):
    data = bytearray(make_zip({**GOOD, "r/liar.bin": os.urandom(5000)}, compression=zipfile.ZIP_STORED))
    # The central directory's entry of r/liar.bin: its uncompressed size (offset 24) says 100 bytes.
    at = data.rfind(b"PK\x01\x02")
    assert data[at + 46:at + 46 + 10] == b"r/liar.bin"
    data[at + 24:at + 28] = (100).to_bytes(4, "little")
    problem = refusal(bytes(data), "liar.zip")
    assert problem["loc"][:2] == ("robot", "zip") and "liar.bin" in str(problem), problem


@pytest.mark.parametrize("data,says", [(b"PK\x03\x04nonsense", "not a zip file"),
                                      (make_zip({"r/readme.txt": b"hello"}), "no .urdf file"),
                                      (b"x" * (rp.MAX_UPLOAD_BYTES + 1), "a robot upload may have")])
def test_what_is_no_robot_at_all(tmpdir_watched, data, says):
    assert says in refusal(data, "what.zip")["msg"]


def test_a_urdf_over_its_limit_is_refused():
    data = b"<robot name='x'>" + b" " * MAX_URDF_BYTES + b"</robot>"
    assert f"{MAX_URDF_BYTES:,}" in refusal(data, "big.urdf")["msg"]


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_a_configuration_value_that_is_not_finite_names_the_joint(value):
    package = rp.read_robot_package(arm_zip(), "arm.zip")
    section = {**package.robot_section(), "configuration": {"shoulder": value}}
    model = {"version": 1, "units": {"length": "mm", "force": "N"}, "robot": section, "contacts": []}
    with pytest.raises(ModelError) as err:
        load_model(model)
    assert any(tuple(e["loc"])[:3] == ("robot", "configuration", "shoulder") for e in err.value.errors), err.value.errors


# ------------------------------------------------------------------ the explorer's upload (Build tab, offline)
def upload(tab, name: str, data: bytes) -> str:
    """``data`` uploaded as ``name`` through the Build tab's upload callback; the panel's message."""
    real = tab.build.upload
    tab.build.upload = SimpleNamespace(value=SimpleNamespace(name=name, content=data))
    try:
        tab.guarded(lambda _: tab.build.uploaded())(None)
    finally:
        tab.build.upload = real
    return tab.error_md.content if tab.error_md.visible else ""


def test_an_uploaded_zip_becomes_a_draft_whose_meshes_the_session_keeps(tab, tmpdir_watched):
    shown = upload(tab, "allegro.zip", shipped_zip("allegro_hand_description"))
    assert shown == ""
    s = tab.session
    assert s.loaded_as == "upload" and s.draft is not None and s.decomposition is None
    assert s.model["robot"]["urdf_xml"] == (ROBOTS / "allegro_hand_description/urdf/allegro_right_hand.urdf").read_text()
    assert s.model["units"] == {"length": "mm", "force": "N"}
    assert "so far: the object, 16 joints, no contact" in tab.analysis_md.content  # the URDF's, not the document's 0
    meshes = uploaded_meshes(s)
    tree = parse_cached(s.model["robot"]["urdf_xml"])
    for v in tree.visuals:
        if v.kind == "mesh":
            assert isinstance(meshes(v.filename), trimesh.Trimesh), v.filename
    # The object to grasp lies among the links (posed as the scene draws them: the draft's joints).
    origins = np.asarray(s.draft.geometry.joint_origins)
    center = np.asarray(s.model["object"]["center"])
    assert np.all(center >= origins.min(axis=0)) and np.all(center <= origins.max(axis=0))
    # Another model (a preset): the meshes are not its; undo brings the upload back with them.
    tab.load_new_model(lambda: s.load_preset("bicchi_7_1_simple_gripper"))
    assert uploaded_meshes(s) is None
    tab.do(s.undo)
    first = next(v.filename for v in tree.visuals if v.kind == "mesh")
    assert uploaded_meshes(s) is not None and uploaded_meshes(s)(first) is meshes(first)


def test_an_uploaded_urdf_alone_is_a_draft_without_meshes(tab):
    assert upload(tab, "arm.urdf", arm_urdf().encode()) == ""
    assert tab.session.draft is not None and uploaded_meshes(tab.session)("../meshes/upper.stl") is None
    assert "upload a .zip" in tab.session.model["lesson"]


@pytest.mark.parametrize("name,data,says", [
    ("bad.urdf", BAD_URDFS["unknown link"][0], "joint 'j': unknown child link 'b'"),
    ("bad.urdf", BAD_URDFS["cycle"][0], "cycle"),
    ("bad.urdf", BAD_URDFS["malformed XML"][0], "malformed XML"),
    ("dtd.urdf", BAD_URDFS["DTD"][0], "DTD"),
    ("evil.zip", make_zip({**GOOD, "../evil.txt": b"x"}), "'..'"),
    ("evil.zip", make_zip({**GOOD, "/abs.txt": b"x"}), "absolute path"),
    ("link.zip", make_zip(GOOD, symlinks={"r/l.stl": "/etc/passwd"}), "symbolic link"),
    ("bomb.zip", make_zip({**GOOD, "r/bomb.stl": bytes(rp.MAX_MEMBER_BYTES - 1)}), "expands"),
    ("many.zip", make_zip({**GOOD, **{f"r/{i}": b"" for i in range(rp.MAX_MEMBERS)}}), "files, more than"),
    ("nomesh.zip", make_zip({"a/urdf/arm.urdf": arm_urdf().encode()}), "link 'base'"),
    ("hand.zip", b"PK\x03\x04nonsense", "not a zip file"),
])
def test_the_build_tab_says_what_is_wrong_with_an_uploaded_robot(tab, tmpdir_watched, name, data, says):
    from grasp_explorer.frontend.text import md_text

    model = tab.session.model
    shown = upload(tab, name, data)
    assert md_text(says) in shown and md_text(name) in shown and "internal error" not in shown, shown
    assert tab.session.model is model  # nothing changed


def test_a_model_json_is_still_a_model_json():
    model, robot = read_model_upload(json.dumps({"version": 1}).encode(), "m.json")
    assert model == {"version": 1} and robot is None
    assert is_robot_file("Hand.URDF") and is_robot_file("hand.zip") and not is_robot_file("hand.json")


def test_the_upload_guard_lets_a_robot_file_be_larger_than_a_model():
    guard = UploadGuard(1 << 20, lambda *_: None, robot_bytes=16 << 20)
    assert guard.limit("model.json") == 1 << 20 and guard.limit("hand.zip") == 16 << 20
    assert guard.limit("hand.urdf") == 16 << 20
    assert UploadGuard(1 << 20, lambda *_: None, robot_bytes=1).limit("hand.zip") == 1 << 20  # never smaller


# ------------------------------------------------------------------ grasp-explorer robot
def run_robot(capsys, *args: str) -> tuple[int, str, str]:
    rc = cli.main(["robot", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_the_robot_command_prints_the_tree_by_depth_the_actuated_joints_and_the_links(capsys):
    urdf = ROBOTS / "allegro_hand_description/urdf/allegro_right_hand.urdf"
    rc, out, err = run_robot(capsys, str(urdf))
    assert rc == 0, err
    tree = parse_cached(urdf.read_text())
    lines = out.splitlines()
    start = lines.index("tree:") + 1
    shown = {}
    for line in lines[start:start + len(tree.links)]:
        name = line.split()[0]
        shown[name] = (len(line) - len(line.lstrip(" "))) // 2
    assert set(shown) == set(tree.links)
    for link, depth in shown.items():  # indented by depth: one step per joint from the root
        assert depth == 1 + len(tree.chain(link)), link
    actuated = lines[lines.index(next(l for l in lines if l.startswith("actuated joints"))) + 1:][:16]
    for joint, line in zip(tree.moving_joints, actuated):
        assert line.split()[0] == joint.name and f"[{joint.lower:g}, {joint.upper:g}]" in line
    assert f"links ({len(tree.links)}):" in out and "mesh files" in out  # a bare URDF: its meshes not read


def test_the_robot_command_reads_a_zip_and_a_shipped_path(capsys, tmp_path):
    path = tmp_path / "arm.zip"
    path.write_bytes(arm_zip())
    rc, out, err = run_robot(capsys, str(path))
    assert rc == 0, err
    assert "arm: 4 links, 3 joints (2 moving, 2 actuated), root base" in out
    assert "meshes read: 2, 24 triangles" in out
    rc, out, err = run_robot(capsys, "robots/human_description/robots/human.urdf", "--json")
    assert rc == 0, err
    doc = json.loads(out)
    assert len(doc["summary"]["actuated"]) == 36 and doc["summary"]["triangles"] > 0 and doc["warnings"] == []


@pytest.mark.parametrize("make,says", [
    (lambda p: p.write_bytes(BAD_URDFS["unknown link"][0]), "joint 'j': unknown child link 'b'"),
    (lambda p: p.write_bytes(make_zip({**GOOD, "../x": b""})), "'..'"),
    (lambda p: None, "cannot read"),
])
def test_the_robot_command_names_what_is_wrong(capsys, tmp_path, make, says):
    path = tmp_path / "robot.urdf"
    make(path)
    rc, out, err = run_robot(capsys, str(path))
    assert rc == 2 and out == "" and says in err and err.startswith("error: "), err


@pytest.mark.parametrize("preset", ["allegro_fingertip_sphere", "allegro_power_cylinder", "human_hug_box"])
def test_analyze_takes_robot_models(capsys, preset):
    assert cli.main(["analyze", preset]) == 0
    dims = decompose(load_model(preset_path(preset))).dims
    assert "dims: t={t} q={q} h={h} e={e} p={p}".format(**dims) in capsys.readouterr().out


# ------------------------------------------------------------------ in the browser
@pytest.mark.browser
def test_a_robot_zip_uploaded_in_the_browser_becomes_a_draft_and_a_bad_one_says_why(browser, app_server, tmp_path):
    from support import open_tab, shot, tab_of, wait_for, wait_ms

    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Files", exact=True).first.click()
    button = page.get_by_text("Upload model JSON, URDF or zip").first
    button.wait_for(timeout=wait_ms(15_000))
    assert ".zip" in page.locator("input[type=file]").first.get_attribute("accept")
    bad = tmp_path / "evil.zip"
    bad.write_bytes(make_zip({**GOOD, "../evil.txt": b"x"}))
    page.locator("input[type=file]").first.set_input_files(str(bad))
    page.get_by_text("member '../evil.txt' is refused").first.wait_for(timeout=wait_ms(15_000))
    assert page.get_by_text("internal error").count() == 0
    shot(page, "25_robot_upload_refused")
    good = tmp_path / "allegro.zip"
    good.write_bytes(shipped_zip("allegro_hand_description"))
    page.locator("input[type=file]").first.set_input_files(str(good))
    assert wait_for(lambda: tab.session.loaded_as == "upload" and tab.session.draft is not None, 30)
    page.get_by_text("add contacts").first.wait_for(timeout=wait_ms(15_000))
    assert uploaded_meshes(tab.session) is not None
    shot(page, "25_robot_upload_draft")
    page.get_by_role("tab", name="Explore").click()
    page.get_by_text("uploaded as allegro.zip").first.wait_for(timeout=wait_ms(15_000))
    shot(page, "25_robot_upload_lesson")
    page.close()


# ------------------------------------------------------------------ a robot model in a sweep
def test_a_sweep_varies_a_robot_joint_s_stiffness_as_its_robot_section_would():
    from grasp_explorer.sweeps import run_sweep
    from grasp_explorer.presets import read_preset

    pid = "allegro_power_cylinder"
    spec = {"version": 1, "name": "s", "base": {"preset": pid}, "sampling": {"method": "grid", "points": 3},
            "parameters": [{"kind": "joint_stiffness", "joints": ["joint_1.0", "joint_5.0"],
                            "range": {"min": 10, "max": 10000, "scale": "log"}}], "outputs": ["dims", "t_p"]}
    table = run_sweep(spec, serial=True, progress=False)
    column = "stiffness.joint_1.0+joint_5.0"
    assert [r["error"] for r in table.rows] == [""] * 3
    first, last = (np.array([r[c] for c in table.columns if c.startswith("t_p.")]) for r in (table.rows[0], table.rows[-1]))
    assert not np.allclose(first, last, rtol=1e-3), "the stiffness changes the load share: the check can fail"
    for row in table.rows:
        model = read_preset(pid)
        model["robot"]["stiffness"]["joints"] = {"joint_1.0": row[column], "joint_5.0": row[column]}
        t_p = decompose(load_model(model)).t_p
        swept = np.array([row[c] for c in table.columns if c.startswith("t_p.")])
        assert np.allclose(swept, t_p, rtol=0, atol=1e-9 * np.abs(t_p).max()), row[column]
    with pytest.raises(ModelError, match="no joint named 'joint_99'"):
        run_sweep({**spec, "parameters": [{"kind": "joint_stiffness", "joints": ["joint_99"], "values": [1.0]}]},
                  serial=True, progress=False)

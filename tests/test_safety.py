"""Limits and safety of the server: no deserialisation of code, no request path to the filesystem,
CORS off unless configured, loopback by default, and the explorer's upload guard."""

from __future__ import annotations

import ast
import copy
import json
from pathlib import Path
from types import SimpleNamespace

import httpx
import pytest

from support import LiveServer
from grasp_explorer.api import ApiSettings, create_app
from grasp_explorer.presets import preset_path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "server").rglob("*.py")) + sorted((ROOT / "frontend").rglob("*.py"))

#: Calls that run or deserialise code, or hand a string to a shell.
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__", "breakpoint"}
FORBIDDEN_OS_CALLS = {"system", "popen", "execv", "execvp", "spawnl", "spawnv"}
FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "marshal", "shelve", "yaml", "subprocess", "ctypes"}


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_pickle_no_eval_no_shell(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = {a.name.split(".")[0] for a in node.names}
            assert not names & FORBIDDEN_MODULES, f"{path}:{node.lineno} imports {names & FORBIDDEN_MODULES}"
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.module.split(".")[0] not in FORBIDDEN_MODULES, f"{path}:{node.lineno} imports {node.module}"
        elif isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name):
                assert f.id not in FORBIDDEN_CALLS, f"{path}:{node.lineno} calls {f.id}()"
            elif isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "os":
                assert f.attr not in FORBIDDEN_OS_CALLS, f"{path}:{node.lineno} calls os.{f.attr}()"
            for kw in node.keywords:  # allow_pickle=True (numpy.load) or shell=True
                if kw.arg in ("allow_pickle", "shell") and isinstance(kw.value, ast.Constant):
                    assert kw.value.value is not True, f"{path}:{node.lineno} passes {kw.arg}=True"


def test_the_forbidden_list_is_not_vacuous(tmp_path):
    """The scanner above does find what it forbids (so the test can fail)."""
    bad = tmp_path / "bad.py"
    bad.write_text("import pickle\nx = eval('1')\n")
    with pytest.raises(AssertionError):
        test_no_pickle_no_eval_no_shell(bad)


@pytest.fixture(scope="module")
def api():
    with LiveServer(create_app()) as srv:
        yield srv


@pytest.mark.parametrize("path", [
    "/api/models/..%2F..%2Fetc%2Fpasswd", "/api/models/../../etc/passwd", "/api/models/%2e%2e",
    "/api/models/bicchi_7_1_simple_gripper.json", "/etc/passwd", "/..%2f..%2fetc%2fpasswd",
    "/api/models/%00", "/api/models/" + "a" * 5000,
])
def test_no_request_path_reaches_the_filesystem(api, path):
    r = httpx.get(api.url + path, timeout=10)
    assert r.status_code in (404, 405), (path, r.status_code)
    assert "root:" not in r.text


def test_a_mesh_file_name_cannot_leave_the_models_folder(api):
    model = json.loads(preset_path("bicchi_7_1_simple_gripper").read_text())
    for name in ("../../../etc/passwd", "/etc/hosts.stl", "..\\secret.stl", "sub/dir.stl"):
        m = copy.deepcopy(model)
        m["object"]["shape"] = {"type": "mesh", "file": name}
        r = httpx.post(f"{api.url}/api/validate", json={"model": m}, timeout=10)
        assert r.status_code == 200 and not r.json()["valid"], name
        assert any(e["loc"][-1] == "file" for e in r.json()["errors"]), r.json()


def test_only_listed_mesh_files_are_opened(tmp_path):
    import trimesh

    from grasp_explorer.frontend.geometry import mesh_files, shape_mesh

    trimesh.creation.box(extents=[1, 2, 3]).export(tmp_path / "block.stl")
    (tmp_path / "notes.txt").write_text("not a mesh")
    assert set(mesh_files(tmp_path)) == {"block.stl"}
    mesh = shape_mesh({"shape": {"type": "mesh", "file": "block.stl"}}, None, root=tmp_path)
    assert mesh.extents == pytest.approx([1, 2, 3])
    with pytest.raises(ValueError, match="no mesh"):
        shape_mesh({"shape": {"type": "mesh", "file": "other.stl"}}, None, root=tmp_path)


def test_cors_is_off_by_default(api):
    headers = {"Origin": "https://elsewhere.example", "Access-Control-Request-Method": "POST"}
    pre = httpx.options(f"{api.url}/api/decompose", headers=headers, timeout=10)
    assert "access-control-allow-origin" not in pre.headers
    r = httpx.get(f"{api.url}/api/health", headers={"Origin": "https://elsewhere.example"}, timeout=10)
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers


def test_cors_allows_exactly_the_configured_origins():
    allowed = "https://class.example"
    with LiveServer(create_app(ApiSettings(cors_origins=(allowed,)))) as srv:
        ok = httpx.get(f"{srv.url}/api/health", headers={"Origin": allowed}, timeout=10)
        assert ok.headers.get("access-control-allow-origin") == allowed
        pre = httpx.options(f"{srv.url}/api/decompose", headers={
            "Origin": allowed, "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "content-type"}, timeout=10)
        assert pre.status_code == 200 and pre.headers.get("access-control-allow-origin") == allowed
        # A page of that origin may send the token beyond loopback as a bearer header.
        bearer = httpx.options(f"{srv.url}/api/decompose", headers={
            "Origin": allowed, "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "content-type, authorization"}, timeout=10)
        assert bearer.status_code == 200
        assert "authorization" in bearer.headers.get("access-control-allow-headers", "").lower()
        other = httpx.get(f"{srv.url}/api/health", headers={"Origin": "https://evil.example"}, timeout=10)
        assert "access-control-allow-origin" not in other.headers


def test_serve_binds_loopback_unless_told_otherwise():
    from grasp_explorer.cli import _parser

    args = _parser().parse_args(["serve"])
    assert args.host == "127.0.0.1" and args.viser_port is None and args.cors_origin == []
    # No token on loopback, no extra Host names or websocket origins (tests/test_access.py: the rules).
    assert args.token is None and args.allow_host == [] and args.allow_origin == []
    assert args.max_sessions == 64 and args.max_upload_bytes == 1 << 20
    args = _parser().parse_args(["serve", "--host", "0.0.0.0", "--cors-origin", "https://a", "--cors-origin",
                                 "https://b", "--max-sessions", "30"])
    assert args.host == "0.0.0.0" and args.cors_origin == ["https://a", "https://b"] and args.max_sessions == 30
    with pytest.raises(SystemExit):
        _parser().parse_args(["serve", "--max-sessions", "0"])


def test_the_explorer_viser_server_listens_on_loopback_only():
    from grasp_explorer.frontend.app import Explorer

    exp = Explorer()
    try:
        # The kernel's table of listening TCP sockets: the explorer's port is bound to 127.0.0.1 only.
        port = f"{exp.port:04X}"
        bound = set()
        for table in ("/proc/net/tcp", "/proc/net/tcp6"):
            with open(table, encoding="ascii") as f:
                for line in f.readlines()[1:]:
                    local, state = line.split()[1], line.split()[3]
                    addr, p = local.rsplit(":", 1)
                    if p == port and state == "0A":  # LISTEN
                        bound.add(addr)
        assert bound == {"0100007F"}, bound  # 127.0.0.1, little-endian hex; not 0.0.0.0 nor ::
    finally:
        exp.stop()


# ------------------------------------------------------------------ the upload guard, on fakes
class FakeInterface:
    def __init__(self, start_cb, part_cb):
        from viser import _messages

        self._incoming_handlers = {_messages.FileTransferStartUpload: [start_cb],
                                   _messages.FileTransferPart: [part_cb]}

    def send(self, cid, message):
        for cb in self._incoming_handlers[type(message)]:
            cb(cid, message)


def _start(uuid, size, parts=1, name="m.json"):
    from viser import _messages

    return _messages.FileTransferStartUpload(source_component_uuid="btn", transfer_uuid=uuid, filename=name,
                                             mime_type="application/json", part_count=parts, size_bytes=size)


def _part(uuid, index, content):
    from viser import _messages

    return _messages.FileTransferPart(source_component_uuid="btn", transfer_uuid=uuid, part_index=index,
                                      content=content)


def test_upload_guard_refuses_oversized_and_overflowing_transfers():
    from grasp_explorer.frontend.uploads import UploadGuard

    seen, refused = [], []
    gui = SimpleNamespace(_current_file_upload_states={})

    def start(cid, m):
        gui._current_file_upload_states[m.transfer_uuid] = {"parts": {}}
        seen.append(("start", m.transfer_uuid))

    def part(cid, m):
        seen.append(("part", m.transfer_uuid, len(m.content)))
        if m.part_index == 1:  # viser pops a finished transfer
            gui._current_file_upload_states.pop(m.transfer_uuid, None)

    iface = FakeInterface(start, part)
    guard = UploadGuard(100, lambda cid, msg: refused.append((cid, msg)))
    guard.install(iface, gui, client_id=7)
    iface.send(7, _start("big", 101))
    assert seen == [] and "101 bytes" in refused[-1][1] and refused[-1][0] == 7
    iface.send(7, _part("big", 0, b"x" * 10))  # parts of a refused transfer are dropped
    assert seen == []
    iface.send(7, _start("ok", 60, parts=2))
    iface.send(7, _part("ok", 0, b"x" * 30))
    iface.send(7, _part("ok", 1, b"x" * 30))
    assert seen == [("start", "ok"), ("part", "ok", 30), ("part", "ok", 30)]
    # A client that declares 20 bytes and sends more: the transfer is discarded.
    iface.send(7, _start("liar", 20, parts=2))
    iface.send(7, _part("liar", 0, b"x" * 50))
    assert "more bytes than it declared" in refused[-1][1]
    assert "liar" not in gui._current_file_upload_states
    iface.send(7, _part("liar", 1, b"x"))
    assert ("part", "liar", 1) not in seen
    # At most MAX_TRANSFERS unfinished uploads per tab.
    for k in range(UploadGuard.MAX_TRANSFERS):
        iface.send(7, _start(f"open{k}", 10))
    iface.send(7, _start("one_too_many", 10))
    assert "too many unfinished uploads" in refused[-1][1]


def test_upload_guard_fails_loudly_on_an_unexpected_viser():
    from grasp_explorer.frontend.uploads import UploadGuard

    with pytest.raises(RuntimeError, match="viser"):
        UploadGuard(10, print).install(SimpleNamespace(_incoming_handlers={}), SimpleNamespace())

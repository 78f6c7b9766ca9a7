"""Export HTML from the command line and the REST API: one self-contained file, bounded, errors naming fields.

(The file playing offline in a browser is tests/test_gui_share.py.)
"""

from __future__ import annotations

import base64
import contextlib
import html
import json
import re

import msgspec
import numpy as np
import pytest
import zstandard
import httpx

from support import LiveServer
from grasp_explorer.api import ApiSettings
from grasp_explorer.cli import main
from grasp_explorer.frontend import export
from grasp_explorer.main import build_app
from grasp_explorer.presets import read_preset

PID = "bicchi_7_4_limb_and_chest"
Y = [1.0, 0.5, 0.5]


def recording(page: str) -> dict:
    """The scene recording embedded in an exported page (Viser's serialisation, decoded)."""
    data = re.search(r'window\.__VISER_EMBED_DATA__="([A-Za-z0-9+/=]+)"', page)
    assert data, "no embedded scene"
    raw = base64.b64decode(data.group(1))
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=int.from_bytes(raw[:8], "little"))
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8:8 + n])


def assert_self_contained(page: str) -> None:
    """One HTML document that loads nothing from elsewhere: no src/href/url() to a URL, no import()."""
    assert page.lstrip().lower().startswith("<!doctype html>")
    assert page.count("<html") == 1
    external = re.findall(r"""(?:\bsrc|\bhref)\s*=\s*["']?\s*(?:https?:)?//""", page, re.I)
    assert not external, external[:5]
    assert not re.search(r"""url\(\s*["']?(?:https?:)?//""", page, re.I)
    assert not re.search(r"""<link[^>]+rel=["']?stylesheet""", page, re.I)
    assert not re.search(r"""<script[^>]+\bsrc\s*=""", page, re.I)


def assert_animated(page: str, transient: bool) -> dict:
    rec = recording(page)
    times = sorted({t for t, _ in rec["messages"]})
    kinds = {m["type"] for _, m in rec["messages"]}
    assert rec["durationSeconds"] > 2.0  # a loop: the still, the swing (and the transient)
    assert len(times) > (120 if transient else 40)  # frames at many times, not one still
    assert {"SetCameraPositionMessage", "SetCameraLookAtMessage", "LabelMessage", "ArrowMessage"} <= kinds
    assert "grasp-caption" in page and "Legend" in page
    return rec


def test_cli_writes_one_self_contained_file(tmp_path, capsys):
    out = tmp_path / "limb.html"
    assert main(["export-html", "--preset", PID, "--y", ",".join(map(str, Y)), "--transient", "-o", str(out)]) == 0
    page = out.read_text(encoding="utf-8")
    assert_self_contained(page)
    rec = assert_animated(page, transient=True)
    assert rec["durationSeconds"] > 6.0
    assert "§7.4 Three-joint limb and chest" in page and "y1 (c1.fy) = 1 N" in page
    printed = capsys.readouterr().out
    assert f"{out}: {len(page.encode())} bytes" in printed
    # A model file gives the same scene as its preset.
    model = tmp_path / "model.json"
    model.write_text(json.dumps(read_preset(PID)), encoding="utf-8")
    out2 = tmp_path / "file.html"
    assert main(["export-html", "--model", str(model), "-o", str(out2), "--arrows", "t,t_p"]) == 0
    page2 = out2.read_text(encoding="utf-8")
    assert_self_contained(page2)
    assert "load share t_p" in page2 and "uploaded or edited model" in page2
    assert "y = 0" in capsys.readouterr().err  # nothing moves without --y: said so


@pytest.mark.parametrize("args, field", [
    (["--preset", PID, "--y", "1,2"], "y"),
    (["--preset", PID, "--wrench", "1,2,3"], "wrench"),
    (["--preset", "no_such_preset"], "preset"),
    (["--model", "/no/such/file.json"], "model"),
    (["--preset", PID, "--arrows", "t,Q"], "arrows"),
    (["--preset", PID, "--y", "1,nan,0"], "y"),
])
def test_cli_refuses_bad_input_naming_the_field(tmp_path, capsys, args, field):
    out = tmp_path / "x.html"
    assert main(["export-html", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.match(rf"error: (options\.)?{field}\b", err), err
    assert not out.exists()


@contextlib.contextmanager
def served(app):
    """``app`` on a real HTTP server on a free loopback port, and a client of it."""
    with LiveServer(app) as srv, httpx.Client(base_url=srv.url, timeout=60) as c:
        yield c


@pytest.fixture(scope="module")
def client():
    with served(build_app(explorer=False)) as c:
        yield c


def test_rest_returns_a_self_contained_attachment(client):
    r = client.post("/api/export/html", json={"preset": PID, "y": Y})
    assert r.status_code == 200, r.text[:500]
    assert r.headers["content-type"].startswith("text/html")
    assert r.headers["content-disposition"] == f'attachment; filename="{PID}.html"'
    assert_self_contained(r.text)
    assert_animated(r.text, transient=False)
    with_transient = client.post("/api/export/html", json={"preset": PID, "y": Y, "options": {"transient": True}})
    assert with_transient.status_code == 200
    assert_animated(with_transient.text, transient=True)
    assert len(with_transient.content) > len(r.content)
    # A model in the body, with the wrench and the arrows chosen, and a dark page.
    body = {"model": read_preset("two_arm_hug"), "y": [2, 2, 0, 0, 0, 0, 0, 0], "wrench": [0, 0, -30, -2000, 0, 0],
            "options": {"arrows": ["t", "E"], "dark": True}}
    hug = client.post("/api/export/html", json=body)
    assert hug.status_code == 200
    assert "darkMode:true" in hug.text and "E1 basis" in hug.text and "(0, 0, -30) N" in hug.text
    assert_self_contained(hug.text)


@pytest.mark.parametrize("body, loc", [
    ({"preset": PID, "y": [1, 2]}, ["body", "y"]),
    ({"preset": PID, "z": [1]}, ["body", "z"]),
    ({"preset": PID, "wrench": [0, 0, 1]}, ["body", "wrench"]),
    ({"preset": "nope"}, ["body", "preset"]),
    ({}, ["body"]),
    ({"preset": PID, "model": {}}, ["body"]),
    ({"model": {"version": 1, "contacts": []}}, ["body", "model", "contacts"]),
    ({"preset": PID, "options": {"samples": 5}}, ["body", "options", "samples"]),
    ({"preset": PID, "options": {"horizon": -1}}, ["body", "options", "horizon"]),
    ({"preset": PID, "options": {"arrows": ["Q"]}}, ["body", "options", "arrows", 0]),
    ({"preset": PID, "colour": "red"}, ["body", "colour"]),
    ({"preset": PID, "y": [1e300, 0, 0]}, ["body", "y", 0]),
])
def test_rest_refuses_bad_input_with_a_422_naming_the_field(client, body, loc):
    r = client.post("/api/export/html", json=body)
    assert r.status_code == 422, r.text[:300]
    assert loc in [p["loc"] for p in r.json()["detail"]], r.json()


def test_rest_requests_are_bounded(monkeypatch):
    # The response: over the server's response limit, a 422 naming the limit (before anything is sent).
    with served(build_app(ApiSettings(max_response_bytes=100_000), explorer=False)) as small:
        r = small.post("/api/export/html", json={"preset": PID})
        assert r.status_code == 422 and "over the limit of 100000 bytes" in r.text
        # The body: over the body limit, 413.
        big = {"model": {**read_preset(PID), "lesson": "x" * (2 << 20)}}
        assert small.post("/api/export/html", json=big).status_code == 413
        # The model: more contacts than an export draws, 422 naming the model.
        with monkeypatch.context() as patch:
            patch.setattr(export, "MAX_EXPORT_CONTACTS", 2)
            r = small.post("/api/export/html", json={"preset": PID})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "model"]
        assert "at most 2 contacts" in r.text
    # Time: an export is computed in a worker under the server's deadline; past it, a 504 that says
    # what to ask for less of (an export draws and records a scene: far longer than 50 ms).
    with served(build_app(ApiSettings(deadline_seconds=0.05), explorer=False)) as c:
        r = c.post("/api/export/html", json={"preset": PID})
        assert r.status_code == 504 and "fewer contacts" in r.json()["detail"], r.text


def test_exports_take_the_heavy_slots_and_are_refused_before_parsing():
    """An export is heavy work: it takes one of the server's heavy slots (as a large REST request does),
    and with every slot taken the next is a 429 with Retry-After at once, shed before its body is parsed
    or its model decomposed (HeavyGate)."""
    app = build_app(explorer=False)
    bounds = app.state.bounds
    with served(app) as c:
        assert c.post("/api/export/html", json={"preset": PID}).status_code == 200
        assert bounds.pool.counts["started"] >= 1  # computed in a worker
        bounds.in_flight = bounds.settings.max_heavy  # every slot taken
        try:
            refused_before = bounds.refused
            r = c.post("/api/export/html", json={"preset": PID})
            assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1 and "max_heavy" in r.text
            # Shed by the gate, whatever the body: not even a bad one is parsed.
            r = c.post("/api/export/html", content=b'{"preset": 12', headers={"content-type": "application/json"})
            assert r.status_code == 429
            assert bounds.refused == refused_before + 2
        finally:
            bounds.in_flight = 0
        assert c.post("/api/export/html", json={"preset": PID}).status_code == 200


def test_the_route_is_documented_in_openapi(client):
    op = client.get("/openapi.json").json()["paths"]["/api/export/html"]["post"]
    assert "text/html" in op["responses"]["200"]["content"]
    assert {"200", "422", "429", "503", "504"} <= set(op["responses"])
    assert "self-contained" in op["description"]


def _camera(rec: dict) -> np.ndarray:
    """The unit vector from the recorded camera's target to its position (the last initial camera sent)."""
    last = {m["type"]: m for _, m in rec["messages"] if m["type"].startswith("SetCamera")}
    d = np.subtract(last["SetCameraPositionMessage"]["position"], last["SetCameraLookAtMessage"]["look_at"])
    return d / np.linalg.norm(d)


def test_rest_takes_the_basis_labels_and_view(client):
    """``basis: paper`` takes y as the paper prints it (the caption gives both); ``options.labels`` are the
    label groups shown; ``options.view`` is the recorded camera (one of the View panel's views)."""
    from grasp_explorer.engine import decompose, load_model
    from grasp_explorer.engine.paper_basis import from_paper
    from grasp_explorer.frontend.scene import LABEL_GROUPS, NAMED_VIEWS
    from grasp_explorer.api.routes.export import ExportHtmlOptions

    hand = "bicchi_7_2_two_joint_hand"
    r = client.post("/api/export/html", json={"preset": hand, "y": [-0.3, 0], "basis": "paper",
                                              "options": {"labels": ["contacts"], "view": "top"}})
    assert r.status_code == 200, r.text[:500]
    y = from_paper(decompose(load_model(read_preset(hand))), "E", [-0.3, 0])
    text = html.unescape(r.text)
    assert "y in the paper's basis = (-0.3 N, 0 N)" in text
    assert re.search(rf"y1 \([^)]*\) = {re.escape(f'{y[0]:.3g}')} N", text), re.findall(r"y1 \([^<]*", text)
    assert re.findall(r"labels: [^<]*", text) == ["labels: contacts"]
    d = _camera(recording(r.text))
    assert d[2] > 0.999, d  # looking down from +z
    d0 = _camera(recording(client.post("/api/export/html", json={"preset": hand, "y": [-0.3, 0]}).text))
    assert d0[2] < 0.99, d0  # the fitted view (the default) is another one
    side = _camera(recording(client.post("/api/export/html", json={"preset": hand, "options": {"view": "side"}}).text))
    assert side[0] > 0.999, side  # from +x
    # The same state given in the engine's basis: the same engine coordinates in the caption.
    same = client.post("/api/export/html", json={"preset": hand, "y": list(map(float, y))})
    engine_lines = lambda page: re.findall(r"[yz]\d \([^)]*\) = [^<]*", html.unescape(page))
    assert engine_lines(same.text) == engine_lines(r.text) and len(engine_lines(r.text)) == 2 + 4
    # The REST schema offers exactly the explorer's label groups and views.
    fields = ExportHtmlOptions.model_json_schema()["properties"]
    assert set(fields["labels"]["anyOf"][0]["items"]["enum"]) == {key for key, _ in LABEL_GROUPS}
    assert set(fields["view"]["anyOf"][0]["enum"]) == set(NAMED_VIEWS)


@pytest.mark.parametrize("body, loc", [
    ({"preset": PID, "options": {"labels": ["colour"]}}, ["body", "options", "labels", 0]),
    ({"preset": PID, "options": {"view": "back"}}, ["body", "options", "view"]),
    ({"preset": PID, "basis": "both"}, ["body", "basis"]),
    ({"preset": "two_arm_hug", "basis": "paper", "y": [1, 0, 0, 0, 0, 0, 0, 0]}, ["body", "basis"]),
    ({"preset": PID, "basis": "paper", "z": [1, 0, 0]}, ["body", "basis"]),  # no P printed for §7.4
])
def test_rest_refuses_a_bad_basis_label_or_view(client, body, loc):
    r = client.post("/api/export/html", json=body)
    assert r.status_code == 422, r.text[:300]
    assert loc in [p["loc"] for p in r.json()["detail"]], r.json()


def test_cli_takes_the_basis_labels_and_view(tmp_path, capsys):
    out = tmp_path / "hand.html"
    assert main(["export-html", "--preset", "bicchi_7_2_two_joint_hand", "--y=-0.3,0", "--basis", "paper",
                 "--labels", "none", "--view", "side", "-o", str(out)]) == 0
    page = html.unescape(out.read_text(encoding="utf-8"))
    assert "y in the paper's basis = (-0.3 N, 0 N)" in page and re.findall(r"labels: [^<]*", page) == ["labels: none"]
    assert main(["export-html", "--preset", PID, "--labels", "contacts,elbows", "-o", str(tmp_path / "x.html")]) == 2
    assert "labels" in capsys.readouterr().err
    # The flags offer exactly the explorer's views.
    from grasp_explorer.cli import _parser
    from grasp_explorer.frontend.scene import NAMED_VIEWS

    sub = next(a for a in _parser()._actions if a.dest == "cmd").choices["export-html"]
    assert tuple(next(a for a in sub._actions if a.dest == "view").choices) == NAMED_VIEWS


def test_the_share_tab_exports_in_the_basis_its_sliders_show():
    """A tab that shows §7.2's sliders in the paper's basis exports y as the paper prints it (the caption
    gives both bases); with a preload, which §7.2 prints no basis for, it exports in the engine's."""
    from grasp_explorer.frontend.export import caption, session_for
    from support import offline_tab

    with offline_tab() as tab:
        tab.do(lambda: tab.session.load_preset("bicchi_7_2_two_joint_hand"), camera=True)
        s = tab.session
        tab.view_state.coordinates = "paper"  # the Explore tab's basis (the tab's view state)
        s.set_y_in("paper", [-0.3, 0.0])
        req = tab.share.request()
        assert req.basis == "paper" and np.allclose(req.y, [-0.3, 0.0]) and req.z is None
        again = session_for(req)
        assert np.allclose(again.y, s.y) and again.shown_basis == "paper"
        values = caption(again, req.arrows).values
        assert "y in the paper's basis = (-0.3 N, 0 N)" in values, values
        s.z = np.array([0.0, 0.5, 0.0, 0.0])
        req = tab.share.request()
        assert req.basis == "engine" and np.allclose(req.y, s.y) and np.allclose(req.z, s.z)
        assert np.allclose(session_for(req).response().t, s.response().t)

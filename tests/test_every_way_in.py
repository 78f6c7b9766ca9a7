"""Every way in is bounded (issue 22): JSON nested too deeply is a message wherever the explorer
reads it, the OpenAPI schema says "exactly one of" model/matrices/preset, and the model store
keeps a quota per tab so that one tab cannot push everyone's links out."""

from __future__ import annotations

import json
from types import SimpleNamespace

import jsonschema_rs
import pytest
from fastapi.testclient import TestClient

from grasp_explorer.api.errors import body_parse_problem
from grasp_explorer.engine.errors import MAX_JSON_DEPTH, NESTED_JSON, json_depth, nested_json_text
from grasp_explorer.frontend.inputs import InputError
from grasp_explorer.frontend.model_store import (MAX_MODELS, MAX_OWNER_MODELS, ModelStore, ModelStoreError,
                                                 canonical_json, model_hash)
from grasp_explorer.frontend.sweep_table import read_table
from grasp_explorer.frontend.text import md_text
from grasp_explorer.frontend.uploads import read_json_upload
from grasp_explorer.main import build_app
from grasp_explorer.presets import preset_path

DEEP_ARRAYS = "[" * 100_000 + "]" * 100_000
DEEP_OBJECTS = '{"a":' * 100_000 + "1" + "}" * 100_000
#: Under the JSON decoder's recursion limit, over what copying the parsed value survives.
DECODED_BUT_DEEP = '{"a":' * 900 + "1" + "}" * 900
#: The explorer's text, as the REST API's message says it about a body.
NESTED_FILE = "JSON nested too deeply: the file's arrays and objects nest beyond"


def nested(depth: int):
    """``[[…[1]…]]``, ``depth`` lists deep, built without recursion."""
    value: object = 1
    for _ in range(depth):
        value = [value]
    return value


# ------------------------------------------------------------------ nested JSON in the explorer
def test_json_depth_counts_containers_without_recursion():
    assert [json_depth(v) for v in (1, "x", [], [1], {"a": [1, {"b": 2}]}, [[], [[]]])] == [0, 0, 1, 1, 3, 3]
    assert json_depth(nested(100_000)) == 100_000  # far past the recursion limit
    assert json_depth(nested(100_000), limit=10) == 11  # stops at the first level past the limit
    assert json_depth(nested(10), limit=10) == 10


@pytest.mark.parametrize("text", [DEEP_ARRAYS, DEEP_OBJECTS, DECODED_BUT_DEEP, json.dumps(nested(MAX_JSON_DEPTH + 1))])
def test_an_upload_nested_too_deeply_is_an_input_error_saying_so(text):
    with pytest.raises(InputError) as err:
        read_json_upload(text.encode(), "deep.json")
    assert str(err.value).startswith("deep.json: " + NESTED_FILE)


def test_an_upload_as_deep_as_allowed_and_other_bad_files():
    assert json_depth(read_json_upload(json.dumps(nested(MAX_JSON_DEPTH)).encode(), "ok.json")) == MAX_JSON_DEPTH
    for data, says in ((b"\xff{}", "not UTF-8"), (b'{"contacts": [', "not a JSON file"),
                       (b"1" * 5000, "not a JSON file")):  # 5000 digits: more than Python converts to an int
        with pytest.raises(InputError, match=says):
            read_json_upload(data, "bad.json")


def test_the_rest_api_and_the_explorer_say_the_same_about_nesting():
    api = body_parse_problem(RecursionError())["msg"]
    assert api == nested_json_text("the body") and api.startswith(NESTED_JSON + ": the body's arrays and objects")
    with pytest.raises(InputError) as err:
        read_json_upload(DEEP_ARRAYS.encode(), "deep.json")
    assert NESTED_JSON in str(err.value) and api.split("beyond")[0].replace("body", "file") in str(err.value)


@pytest.mark.parametrize("sweep", [DEEP_ARRAYS, DECODED_BUT_DEEP])
def test_a_sweep_table_nested_too_deeply_says_so(sweep):
    data = f"# grasp-explorer sweep {sweep}\npoint,e\n0,1\n".encode()
    with pytest.raises(InputError) as err:
        read_table(data, "deep.csv")
    assert str(err.value).startswith("deep.csv: " + NESTED_FILE)


def test_a_model_nested_too_deeply_is_not_stored():
    with pytest.raises(ModelStoreError, match="JSON nested too deeply"):
        ModelStore().put({"contacts": nested(100_000)})
    with pytest.raises(ModelStoreError, match="JSON nested too deeply"):
        canonical_json({"a": nested(MAX_JSON_DEPTH)})


def upload_to(tab, panel, name: str, data: bytes) -> str:
    """Upload ``data`` as ``name`` through ``panel``'s upload callback (guarded, as the button's);
    the panel's message."""
    real = panel.upload
    panel.upload = SimpleNamespace(value=SimpleNamespace(name=name, content=data))
    try:
        tab.guarded(lambda _: panel.uploaded())(None)
    finally:
        panel.upload = real
    return tab.error_md.content if tab.error_md.visible else ""


@pytest.mark.parametrize("text", [DEEP_ARRAYS, DEEP_OBJECTS, DECODED_BUT_DEEP])
def test_the_build_tab_says_an_upload_is_nested_too_deeply(tab, text):
    model = tab.session.model
    shown = upload_to(tab, tab.build, "deep.json", text.encode())
    assert md_text(NESTED_FILE) in shown and "internal error" not in shown, shown
    assert tab.session.model is model  # nothing changed
    shown = upload_to(tab, tab.build, "digits.json", b"1" * 5000)
    assert "not a JSON file" in shown and "internal error" not in shown, shown


def test_the_sweep_tab_says_a_table_is_nested_too_deeply(tab):
    shown = upload_to(tab, tab.sweep, "deep.csv", f"# grasp-explorer sweep {DEEP_OBJECTS}\npoint\n0\n".encode())
    assert md_text(NESTED_FILE) in shown and "internal error" not in shown, shown


def test_a_deeply_nested_upload_shows_the_message_in_the_browser(browser, app_server, tmp_path):
    from support import wait_ms
    from support import open_tab, shot, tab_of

    app, srv = app_server
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    model = tab.session.model
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Files", exact=True).first.click()
    deep = tmp_path / "deep.json"
    deep.write_text(DEEP_ARRAYS)
    page.locator("input[type=file]").first.set_input_files(str(deep))
    page.get_by_text("JSON nested too deeply").first.wait_for(timeout=wait_ms(15_000))
    assert page.get_by_text("internal error").count() == 0
    shot(page, "22_upload_nested_too_deeply")
    assert tab.session.model == model
    page.close()


# ------------------------------------------------------------------ the schema's "exactly one of"
SYSTEM_ROUTES = ["/api/decompose", "/api/command", "/api/optimize", "/api/dynamics", "/api/simulate"]
SYSTEM_ONE_OF = [{"required": ["model"], "properties": {"model": {"type": "object"}}},
                 {"required": ["matrices"], "properties": {"matrices": {"type": "object"}}},
                 {"required": ["preset"], "properties": {"preset": {"type": "string"}}}]
EXPORT_ONE_OF = [SYSTEM_ONE_OF[0], SYSTEM_ONE_OF[2]]


@pytest.fixture(scope="module")
def api():
    with TestClient(build_app(explorer=False), base_url="http://127.0.0.1", raise_server_exceptions=False) as c:
        yield c


def request_schema(openapi: dict, path: str) -> dict:
    ref = openapi["paths"][path]["post"]["requestBody"]["content"]["application/json"]["schema"]["$ref"]
    return openapi["components"]["schemas"][ref.rsplit("/", 1)[1]]


def test_every_request_naming_a_system_says_exactly_one_of_in_its_schema(api):
    openapi = api.get("/openapi.json").json()
    for path in SYSTEM_ROUTES:
        assert request_schema(openapi, path)["oneOf"] == SYSTEM_ONE_OF, path
    assert request_schema(openapi, "/api/export/html")["oneOf"] == EXPORT_ONE_OF
    assert request_schema(openapi, "/api/export/figure")["oneOf"] == EXPORT_ONE_OF
    # Every request body with a preset says it (a route added later too).
    for path, ops in openapi["paths"].items():
        body = ops.get("post", {}).get("requestBody")
        if body and "$ref" in body["content"].get("application/json", {}).get("schema", {}):  # (an upload's: raw bytes)
            schema = request_schema(openapi, path)
            assert "preset" not in schema["properties"] or "oneOf" in schema, path


PID = preset_path("bicchi_7_1_simple_gripper").stem


@pytest.mark.parametrize("body, valid", [
    ({}, False), ({"preset": PID}, True), ({"model": {}}, True), ({"matrices": {}}, True),
    ({"model": {}, "preset": PID}, False), ({"model": None, "matrices": None, "preset": PID}, True),
    ({"model": None}, False),
])
def test_the_schema_s_one_of_reads_a_body_as_the_server_does(api, body, valid):
    """A body the oneOf refuses is the server's "give exactly one of"; one it accepts is not (a null
    counts as not given, for both)."""
    schema = {"oneOf": request_schema(api.get("/openapi.json").json(), "/api/decompose")["oneOf"]}
    assert jsonschema_rs.is_valid(schema, body) is valid
    r = api.post("/api/decompose", json=body)
    says_one_of = r.status_code == 422 and "give exactly one of" in json.dumps(r.json()["detail"])
    assert says_one_of is not valid, r.text


@pytest.mark.parametrize("path", SYSTEM_ROUTES + ["/api/export/html", "/api/export/figure"])
def test_an_empty_body_is_a_422_naming_what_is_missing(api, path):
    r = api.post(path, json={})
    assert r.status_code == 422, r.text
    (problem,) = r.json()["detail"]
    names = ("'model'", "'preset'") + (("'matrices'",) if path in SYSTEM_ROUTES else ())
    assert problem["msg"].startswith("give exactly one of") and all(n in problem["msg"] for n in names), problem
    # A null counts as not given, as the schema's oneOf reads it.
    assert api.post(path, json={"model": None}).status_code == 422


def test_an_export_of_a_model_nested_too_deeply_is_a_422(api):
    """Decodable, but too deep to be sent to a worker (pickling recurses): a 422, not a 500."""
    body = '{"model":' + DECODED_BUT_DEEP + "}"
    r = api.post("/api/export/html", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["body"] and NESTED_JSON in problem["msg"], problem


# ------------------------------------------------------------------ the model store's quota per tab
def numbered(n: int) -> dict:
    return {"name": f"model {n}"}


def model_key(n: int) -> str:
    return model_hash(numbered(n))


def test_one_tab_storing_1000_models_leaves_every_other_tab_s_links():
    store = ModelStore()
    others = {owner: [store.put(numbered(1_000_000 + 100 * owner + k), owner=owner) for k in range(5)]
              for owner in range(2, 9)}
    hog = store.for_owner(1)  # as a tab uses the store
    keys = [hog.put(numbered(n)) for n in range(1000)]
    for owner, links in others.items():
        assert all(k in store for k in links), owner
        assert store.owned_by(owner) == links
    assert store.owned_by(1) == keys[-MAX_OWNER_MODELS:]  # its own latest: the oldest went first
    assert len(store) == 7 * 5 + MAX_OWNER_MODELS and store.evicted == 1000 - MAX_OWNER_MODELS


def test_the_store_s_limits_hold_with_many_owners():
    store = ModelStore()
    for owner in range(40):  # 40 tabs at their quota: 1280 models for a store of 256
        for k in range(MAX_OWNER_MODELS):
            store.put(numbered(1000 * owner + k), owner=owner)
            assert len(store) <= MAX_MODELS
    assert len(store) == MAX_MODELS
    # Full, the store is shared evenly (256 models for 40 tabs: 6 or 7 each), each tab keeping its latest.
    counts = [len(store.owned_by(o)) for o in range(40)]
    assert sum(counts) == MAX_MODELS and max(counts) - min(counts) <= 1, counts
    assert all(store.owned_by(o) == [model_key(1000 * o + k) for k in range(MAX_OWNER_MODELS - counts[o],
                                                                              MAX_OWNER_MODELS)] for o in range(40))
    size = len(canonical_json(numbered(0)))
    small = ModelStore(max_models=100, max_bytes=10 * size, max_owner_bytes=4 * size)
    for n in range(30):
        small.put(numbered(n), owner=n % 3)
        assert small.total_bytes <= 10 * size
        assert all(small.owner_bytes(o) <= 4 * size for o in range(3))


def test_a_full_store_takes_from_the_owner_with_the_most_models():
    store = ModelStore(max_models=10, max_owner_models=8)
    a = [store.put(numbered(n), owner="a") for n in range(8)]
    b = [store.put(numbered(100 + n), owner="b") for n in range(2)]
    c = store.put(numbered(200), owner="c")  # 11 models: "a", with 8, gives up its oldest
    assert len(store) == 10 and a[0] not in store and all(k in store for k in a[1:] + b + [c])
    d = store.put(numbered(300), owner="d")  # again "a" (7 models to b's 2)
    assert a[1] not in store and d in store and store.evicted == 2


def test_a_model_re_stored_or_read_is_marked_used():
    store = ModelStore(max_owner_models=3)
    m = [store.put(numbered(n), owner="a") for n in range(3)]
    assert store.put(numbered(0), owner="a") == m[0]  # stored again: the most recently used
    m.append(store.put(numbered(3), owner="a"))  # over the quota: m[1] goes, not m[0]
    assert m[1] not in store and m[0] in store and m[2] in store
    assert store.get(m[2]) == numbered(2)  # read for a link: used
    m.append(store.put(numbered(4), owner="a"))  # m[0] goes
    assert m[0] not in store and store.owned_by("a") == [m[3], m[2], m[4]]


def test_a_model_two_tabs_stored_counts_for_both_and_stays_while_one_holds_it():
    store = ModelStore(max_owner_models=2)
    x, y = store.put(numbered(0), owner="a"), store.put(numbered(1), owner="a")
    assert store.put(numbered(0), owner="b") == x and store.owners_of(x) == {"a", "b"}
    assert store.owned_by("b") == [x] and store.owner_bytes("b") == len(canonical_json(numbered(0)))
    store.put(numbered(2), owner="a")  # "a" gives up y (x was used since)
    store.put(numbered(3), owner="a")  # and now its claim on x: "b" still holds it
    assert y not in store and x in store and store.owners_of(x) == {"b"} and store.evicted == 1
    assert x not in store.owned_by("a") and len(store.owned_by("a")) == 2


def test_the_model_being_stored_is_never_the_one_dropped():
    size = len(canonical_json(numbered(0)))
    store = ModelStore(max_model_bytes=size, max_bytes=size, max_owner_bytes=size)
    for n in range(3):
        key = store.put(numbered(n), owner=n % 2)
        assert key in store and len(store) == 1 and store.total_bytes <= size


def test_a_tab_stores_its_links_under_its_own_id():
    import viser

    from grasp_explorer.frontend.app import free_port
    from grasp_explorer.frontend.panels.teach import Classroom, PresenterRegistry
    from grasp_explorer.frontend.tab import Tab
    from support import FakeClient

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    store = ModelStore()
    client = FakeClient(server)
    client.client_id = 7
    tab = Tab(client, classroom=Classroom(PresenterRegistry(), store))
    try:
        contact = tab.session.contact_names()[0]
        tab.do(lambda: tab.session.update_contact(contact, friction=0.9))
        query = tab.teach.link()
        key = query.split("model=")[1].split("&")[0]
        assert store.owners_of(key) == {7} and store.owned_by(7) == [key]
    finally:
        tab.close()
        server.stop()

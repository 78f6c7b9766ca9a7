"""Links to a state without a browser: parsing and formatting queries, their limits, capturing and
applying a session's state, and the model store's limits (grasp_explorer.frontend.state, .model_store)."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.model_store import ModelStore, ModelStoreError, canonical_json, model_hash
from grasp_explorer.frontend.session import Session
from grasp_explorer.frontend.state import (BASES, MAX_FIELDS, MAX_QUERY_CHARS, MAX_VALUES, Basis, LinkState, apply,
                                           capture, format_query, parse_query)
from grasp_explorer.presets import DEFAULT_MODEL, read_preset

HAND = "bicchi_7_2_two_joint_hand"
EPS = np.finfo(float).eps


def test_the_issue_s_example_parses():
    state, problems = parse_query("?preset=bicchi_7_2_two_joint_hand&y=0.5,0")
    assert problems == []
    assert state == LinkState(preset=HAND, y=(0.5, 0.0))


@pytest.mark.parametrize("state", [
    LinkState(preset=HAND, y=(0.5, -0.25)),
    LinkState(preset=HAND, y=(1e-7, 3.0), z=(2.5,), w=(0.0, -1.0, 0.0, 0.1, 0.0, 0.0)),
    LinkState(model="ab" * 32, y=(0.3,)),
    LinkState(preset=DEFAULT_MODEL),
    LinkState(),
])
def test_format_and_parse_round_trip(state):
    query = format_query(state)
    assert parse_query(query) == (state, [])


def test_a_link_carries_numbers_as_shown_not_their_last_bits():
    """0.1 + 0.2 is linked as 0.3 (12 significant digits: grasp_explorer.frontend.rounding), and that
    link reads and writes back as itself (tests/test_units.py checks the rule on random vectors)."""
    query = format_query(LinkState(model="ab" * 32, y=(0.1 + 0.2, -0.0)))
    assert query.endswith("y=0.3,0")
    assert format_query(parse_query(query)[0]) == query


@pytest.mark.parametrize("query, names", [
    ("preset=no_such_preset", ["preset"]),
    ("preset=" + HAND + "&y=1,abc", ["y: entry 2 is not a number"]),
    ("preset=" + HAND + "&y=nan", ["y: entry 1 must be finite"]),
    ("preset=" + HAND + "&y=1e13", ["y: entry 1 must be finite and within"]),
    ("preset=" + HAND + "&w=", ["w: entry 1 is not a number"]),
    ("preset=" + HAND + "&preset=" + DEFAULT_MODEL, ["preset: given more than once"]),
    ("model=xyz", ["model: not a model hash"]),
    ("preset=" + HAND + "&model=" + "0" * 64, ["preset, model: give one of them"]),
    ("preset=" + HAND + "&colour=red", ["'colour': unknown parameter"]),
    ("preset=" + HAND + "&basis=mine", ["basis: unknown basis 'mine'"]),
])
def test_bad_parameters_are_named(query, names):
    _, problems = parse_query(query)
    for name in names:
        assert any(p.startswith(name) for p in problems), (name, problems)


def test_a_bad_preset_drops_the_vectors_that_belong_to_it():
    state, problems = parse_query("preset=nope&y=1,2")
    assert state.empty
    assert any(p.startswith("y: not applied") for p in problems)


def test_limits_of_a_query():
    state, problems = parse_query("y=" + ",".join(["1"] * (MAX_VALUES + 1)))
    assert state.y is None and problems[0].startswith(f"y: at most {MAX_VALUES} numbers")
    assert parse_query("y=" + ",".join(["1"] * MAX_VALUES))[0].y == (1.0,) * MAX_VALUES
    state, problems = parse_query("y=" + "1" * (MAX_QUERY_CHARS + 1))
    assert state.empty and "longer than" in problems[0]
    state, problems = parse_query("&".join(f"a{k}=1" for k in range(MAX_FIELDS + 1)))
    assert state.empty and f"more than {MAX_FIELDS} parameters" in problems[0]
    # Viser's own parameters and the access token are not ours: passed over in silence.
    assert parse_query("darkMode&token=abcdefgh&preset=" + HAND) == (LinkState(preset=HAND), [])


def test_capture_and_apply_a_preset_state():
    store = ModelStore()
    s = Session.from_preset(HAND)
    s.y = np.array([0.5, -0.125])
    s.wrench = np.array([0.0, -2.0, 0.0, 0.0, 0.0, 0.25])
    state = capture(s, store)
    assert state.preset == HAND and state.model is None and len(store) == 0
    t = Session.from_preset(DEFAULT_MODEL)
    assert apply(t, parse_query(format_query(state))[0], store) == []
    assert t.preset == HAND and t.history == []  # a tab opened on a link has nothing to undo
    np.testing.assert_array_equal(t.y, s.y)
    np.testing.assert_array_equal(t.wrench, s.wrench)
    np.testing.assert_allclose(t.response().t, s.response().t)


def test_zero_sliders_and_the_model_s_load_are_left_out():
    s = Session.from_preset(HAND)
    assert format_query(capture(s, ModelStore())) == f"preset={HAND}"


def test_an_edited_model_is_linked_by_its_hash():
    store = ModelStore()
    s = Session.from_preset(HAND)
    assert s.update_contact(s.contact_names()[0], friction=0.8)
    s.y = np.array([0.25, 0.0])
    state = capture(s, store)
    assert state.preset is None and state.model == model_hash(s.model) and state.model in store
    t = Session.from_preset(DEFAULT_MODEL)
    assert apply(t, parse_query(format_query(state))[0], store) == []
    assert t.model == s.model and t.preset is None
    np.testing.assert_array_equal(t.y, s.y)


def test_an_unknown_hash_or_wrong_sizes_give_messages_and_keep_the_session():
    store = ModelStore()
    t = Session.from_preset(DEFAULT_MODEL)
    before = t.model
    problems = apply(t, LinkState(model="f" * 64, y=(1.0,)), store)
    assert problems[0].startswith("model: no model ffffffffffff… is stored") and "restarts" in problems[0]
    assert problems[1].startswith("y: not applied")
    assert t.model is before
    problems = apply(t, LinkState(preset=HAND, y=(1.0, 2.0, 3.0), w=(1.0, 2.0)), store)
    assert t.preset == HAND and not np.any(t.y)
    assert problems[0].startswith("y: this model has 2 active internal forces (e); the link gives 3 numbers")
    assert problems[1].startswith("w: the wrench is 6 numbers")


def test_a_planar_model_takes_a_three_number_wrench():
    planar = "prattichizzo_1996_case_1"
    assert read_preset(planar)["planar"]
    s = Session.from_preset(planar)
    assert apply(s, LinkState(preset=planar, w=(0.0, -1.0, 0.5)), ModelStore()) == []
    np.testing.assert_array_equal(s.wrench, [0.0, -1.0, 0.5])
    assert apply(s, LinkState(preset=planar, w=(0.0,) * 6), ModelStore())[0].startswith("w: a planar model's wrench")


def test_a_basis_added_to_BASES_converts_both_ways():
    BASES["doubled"] = Basis("twice the engine's coordinates", lambda s, k, v: v / 2, lambda s, k, v: v * 2)
    try:
        s = Session.from_preset(HAND)
        s.y = np.array([0.5, 0.25])
        state = capture(s, ModelStore(), basis="doubled")
        assert state.y == (1.0, 0.5) and "basis=doubled" in format_query(state)
        t = Session.from_preset(HAND)
        assert apply(t, parse_query(format_query(state))[0], ModelStore()) == []
        np.testing.assert_array_equal(t.y, s.y)
    finally:
        del BASES["doubled"]



def test_a_link_in_the_paper_s_basis_opens_the_paper_s_numbers():
    """§7.2's lesson command, y = (−0.3, 0) in the paper's printed E, as a link: the tab opens with the
    engine's y that gives the same t, its sliders in the paper's basis; a link taken from that tab is in
    the paper's basis again and round-trips."""
    s = Session.from_preset(HAND)
    state, problems = parse_query(f"?preset={HAND}&y=-0.3,0&basis=paper")
    assert problems == [] and state.basis == "paper"
    assert apply(s, state, ModelStore()) == []
    assert s.shown_basis == "paper"
    E, E_paper = s.decomposition.E, np.array(read_preset(HAND)["paper_basis"]["E"], float).T
    # E y = E_paper y_paper: mathematically equal, to 1e-9 of the size of the printed sum.
    np.testing.assert_allclose(E @ s.y, E_paper @ np.array([-0.3, 0.0]), rtol=0,
                               atol=1e-9 * (np.abs(E_paper) @ [0.3, 0.0]).max())
    back = capture(s, ModelStore())
    assert back.basis == "paper"
    # y -> paper -> engine -> paper: the rounding of a round trip through R = from_paper, eps cond(R) |y|.
    R = s.decomposition.paper_basis.E.from_paper
    np.testing.assert_allclose(back.y, (-0.3, 0.0), rtol=0, atol=100 * EPS * np.linalg.cond(R) * 0.3)
    assert "basis=paper" in format_query(back)
    s.shown_basis = "engine"
    assert capture(s, ModelStore()).basis == "engine"


def test_a_paper_basis_link_on_a_model_without_one_is_named():
    s = Session.from_preset("two_arm_hug")
    state, _ = parse_query("?preset=two_arm_hug&y=1,0,0,0,0,0,0,0&basis=paper")
    problems = apply(s, state, ModelStore())
    assert len(problems) == 1 and problems[0].startswith("y: ") and "paper" in problems[0]
    assert s.shown_basis == "engine" and not np.any(s.y)

def test_the_model_store_is_content_addressed_and_bounded():
    a, b = read_preset(HAND), read_preset(DEFAULT_MODEL)
    reordered = dict(reversed(list(a.items())))
    assert canonical_json(a) == canonical_json(reordered) and model_hash(a) == model_hash(reordered)
    size = len(canonical_json(b))
    store = ModelStore(max_model_bytes=size, max_models=3, max_bytes=10 * size)
    key = store.put(b)
    assert store.get(key) == b and store.get(key) is not store.get(key)  # fresh copies
    with pytest.raises(ModelStoreError, match="at most"):
        ModelStore(max_model_bytes=size - 1).put(b)
    keys = [store.put({"n": k}) for k in range(3)]  # 4 models > 3: the least recently used (b) goes
    assert len(store) == 3 and store.get(key) is None and store.evicted == 1
    store.get(keys[0])  # used: the next to go is keys[1]
    store.put({"n": 99})
    assert store.get(keys[1]) is None and store.get(keys[0]) == {"n": 0}
    # The byte limit: models dropped until the total fits.
    small = ModelStore(max_model_bytes=size, max_models=100, max_bytes=int(2.5 * size))
    for m in (a, b, {**b, "name": "another"}):
        small.put(m)
    assert small.total_bytes <= 2.5 * size and len(small) == 2
    assert store.get("not a hash") is None and store.get("A" * 64) is None
    with pytest.raises(ModelStoreError, match="not plain JSON"):
        store.put({"x": float("nan")})


def test_the_page_carries_the_query_to_the_websocket_before_viser_s_script():
    from grasp_explorer.frontend.web import CLIENT_BUILD, PAGE_SCRIPT, explorer_html

    original = (CLIENT_BUILD / "index.html").read_text(encoding="utf-8")
    page = explorer_html(original)
    assert page.find("<script") == page.index(PAGE_SCRIPT)  # the first script of the page: before viser's
    assert page.replace(PAGE_SCRIPT, "") == original
    assert '"set_server"' in PAGE_SCRIPT and "window.location.search" in PAGE_SCRIPT
    with pytest.raises(RuntimeError, match="no script"):
        explorer_html("<html><body></body></html>")

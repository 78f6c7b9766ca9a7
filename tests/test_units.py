"""Units and numbers without a browser: every number field of the panel names its unit (in the model's
units), the readouts carry units, the Dynamics plots have one quantity per axis with signed ticks,
links and downloads carry numbers at the precision shown (grasp_explorer.frontend.rounding), and the
Dynamics tab's CSV (grasp_explorer.frontend.dynamics_plots, .units, .field_units)."""

from __future__ import annotations

import csv
import doctest
import io
import json
import math
import re

import numpy as np
import pytest
import viser
from hypothesis import given, settings
from hypothesis import strategies as st

import support
from grasp_explorer.frontend import dynamics_plots, rounding, units
from grasp_explorer.frontend.dynamics_plots import MINUS, axis_ticks, charts, series_csv, tick_text
from grasp_explorer.frontend.model_store import ModelStore
from grasp_explorer.frontend.panels.build import move_item
from grasp_explorer.frontend.rounding import DIGITS, clean_json, json_bytes, number_text, shown_values, vector_text
from grasp_explorer.frontend.session import Session
from grasp_explorer.frontend.state import LinkState, apply, capture, format_query, parse_query
from grasp_explorer.frontend.units import Units

LIMB = "bicchi_7_4_limb_and_chest"
#: Number fields that are pure numbers (no unit to name): a factor, a count, a coefficient, a unit vector.
PURE_NUMBERS = {"Arrow scale": "a factor of the arrows' length", "Magnification": "a factor",
                "Speed": "a factor of real time", "Samples": "a count", "Pyramid facets": "a count",
                "Friction μ": "a coefficient", "Friction μ (new)": "a coefficient",
                "Joints per finger": "a count", "Contact normal": "a unit vector", "Joint axis": "a unit vector",
                "Point": "an index"}
NUMBER_FIELDS = (viser.GuiNumberHandle, viser.GuiSliderHandle, viser.GuiVector3Handle, viser.GuiVector2Handle)


def test_the_modules_examples_run():
    for module in (rounding, dynamics_plots, units):
        result = doctest.testmod(module, report=False)
        assert result.failed == 0 and result.attempted > 0 or module is units, module.__name__


# ------------------------------------------------------------------------------------- the rule
def test_the_issue_s_numbers_are_written_as_shown():
    assert vector_text([-3.0, 1.9999999999999998, -3.0]) == "-3,2,-3"
    assert vector_text([-0.0, -50.000000000000014]) == "0,-50"
    assert number_text(-0.0) == "0" and "-0" not in vector_text([-0.0, 1.0])
    assert clean_json({"p": [-50.000000000000014, -0.0, 3e-15], "m": -0.0, "n": 2}) == {"p": [-50.0, 0.0, 0.0],
                                                                                       "m": 0.0, "n": 2}


def _near(x: float, ulps: int) -> float:
    """``x`` moved by ``ulps`` units in the last place."""
    for _ in range(abs(ulps)):
        x = math.nextafter(x, math.inf if ulps > 0 else -math.inf)
    return x


def _significant(text: str) -> int:
    """The significant digits of a number written as text (those from its first to its last nonzero digit)."""
    digits = re.sub(r"\D", "", text.lower().split("e")[0]).strip("0")
    return len(digits)


#: Vectors a link or a download may carry: near-integers (a few ulps off), negative zeros, decimals
#: and floats of any size within the links' bound.
_entry = st.one_of(
    st.builds(_near, st.integers(-1000, 1000).map(float), st.integers(-4, 4)),
    st.just(-0.0),
    st.decimals(-1e4, 1e4, places=6, allow_nan=False, allow_infinity=False).map(float),
    st.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False),
)
vectors = st.lists(_entry, min_size=1, max_size=8)


@settings(max_examples=400, deadline=None)
@given(vectors)
def test_a_link_s_numbers_are_a_fixed_point(values):
    """encode -> decode -> encode gives the same query; the decoded numbers are the rule's rounding of
    the originals (no −0, within half a unit of the 12th digit of the largest)."""
    state = LinkState(preset=LIMB, y=tuple(values))
    query = format_query(state)
    back, problems = parse_query(query)
    assert problems == []
    assert format_query(back) == query
    assert back.y == shown_values(values)
    largest = max(abs(v) for v in values)
    quantum = 10.0 ** (math.floor(math.log10(largest)) - DIGITS + 1) if largest else 0.0
    for x, y in zip(values, back.y):
        assert abs(x - y) <= 5.0001 * quantum  # half a unit of the 12th digit (of the decade above, at worst)
        assert math.copysign(1.0, y) > 0 or y != 0  # no −0
    assert all(_significant(v) <= DIGITS for v in query.split("y=")[1].split(","))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.decimals(-20, 20, places=3, allow_nan=False, allow_infinity=False).map(float),
                min_size=3, max_size=3))
def test_a_paper_basis_link_survives_the_engine_s_basis(values):
    """§7.4's y in the paper's basis: applied (into the engine's basis) and captured again (back into
    the paper's), the link is the same text: the basis change's rounding noise never reaches it."""
    query = format_query(LinkState(preset=LIMB, y=tuple(values), basis="paper"))
    s = Session.from_preset(LIMB)
    state, problems = parse_query(query)
    assert problems == [] and apply(s, state, ModelStore()) == []
    again = format_query(capture(s, ModelStore(), basis="paper"))
    assert again == query or not any(values)  # (a zero y is not written at all)


def test_the_paper_s_y_is_linked_as_printed():
    s = Session.from_preset(LIMB)
    s.set_y_in("paper", np.array([-3.0, 2.0, -3.0]))
    query = format_query(capture(s, ModelStore(), basis="paper"))
    assert "y=-3,2,-3" in query, query


def test_an_opened_link_shows_its_numbers_on_the_sliders():
    """The decoded link's numbers are what the panel's sliders show (the rule's rounding of the slider
    values), in the link's basis."""
    from grasp_explorer.frontend.tab import Tab

    server = viser.ViserServer(host="127.0.0.1", port=support.free_port(), verbose=False)
    try:
        tab = Tab(support.FakeClient(server), f"preset={LIMB}&y=-3,2,-3&basis=paper")
        try:
            shown = [h.value for h in tab.explore.sliders if isinstance(h, viser.GuiSliderHandle)][:3]
            assert shown_values(shown) == (-3.0, 2.0, -3.0)
            assert tab.teach.link().endswith("y=-3,2,-3&basis=paper")
        finally:
            tab.close()
    finally:
        server.stop()


def test_the_downloaded_model_has_no_rounding_noise(tab):
    tab._preset_chosen("bicchi_7_2_two_joint_hand")
    s = tab.session
    name = s.contact_names()[0]
    move_item(s, name, position=[-50.000000000000014, -0.0, 1e-17])
    sent = []
    tab.client.send_file_download = lambda *a, **k: sent.append(a)
    try:
        tab.build.send_model()
    finally:
        del tab.client.send_file_download
    text = sent[0][1].decode("utf-8")
    assert "-0.0" not in text and "50.000000000000014" not in text
    others = [c for c in s.model["contacts"] if c["name"] != name]
    assert [c for c in json.loads(text)["contacts"] if c["name"] != name] == others  # the rest exactly
    model = json.loads(text)
    position = next(c["position"] for c in model["contacts"] if c["name"] == name)
    assert position == [-50.0, 0.0, 0.0]
    assert json_bytes(model) == sent[0][1]  # the rule is a fixed point on files too


@settings(max_examples=300, deadline=None)
@given(vectors)
def test_a_model_file_s_numbers_are_a_fixed_point_that_drops_only_noise(values):
    """A downloaded model's vector: written twice gives the same numbers; a number is changed only
    when it is within rounding noise (15 digits) of its 12-digit rounding, and −0 never stays."""
    once = clean_json(list(values))
    assert clean_json(once) == once
    rounded, noise = shown_values(values), shown_values(values, 15)
    for x, y, r, n in zip(values, once, rounded, noise):
        assert y == (r if r == n else x)
        assert not (y == 0 and math.copysign(1.0, y) < 0)


def test_a_downloaded_preset_is_the_preset():
    """A preset's exact numbers (√3/2 = 0.8660254037844386) are no noise: its file is unchanged."""
    from grasp_explorer.presets import preset_ids, read_preset

    for pid in preset_ids():
        model = read_preset(pid)
        assert json.loads(json_bytes(model)) == model, pid
    assert clean_json([-0.8660254037844386, 0.5]) == [-0.8660254037844386, 0.5]


# ----------------------------------------------------------------------------------- the panel
def _handles(tab) -> list:
    out = []

    def walk(container) -> None:
        for t in getattr(container, "_tab_handles", []):
            walk(t)
        for h in list(getattr(container, "_children", {}).values()):
            out.append(h)
            walk(h)
    walk(tab.client.gui._container_handle_from_uuid["root"])
    return out


def _expected_units(u: Units) -> set[str]:
    return {u.length, u.force, u.torque, u.compliance_force, u.compliance_torque, u.stiffness("revolute"),
            u.stiffness("prismatic"), "s", "kg", "px", "rad"}


@pytest.mark.parametrize("pid", [LIMB, "prattichizzo_1996_case_1"])
def test_every_number_field_names_its_unit(tab, pid):
    """Every number field, slider and vector of every tab names a unit of the model's (mm or m, N ...),
    or is a pure number (PURE_NUMBERS); a metre model's fields say m, never mm."""
    tab._preset_chosen(pid)
    tab.build.contacts.select(tab.session.contact_names()[0])
    tab.build.joints.select(tab.session.joint_names()[0])
    u = Units.of(tab.session.system.units)
    expected = _expected_units(u)
    fields = [h for h in _handles(tab) if isinstance(h, NUMBER_FIELDS)]
    assert len(fields) > 30
    for h in fields:
        label = h.label
        if label in PURE_NUMBERS:
            continue
        if h is tab.build.new.size:  # a new model's size: in the length unit chosen beside it
            assert label.endswith(f"({tab.build.new.length.value})"), label
            continue
        found = set(re.findall(r"\(([^()]*(?:\([^()]*\)[^()]*)*)\)\s*$", label))
        inner = {part.strip() for f in found for part in f.split(",")}
        assert inner & expected, f"{label!r} names no unit of {sorted(expected)}"
        if u.length == "m":
            assert "mm" not in label, label


def _shown(markdown: str) -> str:
    """The text a Markdown readout shows (its backslash escapes read)."""
    return re.sub(r"\\(.)", r"\1", markdown)


@pytest.mark.parametrize("pid, length", [(LIMB, "mm"), ("prattichizzo_1996_case_1", "m")])
def test_the_readouts_carry_units(tab, pid, length):
    """The Animate tab's Δq and Δu, the Optimise tab's cost, y and quality, the Dynamics tab's motions
    and step, each with the model's units."""
    tab._preset_chosen(pid)
    e = tab.session.dims["e"]
    tab.set_y(np.linspace(0.3, -0.2, e))
    prismatic = "prismatic" in units.joint_types(tab.session.model)
    text = _shown(tab.animate.response_md.content)
    assert re.search(r"Δq \(set-point\) = \(.*\) " + ("m" if prismatic else "rad"), text), text
    du = text.split("Δu =")[1]
    assert f" {length}" in du and "rad" in du, du
    tab.optimize.solve()
    result = _shown(tab.optimize.result_md.content)
    assert re.search(r"cost = \S+ \((N·" + length + r")\)²|cost = \S+ N²", result), result
    assert re.search(r"y = \(.*\) N", result), result
    assert f"{length} in its moment rows" in result and "per unit normal force" in result
    run = _run(tab, pid, np.linspace(0.3, -0.2, e))
    step = _shown(tab.dynamics.transient_md.content)
    assert "Δq set-point step = (" in step and "Δw = (" in step and " N" in step, step
    assert run is tab.dynamics.run


# ------------------------------------------------------------------------------------ the plots
def _run(tab, pid: str, y) -> object:
    tab._preset_chosen(pid)
    tab.set_y(np.asarray(y, float))
    tab.guarded(tab.dynamics.play_transient)()
    assert support.wait_for(lambda: not tab.animator.busy, 60)
    assert tab.dynamics.run is not None, tab.error_md.content
    return tab.dynamics.run


def _tick_value(label: str) -> float:
    return float(label.replace(MINUS, "-"))


@pytest.mark.parametrize("pid, y", [(LIMB, [0.3, -0.2, 0.1]), ("prattichizzo_1996_case_1", [-0.1]),
                                    ("prattichizzo_1996_case_4", [-0.1])])
def test_each_plot_has_one_quantity_with_its_unit_and_signed_ticks(tab, pid, y):
    run = _run(tab, pid, y)
    u = Units.of(tab.session.system.units)
    plots = tab.dynamics.plots
    made = charts(tab.session, run)
    assert len(plots) == len(made) >= 3
    units_seen = [c.unit for c in made]
    assert u.force in units_seen and u.length in units_seen and "rad" in units_seen
    for plot, chart in zip(plots, made):
        x_axis, y_axis = plot.axes
        assert x_axis["label"] == "time (s)"
        assert y_axis["label"].endswith(f"({chart.unit})") and chart.title.endswith(f"({chart.unit})")
        ticks, labels = y_axis["splits"], y_axis["values"]
        assert len(ticks) == len(labels) >= 2
        lo, hi = plot.scales["y"]["range"]
        step = ticks[1] - ticks[0]
        assert lo < ticks[0] and hi > ticks[-1]
        data = np.concatenate(chart.columns)
        assert data.min() >= lo and data.max() <= hi  # every sample inside the axis
        for v, text in zip(ticks, labels):
            assert (v < 0) == text.startswith(MINUS), (v, text)
            assert abs(_tick_value(text) - v) <= 1e-6 * step, (v, text)
        assert y_axis["size"] >= dynamics_plots.axis_size(labels)
    # the joints' and the object's rotations and translations never share an axis
    for chart in made:
        if chart.quantity.startswith("Δu"):
            names = {n for n, unit in u.object_motion(tab.session.planar) if unit == chart.unit}
            assert set(chart.labels) <= names


@pytest.mark.parametrize("lo, hi", [(-0.043, 0.041), (-1e-3, 0.0), (0.0, 0.08), (-2e-5, 3e-5), (5.0, 5.0),
                                    (-1e6, 2e6), (0.0, 0.0)])
def test_ticks_hold_the_data_and_keep_their_signs(lo, hi):
    bottom, top, ticks, labels = axis_ticks([np.array([lo, hi])])
    assert bottom < min(lo, ticks[0]) + 1e-300 and top > max(hi, ticks[-1]) - 1e-300
    assert ticks[0] <= lo and ticks[-1] >= hi
    assert 2 <= len(ticks) <= 9
    for v, text in zip(ticks, labels):
        assert (v < 0) == text.startswith(MINUS) and "-" not in text.replace("e-", "")
        assert text != MINUS + "0"
    assert tick_text(-0.0, 1.0) == "0"


# -------------------------------------------------------------------------------------- the CSV
def test_the_dynamics_csv_holds_every_plotted_series_with_units(tab):
    run = _run(tab, LIMB, [0.3, -0.2, 0.1])
    sent = []
    tab.client.send_file_download = lambda *a, **k: sent.append(a)
    try:
        tab.dynamics.send_csv()
    finally:
        del tab.client.send_file_download
    name, data = sent[0][0], sent[0][1]
    assert name.endswith("_transient.csv") and "Saved" in tab.dynamics.csv_md.content
    rows = list(csv.reader(io.StringIO(data.decode("utf-8"))))
    header, body = rows[0], rows[1:]
    made = charts(tab.session, run)
    assert header[0] == "time (s)"
    assert header[1:] == [f"{label} ({c.unit})" for c in made for label in c.labels]
    assert all(re.search(r"\([^()]+\)$", h) for h in header)
    assert len(body) == run.transient.time.size
    table = np.array([[float(x) for x in r] for r in body])
    columns = [run.transient.time] + [col for c in made for col in c.columns]
    for k, col in enumerate(columns):
        scale = max(float(np.abs(col).max()), 1e-300)
        assert np.all(np.abs(table[:, k] - col) <= 1e-11 * scale), header[k]
    assert b"-0.0," not in data
    assert all(_significant(x) <= DIGITS for r in body for x in r)


def test_the_csv_is_bounded_and_safe(tab, monkeypatch):
    run = _run(tab, LIMB, [0.3, -0.2, 0.1])
    n, columns = run.transient.time.size, 1 + sum(len(c.labels) for c in charts(tab.session, run))
    monkeypatch.setattr(dynamics_plots, "MAX_CSV_CELLS", n * columns // 4)
    data, rows, every = series_csv(tab.session, run)
    body = data.decode().strip().split("\n")[1:]
    assert every >= 4 and len(body) == rows <= n // every + 2
    assert (rows - 1) * columns <= dynamics_plots.MAX_CSV_CELLS + columns
    assert float(body[-1].split(",")[0]) == pytest.approx(run.transient.time[-1], rel=1e-11)  # the end is kept
    assert dynamics_plots.csv_cell("=HYPERLINK(1)") == "'=HYPERLINK(1)"
    assert dynamics_plots.csv_cell("c1\nf_n") == "c1 f_n"


def test_the_csv_button_waits_for_a_transient(tab):
    tab._preset_chosen(LIMB)
    assert tab.dynamics.csv_button.disabled and tab.dynamics.run is None
    tab.dynamics.send_csv()
    assert "Play a transient first" in tab.dynamics.csv_md.content

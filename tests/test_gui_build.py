"""The Build tab in a real browser: a 3-finger, 6-joint grasp of a box built from a blank model by clicking
(every click and typed field counted), downloaded, and decomposed by the engine as the explorer did; the
hover preview is where the click lands; fields are blank with nothing selected; an edited preset is
named "(edited)" and downloads under its own name; the preset box follows an upload.

Screenshots (1920×1080): tests/artifacts/40_build_*.png.
"""

from __future__ import annotations

import json
import time

import numpy as np

from support import assert_same_span, scroll_to, wait_ms
from support import open_tab, screen_point, shot, tab_of, wait_for
from grasp_explorer.engine import decompose, load_model
from grasp_explorer.frontend.rounding import clean_json
from grasp_explorer.presets import DEFAULT_MODEL, preset_path

SIZE = (1920, 1080)


class Counter:
    """Every click and every typed field of the user, counted."""

    def __init__(self, page) -> None:
        self.page, self.clicks, self.typed = page, 0, 0

    def click(self, locator) -> None:
        locator.click()
        self.clicks += 1

    def click_at(self, x: float, y: float) -> None:
        self.page.mouse.click(x, y)
        self.clicks += 1

    def type_into(self, locator, text: str) -> None:
        locator.fill(text)
        locator.press("Enter")
        self.typed += 1

    @property
    def total(self) -> int:
        return self.clicks + self.typed


def number_input(page, label: str):
    """The input of a number or text field labelled exactly ``label``."""
    lab = page.get_by_text(label, exact=True).first
    row = lab.locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")
    return row.locator("input").first


def settled(tab, view) -> bool:
    return np.linalg.norm(np.subtract(tab.client.camera.position, view.position)) < 1e-2


def looks_from(tab, direction) -> bool:
    """The client's camera looks from ``direction`` and has stopped moving."""
    cam = tab.client.camera
    first = np.array(cam.position, float)
    d = first - np.asarray(cam.look_at, float)
    if np.linalg.norm(d / np.linalg.norm(d) - np.asarray(direction, float)) > 1e-3:
        return False
    time.sleep(0.3)
    return np.linalg.norm(np.array(cam.position, float) - first) < 1e-6


def face_point(tab, bb, model_point):
    """Where a point of the model (model units) is on the canvas."""
    return screen_point(tab, bb, tab.scene.k * np.asarray(model_point, float))


def test_build_a_three_finger_grasp_of_a_box_from_a_blank_model(browser, app_server, tmp_path):
    app, srv = app_server
    page = open_tab(browser, srv.url, SIZE)
    tab = tab_of(app)
    n = Counter(page)
    n.click(page.get_by_role("tab", name="Build"))
    n.click(page.get_by_role("button", name="Create new model"))
    page.get_by_text("(not decomposed yet)").first.wait_for(timeout=wait_ms(15_000))
    page.get_by_text("add contacts:").first.wait_for(timeout=wait_ms(5_000))
    assert tab.session.draft is not None and tab.session.decomposition is None
    # The blank model is drawn (the box), with no force of the previous model left.
    assert "/world/object" in tab.scene.nodes
    assert not [name for name in tab.scene.nodes if name.startswith(("/world/forces", "/world/contacts"))]
    assert wait_for(lambda: settled(tab, tab.scene.fitted), 20)
    shot(page, "40_build_blank_model")
    # Nothing to optimise or play yet: the other tabs say so, their buttons wait for a contact.
    assert tab.optimize.button.disabled and tab.animate.play_button.disabled
    assert "none yet" in tab.explore.table_md.content

    # The friction of new contacts is a field the user sees (0.5) and sets before adding.
    mu = number_input(page, "Friction μ (new)")
    assert float(mu.input_value()) == 0.5
    n.type_into(mu, "0.8")
    assert wait_for(lambda: tab.build.adding.mu.value == 0.8)
    n.click(page.get_by_label("Add finger on click"))
    assert wait_for(lambda: tab.build.mode["finger"].value)

    canvas = page.locator("canvas").first
    bb = canvas.bounding_box()
    half = 50.0  # the blank box is 100 mm
    # The hover preview: over the −x face, the marker shows the point and the inward normal (+x).
    x, y = face_point(tab, bb, [-half, -10.0, 5.0])
    page.mouse.move(x - 20, y)
    page.mouse.move(x, y)
    assert wait_for(lambda: page.evaluate("window.__graspHover && window.__graspHover.last") is not None, 10)
    hover = page.evaluate("window.__graspHover.last")
    np.testing.assert_allclose(hover["normal"], [1.0, 0.0, 0.0], atol=1e-6)
    shot(page, "40_build_hover_preview")
    k = tab.scene.k  # display units per mm of the picture the preview was computed on
    n.click_at(x, y)
    assert wait_for(lambda: len(tab.session.model.get("contacts", [])) == 1, 10)
    c1 = tab.session.model["contacts"][0]
    # The click used the point and normal the preview showed.
    np.testing.assert_allclose(np.asarray(c1["position"]) * k, hover["point"], atol=1e-4)
    np.testing.assert_allclose(c1["normal"], hover["normal"], atol=1e-6)
    assert c1["friction"] == 0.8
    assert wait_for(lambda: not tab.optimize.button.disabled, 10)  # it decomposes with its first contact

    # The +x face: the Side view looks at it.
    n.click(page.get_by_role("button", name="Side", exact=True))
    assert wait_for(lambda: looks_from(tab, [1.0, 0.0, 0.0]), 20), tab.client.camera.position
    shot(page, "40_build_side_view")
    for yz in ((25.0, -20.0), (-25.0, -20.0)):
        before = len(tab.session.model["contacts"])
        x, y = face_point(tab, bb, [half, *yz])
        n.click_at(x, y)
        assert wait_for(lambda: len(tab.session.model["contacts"]) == before + 1, 10)
    s = tab.session
    assert len(s.model["contacts"]) == 3 and len(s.model["joints"]) == 6
    d = s.dims
    page.get_by_text(f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}").first.wait_for(timeout=wait_ms(10_000))
    n.click(page.get_by_role("button", name="Fit", exact=True))
    assert wait_for(lambda: settled(tab, tab.scene.fitted), 20)
    shot(page, "40_build_three_fingers")
    # The last contact is selected: its fields show what it got (μ = 0.8, as the field showed).
    assert tab.build.contacts.selected == "c3"
    scroll_to(page.get_by_text("Selected contact", exact=True).first)
    assert wait_for(lambda: number_input(page, "Friction μ").input_value() == "0.8", 10)
    assert number_input(page, "Contact name").input_value() == "c3"
    shot(page, "40_build_selected_contact")

    # New joints are never stacked: every origin is its own.
    origins = np.array([j["origin"] for j in s.model["joints"]], float)
    gaps = np.linalg.norm(origins[:, None] - origins[None], axis=2) + np.eye(len(origins)) * 1e9
    assert gaps.min() > 5.0, gaps.min()  # mm; the fingers' segments are 43 mm

    n.click(page.get_by_text("Files", exact=True).first)
    with page.expect_download(timeout=wait_ms(15_000)) as dl:
        n.click(page.get_by_role("button", name="Download model JSON"))
    assert dl.value.suggested_filename == "box_grasp.json"
    model = json.loads(open(dl.value.path()).read())
    print(f"\nbuild: {n.clicks} clicks + {n.typed} typed fields = {n.total} for a 3-finger, 6-joint box grasp")
    assert n.total < 20

    # Every new contact got the μ the field showed; the explorer's decomposition is the engine's.
    # The download is the session's model without its rounding noise (no -0.0, no -50.000000000000014:
    # grasp_explorer.frontend.rounding.clean_json), and it decomposes as the session's does.
    assert model == clean_json(s.model)
    assert [c["friction"] for c in model["contacts"]] == [0.8, 0.8, 0.8]
    ref = decompose(load_model(model))
    dec = s.decomposition
    assert dec.dims == ref.dims
    assert ref.dims["e"] > 0
    assert_same_span(dec.E, ref.E)
    assert_same_span(dec.P, ref.P)
    np.testing.assert_allclose(dec.t_p, ref.t_p, atol=1e-9 * max(1.0, float(np.abs(ref.t_p).max())))

    # (Beyond the count.) A selected joint's fields edit it, and a joint chained onto its link is not stacked.
    page.get_by_label("Selected joint", exact=True).first.click()
    page.get_by_role("option", name="j2", exact=True).click()
    assert wait_for(lambda: number_input(page, "Joint name").input_value() == "j2", 10)
    assert tab.build.joint_parent.value == "f1_2"
    stiff = number_input(page, "Joint stiffness (N·mm/rad)")
    stiff.fill("250")
    stiff.press("Enter")
    assert wait_for(lambda: s.item("joints", "j2")["stiffness"] == 250.0, 10)
    page.get_by_role("button", name="Add joint at the parent link's end").click()
    assert wait_for(lambda: len(tab.session.model["joints"]) == 7, 10)
    new = tab.session.model["joints"][-1]
    assert new["parent"] == "f1_2"
    others = np.array([j["origin"] for j in tab.session.model["joints"][:-1]], float)
    assert np.linalg.norm(others - new["origin"], axis=1).min() > 5.0
    page.close()


def test_fields_edited_name_download_name_and_upload(browser, app_server, tmp_path):
    app, srv = app_server
    page = open_tab(browser, srv.url, SIZE)
    tab = tab_of(app)
    page.get_by_role("tab", name="Build").click()
    name_box = number_input(page, "Contact name")
    assert name_box.is_disabled() and name_box.input_value() == ""  # nothing selected: blank, disabled
    page.get_by_label("Selected contact", exact=True).first.click()
    page.get_by_role("option", name="c2", exact=True).click()
    assert wait_for(lambda: tab.build.contacts.selected == "c2")
    assert wait_for(lambda: name_box.input_value() == "c2" and not name_box.is_disabled(), 10)
    page.get_by_role("button", name="Delete contact").click()
    assert wait_for(lambda: len(tab.session.model["contacts"]) == 2, 10)
    # The deleted contact is not shown: the fields are blank and disabled again.
    assert wait_for(lambda: name_box.input_value() == "" and name_box.is_disabled(), 10)
    mu_box = number_input(page, "Friction μ")
    assert mu_box.is_disabled()
    # The edited preset is named so, its lesson says what it was edited from, and it downloads as its own file.
    preset_name = json.loads(preset_path(DEFAULT_MODEL).read_text())["name"]
    page.get_by_text(f"{preset_name} (edited)").first.wait_for(timeout=wait_ms(10_000))
    page.get_by_role("tab", name="Explore").click()
    page.get_by_text("Edited from").first.wait_for(timeout=wait_ms(5_000))
    shot(page, "40_build_edited_preset")
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Files", exact=True).first.click()
    with page.expect_download(timeout=wait_ms(15_000)) as dl:
        page.get_by_role("button", name="Download model JSON").click()
    assert dl.value.suggested_filename == f"{DEFAULT_MODEL}_edited.json"
    assert json.loads(open(dl.value.path()).read())["name"] == f"{preset_name} (edited)"

    # An upload: the preset box names the uploaded model.
    model = json.loads(preset_path("kerr_roth_7_5").read_text())
    model["name"] = "my uploaded grasp"
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(model))
    page.locator("input[type=file]").first.set_input_files(str(path))
    box = page.get_by_label("Preset", exact=True).first
    assert wait_for(lambda: box.input_value() == "(uploaded: my uploaded grasp)", 15), box.input_value()
    scroll_to(box)
    shot(page, "40_build_uploaded")
    page.close()

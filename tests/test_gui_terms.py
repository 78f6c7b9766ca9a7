"""Terms, units and the paper's basis in the explorer, in a real headless browser.

The header explains t, q, h, e, p and the properties of Definition 1; every y and z slider carries
its unit (label and tooltip); on §7.2, switching the sliders to the paper's basis and setting
y = (−0.3, 0) shows the printed t in the contact-force table.  Screenshot:
tests/artifacts/70_paper_basis_7_2.png (1920×1080).
"""

from __future__ import annotations

import re

import numpy as np

from grasp_explorer.engine import command, decompose, load_model
from grasp_explorer.engine.paper_basis import from_paper
from grasp_explorer.presets import preset_path
from grasp_explorer.frontend.tab import PROPERTIES, TERMS
from support import scroll_to, wait_ms
from support import choose, dims_text, open_tab, row_input, row_of, shot, tab_of, wait_for

PID = "bicchi_7_2_two_joint_hand"
# §7.2's printed t (shared/paper_examples.md) and its tolerance: the paper's ±1.7 is the exact ±1.646
# off by its misprinted t_p entry (see tests/test_paper_examples.py).
PRINTED_T = [0, 0.22, 0, 0, -0.61, -1.7, 0, -0.61, 1.7, 0, 0, 0]
PRINTED_TOL = 6e-2


def t_line(page) -> list[float]:
    """The numbers of the table's "t = (…)" line, as the page shows them."""
    text = page.get_by_text(re.compile(r"^t = \(")).first.inner_text()
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text.split("=", 1)[1].replace("−", "-"))]


def test_terms_units_and_the_paper_basis(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url, (1920, 1080))
    tab = tab_of(app)
    choose(page, "Preset", PID)
    page.get_by_text(dims_text(PID)).first.wait_for(timeout=wait_ms(15_000))

    # The header: the dims line as before, and what each count and property means.
    summary = page.get_by_text("what t, q, h, e, p and the properties mean").first
    summary.click()
    dims = decompose(load_model(preset_path(PID))).dims
    for key, text in TERMS:
        page.get_by_text(f"{key} = {dims[key]}: {text[:30]}", exact=False).first.wait_for(timeout=wait_ms(10_000))
    for name, text in PROPERTIES.items():
        item = page.get_by_text(text[:40], exact=False).first
        item.wait_for(timeout=wait_ms(10_000))
        assert name in item.inner_text()
    page.get_by_text("Definition 1").first.wait_for(timeout=wait_ms(10_000))
    shot(page, "71_terms_and_properties")
    summary.click()  # fold it again

    # Units on every slider: y anchored to forces (N), z to the torsions mn (N·mm), and the tooltip says so.
    for label in ("y1 (c2.fz, N)", "y2 (c3.fy, N)", "z1 (c2.mn, N·mm)", "z4 (c1.fy, N)"):
        row_of(page, label).wait_for(timeout=wait_ms(10_000), state="attached")  # (the z folder starts folded)
    row_input(page, "y1 (").hover()
    page.get_by_role("tooltip").filter(has_text="anchored to c2.fz").first.wait_for(timeout=wait_ms(10_000))
    assert "is in N" in page.get_by_role("tooltip").first.inner_text()
    shot(page, "72_slider_unit_tooltip")
    page.mouse.move(10, 10)

    # The paper's basis: the sliders become y_paper (the printed columns), the physical state is kept.
    choose(page, "Basis", "paper")
    row_of(page, "y1 (paper E1, N)").wait_for(timeout=wait_ms(10_000))
    assert wait_for(lambda: tab.view_state.coordinates == "paper")
    box = row_input(page, "y1 (")
    box.fill("-0.3")
    box.press("Enter")
    system = load_model(preset_path(PID))
    dec = decompose(system)
    want = command(system, dec, from_paper(dec, "E", [-0.3, 0])).t
    assert wait_for(lambda: np.allclose(tab.session.y_in("paper"), [-0.3, 0], atol=1e-9), 10), tab.session.y
    assert wait_for(lambda: np.allclose(t_line(page), want, atol=5e-3), 10), t_line(page)
    np.testing.assert_allclose(t_line(page), PRINTED_T, atol=PRINTED_TOL)  # the printed t, to its rounding
    np.testing.assert_allclose(tab.session.response().dq, [1.95, -1.95], atol=5e-3)  # and the printed Δq
    assert row_input(page, "y2 (").input_value() in ("0", "0.000", "0.0")  # no rounding noise shown
    page.get_by_text("y in the paper's basis = (-0.3, 0) N").first.wait_for(timeout=wait_ms(10_000))
    # The picture: the lesson and the arrow options folded, so the sliders and the table show together.
    page.mouse.move(10, 10)
    for folder in ("Lesson", "Arrows"):
        page.get_by_text(folder, exact=True).first.click()
    scroll_to(page.get_by_text(re.compile(r"^t = \(")).first)
    shot(page, "70_paper_basis_7_2")

    # Back to the engine's basis: the same forces, the sliders show the engine's coordinates.
    before = t_line(page)
    choose(page, "Basis", "engine")
    row_of(page, "y1 (c2.fz, N)").wait_for(timeout=wait_ms(10_000))
    y_engine = tab.session.y[0]
    assert wait_for(lambda: abs(float(row_input(page, "y1 (").input_value()) - y_engine) < 1e-3, 10), (
        row_input(page, "y1 (").input_value(), y_engine)
    assert t_line(page) == before

    # A model that prints no basis has no Basis choice.
    choose(page, "Preset", "two_arm_hug")
    page.get_by_text(dims_text("two_arm_hug")).first.wait_for(timeout=wait_ms(15_000))
    assert wait_for(lambda: not page.get_by_label("Basis", exact=True).first.is_visible(), 10)
    row_of(page, "y1 (").wait_for(timeout=wait_ms(10_000))
    assert re.search(r"y1 \([a-z_]+\.[a-z]+, N(·mm)?\)", row_of(page, "y1 (").inner_text())
    page.close()

"""Units and numbers in a real browser at 1920×1080: sliders large enough to hit (thumb, end labels),
the Dynamics plots' tick labels signed and not cut off (measured on uPlot's canvas), the CSV downloaded
through the browser, and the Build fields, Optimise readout and Animate readout with their units.

Screenshots: tests/artifacts/60_units_*.png.
"""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from support import open_on_preset, row_of, shot, wait_for, wait_ms
from grasp_explorer.frontend.dynamics_plots import MINUS

pytestmark = pytest.mark.browser

LIMB = "bicchi_7_4_limb_and_chest"

#: The visible sliders' thumbs, tracks and end labels: sizes and computed styles.
_SLIDERS_JS = """() => {
  const seen = e => { const r = e.getBoundingClientRect(); return r.width > 0 && r.height > 0; };
  const box = e => { const r = e.getBoundingClientRect(); return [r.width, r.height]; };
  return {
    thumbs: [...document.querySelectorAll('.mantine-Slider-thumb')].filter(seen).map(box),
    tracks: [...document.querySelectorAll('.mantine-Slider-track')].filter(seen).map(box),
    labels: [...document.querySelectorAll('.mantine-Slider-markLabel')].filter(seen).map(e => {
      const s = getComputedStyle(e); return [e.textContent, parseFloat(s.fontSize), s.color]; }),
  };
}"""

#: Every uPlot chart's y axis: its tick labels, the width of the widest on the chart's own canvas font,
#: the strip uPlot gives them and what the tick and the gap take of it.
_AXES_JS = """() => {
  const charts = Object.values((window.__viserTestpoints || {}).uplots || {}).map(tp => tp.chart);
  return charts.map(u => {
    const a = u.axes[1], ctx = u.ctx;
    ctx.save(); ctx.font = a.font[0];
    const widest = Math.max(...(a._values || []).map(v => ctx.measureText(String(v)).width)) / (window.devicePixelRatio || 1);
    ctx.restore();
    return {label: a.label, values: a._values, splits: a._splits, size: a._size, widest: widest,
            pad: (a.gap || 0) + ((a.ticks && a.ticks.show !== false) ? (a.ticks.size || 0) : 0),
            title: u.root.querySelector('.u-title') ? u.root.querySelector('.u-title').textContent : ''};
  });
}"""


def reveal(locator, block: str = "center") -> None:
    """Scroll the panel to ``locator``'s element (without Playwright's wait for a stable box: a page whose
    WebGL frames are slow on a busy machine may not give it two frames in time)."""
    locator.wait_for(timeout=wait_ms(10_000))
    locator.evaluate(f"e => e.scrollIntoView({{block: '{block}'}})")


def test_sliders_are_large_enough_to_hit(browser, app_server):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, LIMB)
    reveal(row_of(page, "y3 ("))
    info = page.evaluate(_SLIDERS_JS)
    assert len(info["thumbs"]) >= 3, info  # y1-y3 (and the arrow scale)
    for w, h in info["thumbs"]:
        assert w >= 16 and h >= 16, info["thumbs"]
    for w, h in info["tracks"]:
        assert h >= 5, info["tracks"]
    assert info["labels"]
    for text, size, colour in info["labels"]:
        assert size >= 12, (text, size)
        rgb = [int(c) for c in colour[colour.index("(") + 1:colour.index(")")].split(",")[:3]]
        assert max(rgb) <= 90, (text, colour)  # the text colour, not a light grey
    # A drag of 54 px moves the slider by its share of the track (the number box beside it gives exact values).
    slider = tab.explore.sliders[0]
    thumb = row_of(page, "y1 (").locator(".mantine-Slider-thumb").first
    track = row_of(page, "y1 (").locator(".mantine-Slider-track").first.bounding_box()
    bb = thumb.bounding_box()
    before = float(slider.value)
    page.mouse.move(bb["x"] + bb["width"] / 2, bb["y"] + bb["height"] / 2)
    page.mouse.down()
    page.mouse.move(bb["x"] + bb["width"] / 2 + 54, bb["y"] + bb["height"] / 2, steps=6)
    page.mouse.up()
    expected = 54 / track["width"] * (slider.max - slider.min)
    assert wait_for(lambda: abs(float(slider.value) - before - expected) <= 0.1 * expected, 10), \
        (before, slider.value, expected)
    box = row_of(page, "y1 (").locator("input.mantine-NumberInput-input").first.bounding_box()
    assert box["width"] >= 60  # room for "−1.464"
    shot(page, "60_units_sliders")
    page.close()


def test_dynamics_plots_have_units_signed_ticks_that_fit_and_a_csv(browser, app_server):
    app, srv = app_server
    pid = "prattichizzo_1996_case_4"
    page, tab = open_on_preset(browser, app, srv, pid)
    tab.guarded(lambda: tab.set_y(np.array([-0.1])))()
    page.get_by_role("tab", name="Dynamics").click()
    page.get_by_role("button", name="Play transient").click()
    assert wait_for(lambda: tab.dynamics.run is not None and not tab.animator.busy, 60)
    assert wait_for(lambda: page.locator(".uplot").count() == len(tab.dynamics.plots) == 4, 20)
    reveal(page.locator(".uplot").last, "end")
    assert wait_for(lambda: len(page.evaluate(_AXES_JS)) == 4, 20)
    axes = page.evaluate(_AXES_JS)
    titles = sorted(a["title"] for a in axes)
    assert titles == sorted(["Contact normal forces (N)", "Object translation Δu (m)", "Object rotation Δu (rad)",
                             "Joint rotation Δq (rad)"]), titles
    negative = 0
    for a in axes:
        assert a["label"].endswith(")") and "(" in a["label"], a
        for v, text in zip(a["splits"], a["values"]):
            assert (v < 0) == text.startswith(MINUS), a
            negative += v < 0
        assert a["widest"] + a["pad"] <= a["size"], a  # no tick label is cut at the left edge
    assert negative >= 2  # the forces and the joints go below zero
    shot(page, "61_units_dynamics_plots")
    button = page.get_by_role("button", name="Download CSV")
    reveal(button)
    with page.expect_download(timeout=wait_ms(20_000)) as download:
        button.click()
    data = open(download.value.path(), encoding="utf-8").read()
    rows = list(csv.reader(io.StringIO(data)))
    assert download.value.suggested_filename == f"{pid}_transient.csv"
    assert rows[0][0] == "time (s)" and "c1 f_n (N)" in rows[0] and "Δx (m)" in rows[0] and "Δθz (rad)" in rows[0]
    assert len(rows) - 1 == tab.dynamics.run.transient.time.size
    page.close()


def test_build_optimise_and_animate_show_units(browser, app_server):
    app, srv = app_server
    page, tab = open_on_preset(browser, app, srv, LIMB)
    page.get_by_role("tab", name="Optimise").click()
    page.get_by_role("button", name="Optimise y").click()
    page.get_by_text("(N·mm)²").first.wait_for(timeout=wait_ms(15_000))
    page.get_by_text("Minimum normal force (N)").first.wait_for(timeout=wait_ms(5_000))
    reveal(page.get_by_text("Ferrari–Canny").first)
    shot(page, "62_units_optimise")
    page.get_by_role("tab", name="Animate").click()
    page.get_by_text("Δq (set-point) = (").first.wait_for(timeout=wait_ms(5_000))
    text = page.get_by_text("Δq (set-point) = (").first.inner_text()
    assert text.splitlines()[0].rstrip().endswith(") rad"), text
    assert " mm; " in text and " rad)" in text, text  # Δu: its translations in mm, its rotations in rad
    reveal(page.get_by_text("Δu = (").first)
    shot(page, "63_units_animate")
    page.get_by_role("tab", name="Build").click()
    page.get_by_label("Selected contact", exact=True).first.click()
    page.get_by_role("option", name="c2", exact=True).click()
    for label in ("Compliance force (mm/N)", "Compliance torque (rad/(N·mm))", "Torsional friction (mm)",
                  "Contact position (mm)", "Joint stiffness (new, N·mm/rad)", "Compliance force (new, mm/N)"):
        page.get_by_text(label, exact=True).first.wait_for(timeout=wait_ms(10_000))
    reveal(page.get_by_text("Compliance torque (rad/(N·mm))", exact=True).first)
    shot(page, "64_units_build_fields")
    page.close()

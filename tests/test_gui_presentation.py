"""The panel fits the window, in presentation mode and out of it, at 1920×1080 (a projector) and 1280×720:
on every tab, with every folder opened, every control (buttons, inputs, sliders, checkboxes, dropdowns,
tabs, folder titles) can be scrolled into view inside the panel and is then within the window and the
first thing under the pointer at its centre (clickable); the page never scrolls (its scrollTop and that
of every container of the scene stay 0, the scene's canvas keeps its box) when a control takes focus or
is scrolled into view; nothing in the panel is wider than it (presentation mode's wider panel stays in
the window, and goes back to Viser's width and place when it is unticked); the wheel over the panel reaches its bottom; no dropdown's text is cut off in
presentation mode (the preset's id whole).  Screenshots 64_presentation_<size>_{top,bottom}.png."""

from __future__ import annotations

import pytest

from grasp_explorer.presets import preset_ids
from support import choose, open_tab, opened_tab, shot, wait_for

SIZES = [(1920, 1080), (1280, 720)]

# Where the page is scrolled: the document and every container of the scene's canvas, and the canvas's box.
_STILL = """() => {
  const c = document.querySelector("canvas");
  const scrolled = [];
  const se = document.scrollingElement;
  if (se.scrollTop || se.scrollLeft) scrolled.push("document " + se.scrollTop);
  for (let e = c.parentElement; e; e = e.parentElement) {
    if (e.scrollTop || e.scrollLeft) scrolled.push(e.tagName + "." + e.className + " " + e.scrollTop);
  }
  const r = c.getBoundingClientRect();
  return {scrolled: scrolled, box: [r.left, r.top, r.width, r.height]};
}"""

# The panel's scroll area (the viewport that holds the tabs).
_VIEWPORT = "document.querySelector('[role=tablist]').closest('.mantine-ScrollArea-viewport')"

# Open every folder of the panel that is closed (its title's chevron points down: one click on the
# title opens it); how many were opened.
_OPEN_FOLDERS = """() => {
  const vp = %s;
  let opened = 0;
  for (const title of vp.querySelectorAll(".mantine-Paper-root[style*='cursor: pointer']")) {
    if (title.getBoundingClientRect().width > 0 && title.querySelector("svg.tabler-icon-chevron-down")) {
      title.click(); opened++;
    }
  }
  return opened;
}""" % _VIEWPORT

# Every control of the panel as it is now: focused (a dropdown only scrolled to: focus opens it), then scrolled into view (as a browser does for a
# control that takes focus), then checked: within the window and the panel's scroll area, and the
# element under its centre is the control (or inside it).  Returns the count and the problems.
_REACH = """() => {
  const vp = %s;
  const sel = "button, input:not([type=hidden]), textarea, [role=slider], [role=combobox], [role=tab], [role=checkbox], " +
              ".mantine-Paper-root[style*='cursor: pointer']";
  // (not the NumberInput's spin buttons, which Viser keeps under the input: the input is the control)
  const controls = Array.from(vp.querySelectorAll(sel)).filter(e => !e.classList.contains("mantine-NumberInput-control")).filter(e => {
    const r = e.getBoundingClientRect();
    return r.width > 0 && r.height > 0 && getComputedStyle(e).visibility !== "hidden";
  });
  const problems = [];
  const name = e => ((e.getAttribute("aria-label") || e.textContent || e.value || e.tagName).trim().slice(0, 40) +
                     " <" + e.className + " in " + e.parentElement.className + ">");
  for (const e of controls) {
    if (e.getAttribute("role") !== "combobox") e.focus({preventScroll: false});  // (a dropdown would open)
    e.scrollIntoView({block: "nearest", inline: "nearest"});
    if (document.activeElement && document.activeElement.blur) document.activeElement.blur();
    const r = e.getBoundingClientRect(), v = vp.getBoundingClientRect();
    const inside = r.top >= Math.max(0, v.top) - 1 && r.bottom <= Math.min(innerHeight, v.bottom) + 1 &&
                   r.left >= 0 && r.right <= innerWidth + 0.5;
    const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
    const clickable = hit !== null && (hit === e || e.contains(hit) ||
                                       (e.tagName === "INPUT" && hit.parentElement === e.parentElement));
    if (!inside || !clickable) {
      problems.push(name(e) + ": " + (inside ? "" : "outside [" + Math.round(r.top) + ", " + Math.round(r.bottom) +
                    "] of [" + Math.round(v.top) + ", " + Math.round(v.bottom) + "] ") +
                    (clickable ? "" : "covered by " + (hit ? hit.tagName + "." + hit.className : "nothing")));
    }
  }
  return {count: controls.length, problems: problems};
}""" % _VIEWPORT

# The dropdowns whose text does not fit their box.
_CUT = """() => Array.from(document.querySelectorAll("input.mantine-Select-input"))
  .filter(i => i.getBoundingClientRect().width > 0 && i.scrollWidth > i.clientWidth + 1)
  .map(i => i.value + " (" + i.scrollWidth + " > " + i.clientWidth + " px)")"""


# The Preset box's text and by how many pixels it overflows the box.
_PRESET_BOX = """() => {
  const label = Array.from(document.querySelectorAll("label")).find(l => l.textContent.trim() === "Preset");
  const box = document.getElementById(label.getAttribute("for"));
  return [box.value, box.scrollWidth - box.clientWidth];
}"""


def still(page, box) -> None:
    where = page.evaluate(_STILL)
    assert where["scrolled"] == [], f"the page scrolled: {where['scrolled']}"
    assert where["box"] == box, f"the scene's canvas moved: {where['box']} (was {box})"


def shown_tabs(page) -> list[str]:
    return page.evaluate("""() => Array.from(document.querySelectorAll("[role=tab]"))
      .filter(b => b.getBoundingClientRect().width > 0).map(b => b.textContent.trim())""")


@pytest.mark.parametrize("presentation", [True, False], ids=["presentation", "normal"])
@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_every_control_of_every_tab_can_be_reached_and_the_page_never_scrolls(browser, app_server, size, presentation):
    app, srv = app_server
    page, tab = opened_tab(app, lambda: open_tab(browser, srv.url, size))
    try:
        assert wait_for(lambda: page.evaluate("() => !!document.querySelector('[data-ge-fit]')"), 10), \
            "the panel was not fitted to the window"
        box = page.evaluate(_STILL)["box"]
        assert box == [0, 0, size[0], size[1]]
        panel = "() => { const r = document.querySelector('[data-ge-panel]').getBoundingClientRect(); return [r.left, r.right, r.width]; }"
        if presentation:  # ticked as a teacher does: the checkbox is reached by scrolling the panel
            page.get_by_role("tab", name="Teach").click()
            page.get_by_label("Presentation mode").check()
            assert wait_for(lambda: tab.teach.presentation and "Build" not in shown_tabs(page), 10)
            assert wait_for(lambda: page.evaluate("() => getComputedStyle(document.documentElement).fontSize") == "21px", 10)
            still(page, box)
            assert wait_for(lambda: page.evaluate(panel)[2] > 384 and 0 <= page.evaluate(panel)[0]
                            and page.evaluate(panel)[1] <= size[0], 10), f"the wider panel: {page.evaluate(panel)}"
            page.get_by_role("tab", name="Explore").click()
            page.evaluate(f"() => {{ {_VIEWPORT}.scrollTop = 0; }}")
            w, h = size
            shot(page, f"64_presentation_{w}x{h}_top")
            # The playing indicator over the scene and at the top of the panel, as the room sees it.
            tab.animate.playback.loop.value = True
            tab.animate.play()
            note = page.locator(".mantine-Notification-root").filter(has_text="▶ Playing: Δq/Δu swing (looping)")
            note.first.wait_for(timeout=10_000)
            line = page.get_by_text("▶ Playing: Δq/Δu swing (looping)").first
            assert wait_for(lambda: line.is_visible(), 10)
            # (the notification slides in from the left: shot once it is all inside the window)
            assert wait_for(lambda: (note.first.bounding_box() or {"x": -1})["x"] >= 0, 10)
            shot(page, f"64_presentation_{w}x{h}_playing", moving=True)
            tab.animate.playback.stop()
            assert wait_for(lambda: not tab.animator.busy and note.count() == 0, 10)
            tab.animate.playback.loop.value = False
            still(page, box)
        labels = shown_tabs(page)
        assert labels == (["Explore", "Animate", "Dynamics", "Optimise", "Share", "Teach"] if presentation else
                          ["Explore", "Animate", "Dynamics", "Optimise", "Build", "Sweep", "Share", "Teach"])
        total = 0
        for label in labels:
            page.get_by_role("tab", name=label).click()
            for _ in range(5):  # a folder opened may show folders inside it
                if page.evaluate(_OPEN_FOLDERS) == 0:
                    break
                page.wait_for_timeout(50)  # the folder's opening is animated
            assert wait_for(lambda: not page.evaluate(_REACH)["problems"], 5), \
                f"{label} tab at {size}: {page.evaluate(_REACH)['problems']}"
            reach = page.evaluate(_REACH)
            assert reach["count"] > 5, f"{label} tab: only {reach['count']} controls found"
            total += reach["count"]
            still(page, box)
            wide = page.evaluate(f"() => {{ const v = {_VIEWPORT}; return [v.scrollWidth, v.clientWidth]; }}")
            assert wide[0] <= wide[1] + 1, f"{label} tab: the panel's content is wider than the panel: {wide}"
            if presentation:
                assert page.evaluate(_CUT) == [], f"{label} tab: a dropdown's text is cut off"
        print(f"{size}, presentation={presentation}: {total} controls reached on {len(labels)} tabs")
        # The wheel over the panel scrolls it to its bottom; the page stays.
        viewport = page.locator("[role=tablist]").locator("xpath=ancestor::div[contains(@class,'mantine-ScrollArea-viewport')]")
        page.get_by_role("tab", name="Explore").click()  # (the longest tab)
        page.evaluate(f"() => {{ {_VIEWPORT}.scrollTop = 0; }}")
        v = viewport.bounding_box()
        page.mouse.move(v["x"] + v["width"] / 2, v["y"] + v["height"] / 2)
        end = f"() => {{ const v = {_VIEWPORT}; return v.scrollHeight - v.clientHeight - v.scrollTop; }}"
        assert page.evaluate(end) > 0, ("the panel has nothing to scroll (the test would prove nothing): " +
                                        str(page.evaluate(f"() => {{ const v = {_VIEWPORT}; return [v.scrollHeight, v.clientHeight, v.scrollTop]; }}")))
        for _ in range(60):
            page.mouse.wheel(0, 600)
            if page.evaluate(end) <= 1:
                break
        assert wait_for(lambda: page.evaluate(end) <= 1, 5), "the wheel did not reach the panel's bottom"
        bottom = page.evaluate(f"() => {_VIEWPORT}.getBoundingClientRect().bottom")
        assert bottom <= size[1], f"the panel's bottom at {bottom} px lies below the window ({size[1]} px)"
        still(page, box)
        if presentation:
            w, h = size
            shot(page, f"64_presentation_{w}x{h}_bottom")
        # Presentation mode off again: the tabs come back, the page still fits.
        if presentation:
            page.get_by_role("tab", name="Teach").click()
            page.get_by_label("Presentation mode").uncheck()
            assert wait_for(lambda: not tab.teach.presentation and "Build" in shown_tabs(page), 10)
            still(page, box)
            edge = "() => { const r = document.querySelector('[data-ge-panel]').getBoundingClientRect(); return [r.width, innerWidth - r.right]; }"
            assert wait_for(lambda: page.evaluate(edge)[0] == 384 and abs(page.evaluate(edge)[1] - 15) < 2, 10), \
                f"the panel (width, gap to the right edge) is {page.evaluate(edge)}: not back at Viser's place"
    finally:
        page.close()


def test_the_preset_s_id_is_whole_in_presentation_mode_and_out_of_it(browser, app_server):
    """The longest preset id in the Preset box (before the fix, presentation mode cut it off)."""
    app, srv = app_server
    page, tab = opened_tab(app, lambda: open_tab(browser, srv.url, (1280, 720)))
    try:
        longest = max(preset_ids(), key=len)
        choose(page, "Preset", longest)
        assert wait_for(lambda: tab.session.preset == longest, 10)
        assert wait_for(lambda: page.evaluate(_PRESET_BOX)[0] == longest, 10)
        value, over = page.evaluate(_PRESET_BOX)
        assert over <= 1, f"{value!r} overflows its box by {over} px"
        tab.teach.set_presentation(True)
        assert wait_for(lambda: page.evaluate("() => getComputedStyle(document.documentElement).fontSize") == "21px", 10)
        value, over = page.evaluate(_PRESET_BOX)
        assert value == longest and over <= 1, f"presentation mode: {value!r} overflows its box by {over} px"
    finally:
        page.close()

"""The panel's layout in the page, beyond what Viser's theme sets: the panel fitted to the window
(:func:`fit_panel`) and presentation mode (:func:`presentation_js`), both scripts run in the page
(:func:`grasp_explorer.frontend.page.run_js`; the page's CSP allows them, server/csp.py).

**The panel fits the window.**  Viser's floating panel caps its scroll area at the window's height
minus a margin, below its own title bar: the panel's bottom (about 1,110 px at 1920×1080, 1,380 px in
presentation mode, whose text is larger) then lies under the window's edge, out of reach of the
wheel, and a control that takes focus there scrolls the page's container, carrying the 3-D scene up
and leaving a black band.  :data:`FIT_JS` caps the scroll area at what is left of the window below its
top (:data:`MARGIN_PX` from the bottom edge), again whenever the window or the panel changes, so the
panel scrolls inside itself and the page has nothing to scroll; should anything scroll the page (or
a container of the scene) all the same, it is put back at 0 at once.

**Presentation mode**: larger panel text (Mantine's sizes are in rem) in a wider panel (24 rem, at
most 40 % of the window, at least Viser's 384 px; a panel at the window's right edge stays there),
the advanced tabs hidden (a MutationObserver keeps them hidden as the panel re-renders), and each
dropdown's label above its box,
which then has the panel's whole width (a preset's id is not cut off); the tables' text a little
smaller than the rest, and a table still wider than the panel scrolls sideways on its own (the
panel does not).
"""

from __future__ import annotations

import json
from typing import Any, Sequence

from .page import run_js

#: Pixels kept free between the panel's bottom and the window's (Viser's own margin around the panel).
MARGIN_PX = 15
#: The root font size of presentation mode (Viser's panel is sized in rem: 16 px otherwise).
PRESENT_FONT_PX = 21

FIT_JS = """
(function(margin){
  if (window.__graspExplorerFit) { window.__graspExplorerFit(); return; }
  var style = document.createElement("style");
  style.id = "grasp-explorer-fit";
  style.textContent = "[data-ge-fit]{max-height:var(--ge-fit-height) !important}";
  document.head.appendChild(style);
  var canvas = function(){ return document.querySelector("canvas"); };
  var unscroll = function(){
    var se = document.scrollingElement;
    if (se && (se.scrollTop || se.scrollLeft)) { se.scrollTop = 0; se.scrollLeft = 0; }
    var c = canvas();
    for (var e = c && c.parentElement; e; e = e.parentElement) {
      if (e.scrollTop || e.scrollLeft) { e.scrollTop = 0; e.scrollLeft = 0; }
    }
  };
  var fit = function(){
    unscroll();
    var list = document.querySelector("[role=tablist]");
    var viewport = list && list.closest(".mantine-ScrollArea-viewport");
    if (!viewport) return;
    var box = null;
    for (var e = viewport.parentElement; e && !e.classList.contains("mantine-Paper-root"); e = e.parentElement) {
      if (e.style && e.style.maxHeight) { box = e; break; }
    }
    if (!box) return;
    var panel = viewport.closest(".mantine-Paper-root");
    if (panel && !panel.hasAttribute("data-ge-panel")) panel.setAttribute("data-ge-panel", "");
    var edge = panel && panel.getBoundingClientRect();
    if (edge && edge.right > window.innerWidth - margin + 0.5) {  // (a wider panel: back inside the window)
      panel.style.left = Math.max(margin, window.innerWidth - edge.width - margin) + "px";
    }
    var height = Math.max(120, Math.floor(window.innerHeight - box.getBoundingClientRect().top - margin));
    document.documentElement.style.setProperty("--ge-fit-height", height + "px");
    if (!box.hasAttribute("data-ge-fit")) box.setAttribute("data-ge-fit", "");
  };
  var queued = false;
  var later = function(){
    if (queued) return;
    queued = true;
    requestAnimationFrame(function(){ queued = false; fit(); });
  };
  window.addEventListener("resize", later);
  new MutationObserver(later).observe(document.body, {childList: true, subtree: true});
  document.addEventListener("scroll", function(ev){
    var t = ev.target, c = canvas();
    if (t === document || t === document.documentElement || t === document.body || (c && t.contains && t.contains(c))) unscroll();
  }, true);
  window.__graspExplorerFit = fit;
  fit();
})(%s);
"""

_PRESENT_JS = """
(function(on, hidden, fontPx, margin){
  var id = "grasp-explorer-presentation";
  var old = document.getElementById(id);
  var panel = document.querySelector("[data-ge-panel]");
  var anchored = !!panel && Math.abs(window.innerWidth - panel.getBoundingClientRect().right - margin) < 2;
  if (old) old.remove();
  if (anchored) requestAnimationFrame(function(){  // a panel at the window's right edge stays there
    panel.style.left = Math.max(margin, window.innerWidth - panel.getBoundingClientRect().width - margin) + "px";
  });
  if (window.__graspExplorerPresent) { window.__graspExplorerPresent.disconnect(); window.__graspExplorerPresent = null; }
  var refit = function(){ if (window.__graspExplorerFit) requestAnimationFrame(window.__graspExplorerFit); };
  var tabs = function(){ return Array.prototype.slice.call(document.querySelectorAll("[role=tab]")); };
  if (!on) {
    tabs().forEach(function(b){ if (b.dataset.geHidden) { b.style.display = ""; delete b.dataset.geHidden; } });
    refit();
    return;
  }
  var style = document.createElement("style");
  style.id = id;
  var row = ".mantine-Flex-root:has(> div > .mantine-Select-root)";
  style.textContent = "html{font-size:" + fontPx + "px !important} [role=tab]{font-weight:600} " +
    row + "{flex-wrap:wrap} " + row + " > div:first-child{width:100%% !important} " +
    ".mantine-ScrollArea-viewport table{font-size:0.8em; display:block; max-width:100%%; overflow-x:auto} " +
    "[data-ge-panel]{width:max(384px, min(24rem, 40vw)) !important}";
  document.head.appendChild(style);
  var hide = function(){
    tabs().forEach(function(b){
      var label = (b.textContent || "").trim();
      if (hidden.indexOf(label) >= 0 && !b.dataset.geHidden) {
        b.dataset.geHidden = "1"; b.style.display = "none";
        if (b.getAttribute("aria-selected") === "true") {
          var first = tabs().filter(function(t){ return !t.dataset.geHidden; })[0];
          if (first) first.click();
        }
      }
    });
  };
  hide();
  var obs = new MutationObserver(hide);
  obs.observe(document.body, {childList: true, subtree: true});
  window.__graspExplorerPresent = obs;
  refit();
})(%s, %s, %s, %s);
"""


def fit_panel(client: Any) -> bool:
    """Keep the panel of ``client``'s page within its window (see the module's text); False: a client
    that cannot run scripts (tests' fakes)."""
    return run_js(client, FIT_JS % json.dumps(MARGIN_PX))


def presentation_js(on: bool, hidden: Sequence[str]) -> str:
    """The script that turns presentation mode on (or off) in a page, the tabs labelled ``hidden``
    hidden while it is on."""
    return _PRESENT_JS % (json.dumps(bool(on)), json.dumps(list(hidden)), json.dumps(PRESENT_FONT_PX),
                          json.dumps(MARGIN_PX))

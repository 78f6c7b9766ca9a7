"""No script from a link, a model, an upload or another user runs in the explorer (real Chromium).

Viser's Markdown renders raw HTML: an ``<iframe srcdoc="<script>…">`` or an SVG ``<script>`` in it
runs with the page's origin.  Everything from outside the code reaches the panel through
:mod:`grasp_explorer.frontend.text`, and the page carries a Content-Security-Policy.  Each defence is
tested on its own:

* the escaping, in browser contexts that ignore the page's policy (``bypass_csp``): a payload that
  would set ``window.__pwned`` — reflected by a link's parameters (``/?preset=…`` and the others),
  stored in a model (its name, lesson, contact, joint and link names; opened by ``/?model=<hash>``
  and uploaded, the file's name too), and a presenter's name shown to a follower — is shown
  literally, and ``window.__pwned`` stays undefined;
* the policy: the page's header has the directives; with the policy on, HTML put into the panel
  unescaped (as a missed escaping would) runs no script and loads nothing from another origin; a
  script element added to the page cannot load from another origin; and the explorer works with the
  policy on (copy link, presentation mode, the Build tab's hover preview, a transient with its plots,
  Viser's own port) with no violation reported.

Screenshot: 80_injection_model_name_and_lesson.png (a hostile model's name and lesson, shown as text).
"""

from __future__ import annotations

import copy
import http.server
import json
import threading
import time
from urllib.parse import quote

import httpx
import pytest

from support import LiveServer
from grasp_explorer import csp
from grasp_explorer.frontend.text import WORD_JOINER
from grasp_explorer.guard import Access
from grasp_explorer.main import build_app
from grasp_explorer.presets import read_preset
from support import wait_ms, wait_s
from support import choose, dims_text, open_tab, opened_tab, row_of, shot, wait_for

HAND = "bicchi_7_2_two_joint_hand"
SIZE = {"width": 1920, "height": 1080}

# Payloads that set window.__pwned when Viser's Markdown renders them as HTML (the first two run
# there; React drops on… attributes, so the <img> one is a check that nothing of it is rendered).
IFRAME = '<iframe srcdoc="<script>parent.__pwned=1</script>"></iframe>'
SVG = "<svg><script>window.__pwned=1</script></svg>"
IMG = '<img src=x onerror="window.__pwned=1">'
#: Short ones, for fields cut at 24 to 40 characters.
SHORT_SVG = "<svg><script>__pwned=1</script></svg>"
SHORT_IMG = "<img src=x onerror=__pwned=1>"
SHORT_FRAME = "<iframe srcdoc=<script>__pwned=1</script>>"

#: Collects the policy violations a page reports (an init script runs before the page's own).
VIOLATIONS = ("window.__violations = [];"
              "document.addEventListener('securitypolicyviolation', e => window.__violations.push("
              "{directive: e.violatedDirective, blocked: e.blockedURI, sample: (e.sample || '').slice(0, 80)}));")


# ------------------------------------------------------------------------------------------- servers
class OtherOrigin:
    """Another origin (another port of loopback) serving a script that sets ``__pwned`` and a page
    that runs it; it records every path asked for."""

    SCRIPT = b"window.__pwned = 'from another origin'; try { parent.__pwned = window.__pwned; } catch (e) {}"

    def __init__(self) -> None:
        requests = self.requests = []
        script = self.SCRIPT

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - the standard library's name
                requests.append(self.path)
                if self.path.startswith("/x.js"):
                    body, kind = script, "text/javascript"
                else:
                    body, kind = b"<!doctype html><title>other</title><script src=/x.js></script>", "text/html"
                self.send_response(200)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args) -> None:
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.host = self.url.removeprefix("http:")  # //127.0.0.1:port
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture(scope="module")
def other():
    server = OtherOrigin()
    yield server
    server.close()


@pytest.fixture
def unguarded(browser):
    """A browser context that ignores the page's Content-Security-Policy: what is tested there is the
    escaping alone."""
    ctx = browser.new_context(viewport=SIZE, bypass_csp=True)
    yield ctx
    ctx.close()


@pytest.fixture
def guarded(browser):
    """A browser context with the page's policy in force, collecting the violations it reports."""
    ctx = browser.new_context(viewport=SIZE, permissions=["clipboard-read", "clipboard-write"])
    ctx.add_init_script(VIOLATIONS)
    yield ctx
    ctx.close()


# ------------------------------------------------------------------------------------------- helpers
def not_pwned(page, settle: float = 1.5) -> None:
    """``window.__pwned`` stays undefined (checked for ``settle`` seconds: a frame's script runs
    after the frame loads) and nothing of the payloads became an element of the page."""
    deadline = time.monotonic() + wait_s(settle)
    while time.monotonic() < deadline:
        assert page.evaluate("typeof window.__pwned") == "undefined", page.evaluate("window.__pwned")
        time.sleep(0.1)
    found = page.evaluate("""() => ({
        iframes: document.querySelectorAll('iframe').length,
        svgScripts: document.querySelectorAll('svg script').length,
        images: document.querySelectorAll('img[src="x"]').length,
        links: Array.from(document.querySelectorAll('a[href]')).map(a => a.getAttribute('href'))
                    .filter(h => /javascript:|evil/i.test(h)).length})""")
    assert found == {"iframes": 0, "svgScripts": 0, "images": 0, "links": 0}, found


def shows(page, text: str, timeout: float = 15.0) -> None:
    """The page shows ``text`` literally (its characters, as text; the invisible word joiners that
    break autolinks aside)."""
    assert wait_for(lambda: text in page.locator("body").inner_text().replace(WORD_JOINER, ""), timeout), text


def hostile_model() -> dict:
    """§7.2 with a hostile name, lesson, contact, joint and link names (and a joint that moves no
    contact, so that its name appears in the analysis' warnings)."""
    m = copy.deepcopy(read_preset(HAND))
    m["name"] = IFRAME
    m["lesson"] = ("**A hostile lesson**: *every payload below is shown as text*, lists and code stay.\n\n"
                   f"- an image: {IMG}\n"
                   f"- a frame: {IFRAME}\n"
                   f"- a script: {SVG}\n"
                   "- a link [click me](javascript:window.__pwned=1) and an image ![x](/etc/hostname)\n"
                   "- no autolinks: https://evil.example/x www.evil.example x@evil.example\n"
                   "- code stays code: `<b>not bold</b>`\n\n"
                   "1. first\n2. second")
    for c in m["contacts"]:
        if c["name"] == "c1":
            c["name"] = IMG
        if c["link"] == "palm":
            c["link"] = SHORT_FRAME
    for link in m["links"]:
        if link["name"] == "palm":
            link["name"] = SHORT_FRAME
    m["joints"][0]["name"] = SVG
    m["joints"].append({"name": SHORT_SVG, "type": "revolute", "axis": [1.0, 0.0, 0.0], "origin": [0.0, 400.0, 0.0],
                        "parent": "ground", "child": "idle", "stiffness": 100.0})
    return m


def hand_dims_with_idle_joint() -> str:
    d = dims_text(HAND)
    return d.replace("q=2", "q=3")


# -------------------------------------------------------------------------------- reflected: links
def test_a_link_s_parameters_are_shown_as_text_and_run_nothing(app_server, unguarded):
    """``/?preset=<iframe…>`` (and ``y``, ``basis``, an unknown parameter's name): the link's problems
    name them, literally."""
    app, srv = app_server
    query = "&".join([f"preset={quote(IFRAME)}", f"y={quote(SHORT_SVG)}", f"basis={quote(SHORT_IMG)}",
                      f"{quote(SHORT_IMG)}=1", f"w={quote('https://evil.example')}"])
    page, tab = opened_tab(app, lambda: open_tab(unguarded, f"{srv.url}/?{query}"))
    shows(page, "The link could not be followed entirely")
    for literal in (IFRAME, SHORT_SVG[:24], SHORT_IMG, "'https://evil.example'"):
        shows(page, literal)
    not_pwned(page)
    assert tab.error_md.visible
    page.close()


@pytest.mark.parametrize("payload", ["srcdoc", "src"])
def test_through_a_token_server_a_link_loads_nothing_from_another_origin(browser, other, payload):
    """The token's first visit (``/?token=T&preset=…``) with a payload that would load a script (or a
    frame) from another origin: shown as text, nothing asked of the other origin, policy in force."""
    token = "injection-token-1234"
    value = (f'<iframe srcdoc="<script src={other.host}/x.js></script>">' if payload == "srcdoc"
             else f"<iframe src={other.host}/page.html></iframe>")
    assert len(value) <= 64  # the link's message quotes at most 64 characters of it
    app = build_app(access=Access(token=token))
    ctx = browser.new_context(viewport=SIZE)
    ctx.add_init_script(VIOLATIONS)
    try:
        with LiveServer(app) as srv:
            before = len(other.requests)
            page = open_tab(ctx, f"{srv.url}/?token={token}&preset={quote(value)}")
            assert "token=" not in page.url
            shows(page, value)
            not_pwned(page)
            assert other.requests[before:] == []
            page.close()
    finally:
        ctx.close()


# ------------------------------------------------------------------------------------ stored: models
def test_a_stored_model_s_name_lesson_and_names_are_shown_as_text(app_server, unguarded):
    """A model stored on the server and opened by its link (``/?model=<hash>``): its name (the header),
    its lesson (bold, italics, lists and code kept; HTML, links and images as text), a contact's name
    (the table), joint names (the warnings, a plot) and a link name (the Build tab) run nothing."""
    app, srv = app_server
    model = hostile_model()
    digest = app.state.explorer.classroom.models.put(model)
    page, tab = opened_tab(app, lambda: open_tab(unguarded, f"{srv.url}/?model={digest}",
                                                 shows=hand_dims_with_idle_joint()))
    assert tab.session.model == model
    # The header: the model's name, literally.
    shows(page, IFRAME)
    header = page.locator("p", has=page.locator("strong", has_text=IFRAME)).first
    assert "dims: t=" in header.inner_text()
    # The lesson: its Markdown kept...
    lesson = page.locator("div", has=page.get_by_text("A hostile lesson", exact=True)).last
    assert lesson.locator("strong", has_text="A hostile lesson").count() == 1
    assert lesson.locator("em", has_text="every payload below is shown as text").count() == 1
    assert lesson.locator("li").count() >= 8
    assert lesson.locator("code", has_text="<b>not bold</b>").count() == 1
    # ...and every payload in it shown as the characters it is made of.
    text = lesson.inner_text()
    for literal in (IMG, IFRAME, SVG, "[click me](javascript:window.__pwned=1)", "![x](/etc/hostname)",
                    "https://evil.example/x www.evil.example x@evil.example"):
        assert literal in text.replace(WORD_JOINER, ""), (literal, text)
    assert "\\" not in text  # no escape shows
    # A contact's name in the table; a joint's in the analysis' warnings (folded: in the DOM).
    page.get_by_role("cell", name=IMG, exact=True).first.wait_for(timeout=wait_ms(10_000))
    assert wait_for(lambda: f"joint '{SHORT_SVG}' moves no contact" in page.locator("body").text_content(), 10)
    not_pwned(page)
    shot(page, "80_injection_model_name_and_lesson")
    # The Build tab's dropdowns name the links and joints (text: Viser shows them as text).
    page.get_by_role("tab", name="Build").click()
    values = page.locator("input").evaluate_all("els => els.map(e => e.value)")
    assert SHORT_FRAME in values or "idle" in values, values
    choose(page, "Selected joint", SVG)
    assert wait_for(lambda: SVG in page.locator("input").evaluate_all("els => els.map(e => e.value)"), 10)
    # The Dynamics tab's plots name the joints (uPlot's legend: text).
    page.get_by_role("tab", name="Dynamics").click()
    page.get_by_role("button", name="Play transient").click()
    assert wait_for(lambda: SHORT_SVG in page.locator("body").inner_text(), 30)
    not_pwned(page)
    page.close()


def test_an_uploaded_file_s_name_and_model_are_shown_as_text(app_server, unguarded):
    """An upload: a file whose name is a payload (refused, its name in the message), then a model whose
    name and contact are payloads."""
    app, srv = app_server
    page, tab = opened_tab(app, lambda: open_tab(unguarded, srv.url))
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Files", exact=True).first.click()
    upload = page.locator("input[type=file]").first
    name = '<iframe srcdoc="&lt;script&gt;parent.__pwned=1&lt;&#47;script&gt;">.json'
    upload.set_input_files({"name": name, "mimeType": "application/json", "buffer": b"not json"})
    shows(page, "not a JSON file")
    shows(page, name)
    not_pwned(page)
    model = hostile_model()
    model["name"] = SVG
    upload.set_input_files({"name": "hostile.json", "mimeType": "application/json",
                            "buffer": json.dumps(model).encode()})
    assert wait_for(lambda: tab.session.model == model, 15)
    shows(page, hand_dims_with_idle_joint())
    shows(page, SVG)
    page.get_by_role("tab", name="Explore").click()
    shows(page, "A hostile lesson")
    not_pwned(page)
    page.close()


# ------------------------------------------------------------------------------- another user: names
def test_a_presenter_s_name_reaches_a_follower_as_text(app_server, unguarded):
    app, srv = app_server
    teacher, t_tab = opened_tab(app, lambda: open_tab(unguarded, srv.url))
    student, s_tab = opened_tab(app, lambda: open_tab(unguarded, srv.url))
    teacher.get_by_role("tab", name="Teach").click()
    box = row_of(teacher, "Presenter name").locator("input").first
    box.fill(SHORT_SVG)
    box.press("Enter")
    assert wait_for(lambda: t_tab.teach.name_in.value == SHORT_SVG, 10)
    teacher.get_by_role("button", name="Start presenting").click()
    assert wait_for(lambda: SHORT_SVG in s_tab.teach.presenter_pick.options, 10)
    student.get_by_role("tab", name="Teach").click()
    choose(student, "Presenter", SHORT_SVG)
    student.get_by_role("button", name="Follow presenter").click()
    shows(student, f"Following {SHORT_SVG}")  # the panel (and the notification)
    not_pwned(student)
    shot(student, "81_injection_presenter_name_follower")
    teacher.get_by_role("button", name="Stop presenting").click()
    shows(student, "the presenter stopped presenting")
    not_pwned(student)
    teacher.close()
    student.close()


# ----------------------------------------------------------------------------------------- the policy
def test_the_explorer_page_carries_its_content_security_policy(app_server):
    app, srv = app_server
    r = httpx.get(f"{srv.url}/", timeout=30)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    d = csp.parse(r.headers[csp.HEADER])
    assert d["default-src"] == ["'self'"]
    script = d["script-src"]
    assert "'self'" in script and "'unsafe-inline'" not in script and "'strict-dynamic'" not in script
    # Only its own scripts: hashes and keywords, no host, scheme or wildcard besides 'self'.
    assert all(s.startswith("'") for s in script), script
    # Every inline script of the page (the explorer's, Viser's loader) and the client the loader
    # unpacks are allowed by their hashes; nothing else is.
    from grasp_explorer.frontend.viser_page import viser_client

    inline = csp.inline_scripts(r.text)
    assert len(inline) == 2
    hashes = {csp.sha256_source(s) for s in inline} | {csp.sha256_source(viser_client(r.text)[1])}
    assert {s for s in script if s.startswith("'sha256-")} == hashes
    assert d["connect-src"] == ["'self'", "data:"]  # the websocket: 'self' (ws: of this host and port)
    assert d["frame-src"] == ["'none'"] and d["object-src"] == ["'none'"]
    assert d["base-uri"] == ["'self'"] and d["frame-ancestors"] == ["'self'"] and d["form-action"] == ["'self'"]
    assert d["worker-src"] == ["'self'", "blob:"] and d["img-src"] == ["'self'", "data:"]
    assert d["style-src"] == ["'self'", "'unsafe-inline'"]
    for directive, source, why in csp.EXPLORER_NEEDS:  # what Viser needs, each with its reason
        assert source in d[directive] and why
    # The docs get theirs (Swagger UI's inline start-up script by hash); the token's hop page, none at all.
    for path in ("/docs", "/redoc"):
        r = httpx.get(f"{srv.url}{path}", timeout=30)
        dd = csp.parse(r.headers[csp.HEADER])
        assert set(dd["script-src"]) == {"'self'"} | {csp.sha256_source(s) for s in csp.inline_scripts(r.text)}
        assert dd["object-src"] == ["'none'"] and dd["connect-src"] == ["'self'"]
    hop = Access(token="injection-token-1234").check(
        "/", "token=injection-token-1234", [("host", "127.0.0.1"), ("sec-fetch-site", "cross-site")])
    assert dict(hop.headers)["content-security-policy"] == csp.STATIC_POLICY


def test_html_that_escaped_the_escaping_runs_no_script_and_loads_nothing_from_elsewhere(app_server, guarded, other):
    """With the policy on, raw HTML put into the panel (what a missed escaping would do) runs no
    script, inline or from another origin; a script element added to the page cannot load from
    another origin either.  (The other origin's script does run where no policy forbids it.)"""
    app, srv = app_server
    page, tab = opened_tab(app, lambda: open_tab(guarded, srv.url))
    before = len(other.requests)
    raw = (f"{IFRAME} {SVG} <img src=x onerror=\"window.__pwned=1\"> "
           f'<iframe srcdoc="<script src={other.host}/x.js></script>"></iframe> '
           f"<iframe src={other.host}/page.html></iframe> "
           f'<svg><script href="{other.url}/x.js"></script></svg> escaped-not')
    with tab.lock:
        tab.error_md.content = raw  # unescaped, on purpose
        tab.error_md.visible = True
    shows(page, "escaped-not")
    time.sleep(wait_s(1.5))
    assert page.evaluate("typeof window.__pwned") == "undefined"
    # A script element from another origin, added by a script that runs in the page.
    page.evaluate("""url => new Promise(done => { const s = document.createElement('script'); s.src = url;
        s.onload = () => done('loaded'); s.onerror = () => done('refused'); document.head.appendChild(s); })""",
                  f"{other.url}/x.js?added")
    time.sleep(wait_s(0.5))
    assert page.evaluate("typeof window.__pwned") == "undefined"
    assert other.requests[before:] == [], other.requests[before:]  # nothing was even asked for
    violations = page.evaluate("window.__violations")
    directives = {v["directive"] for v in violations}
    assert {"script-src-elem", "frame-src"} <= directives, violations
    assert any(v["blocked"].startswith(other.url) for v in violations), violations
    page.close()
    # The control: the same script, on a page whose policy does not forbid it, runs.
    control = guarded.new_page()
    control.goto(f"{other.url}/page.html")
    assert wait_for(lambda: control.evaluate("window.__pwned") == "from another origin", 10)
    control.close()


def _exercise(page) -> None:
    """What uses the page's scripts: Copy link (the clipboard), presentation mode, the hover preview,
    a transient and its plots."""
    page.get_by_role("tab", name="Teach").click()
    page.get_by_role("button", name="Copy link").click()
    assert wait_for(lambda: (page.evaluate("window.__graspExplorerLink") or "").startswith("http"), 10)
    page.get_by_text("Presentation mode", exact=True).first.click()
    assert wait_for(lambda: page.evaluate("!!document.getElementById('grasp-explorer-presentation')"), 10)
    page.get_by_text("Presentation mode", exact=True).first.click()
    assert wait_for(lambda: not page.evaluate("!!document.getElementById('grasp-explorer-presentation')"), 10)
    page.get_by_role("tab", name="Build").click()
    page.get_by_text("Add contact on click", exact=True).first.click()
    assert wait_for(lambda: page.evaluate("!!(window.__graspHover && window.__graspHover.cfg.enabled)"), 10)
    page.mouse.move(900, 500)
    page.mouse.move(960, 540)
    page.get_by_text("Add contact on click", exact=True).first.click()
    page.get_by_role("tab", name="Dynamics").click()
    page.get_by_role("button", name="Play transient").click()
    page.locator(".uplot").first.wait_for(timeout=wait_ms(30_000))


def test_the_explorer_works_under_its_policy_with_no_violation(app_server, guarded):
    app, srv = app_server
    problems: list[str] = []
    page = guarded.new_page()
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(str(e)))
    response = page.goto(f"{srv.url}/?preset={HAND}&y=0.5,0")
    assert "'unsafe-inline'" not in csp.parse(response.headers[csp.HEADER.lower()])["script-src"]  # in force
    page.get_by_text(dims_text(HAND)).first.wait_for(timeout=wait_ms(60_000))
    _exercise(page)
    time.sleep(wait_s(1.0))
    assert page.evaluate("window.__violations") == []
    assert not [p for p in problems if "Content Security Policy" in p or "Refused" in p], problems
    page.close()


def test_viser_s_own_port_serves_its_page_under_the_policy(browser):
    """``--viser-port``: Viser's own page, served by Viser, gets the policy too and works."""
    from grasp_explorer.frontend.app import ExplorerSettings, free_port
    from grasp_explorer.main import MAX_WS_FRAME

    app = build_app(explorer_settings=ExplorerSettings(port=free_port(), max_frame_bytes=MAX_WS_FRAME))
    ctx = browser.new_context(viewport=SIZE)
    ctx.add_init_script(VIOLATIONS)
    try:
        with LiveServer(app):
            url = f"http://127.0.0.1:{app.state.explorer.port}/"
            r = httpx.get(url, timeout=30)
            d = csp.parse(r.headers[csp.HEADER])
            assert "'unsafe-inline'" not in d["script-src"] and d["frame-src"] == ["'none'"]
            page = open_tab(ctx, url)
            assert page.evaluate("window.__violations") == []
            page.close()
    finally:
        ctx.close()


def test_docs_render_under_their_policy_with_no_violation(browser):
    with LiveServer(build_app(explorer=False)) as srv:
        ctx = browser.new_context(viewport=SIZE)
        ctx.add_init_script(VIOLATIONS)
        page = ctx.new_page()
        for path in ("/docs", "/redoc"):  # in force
            policy = csp.parse(page.request.get(f"{srv.url}{path}").headers[csp.HEADER.lower()])
            assert policy["object-src"] == ["'none'"]
        page.goto(f"{srv.url}/docs")
        page.locator(".opblock-summary-path", has_text="/api/decompose").first.wait_for(timeout=wait_ms(30_000))
        assert page.evaluate("window.__violations") == []
        page.goto(f"{srv.url}/redoc")
        page.get_by_text("/api/decompose").first.wait_for(timeout=wait_ms(30_000))
        time.sleep(wait_s(1.0))
        # ReDoc asks its CDN for its logo (an image, not shown offline anyway): the one thing refused.
        assert all(v["directive"] == "img-src" and v["blocked"].startswith("https://cdn.redoc.ly/")
                   for v in page.evaluate("window.__violations")), page.evaluate("window.__violations")
        ctx.close()

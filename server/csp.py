"""Content-Security-Policy headers for the HTML pages the server returns.

A policy names what a page may load and run; a script that got into a page some other way (text
that should have been escaped, an extension of the page by another site) is refused by the browser.
The pages' own inline scripts are allowed by their SHA-256 hashes (:func:`script_hashes`), so that
no other inline script, ``on…=`` attribute or ``javascript:`` URL runs; scripts from other origins
never load.

* :func:`explorer_policy`: the explorer's page (Viser's client, :mod:`grasp_explorer.frontend.web`).
  What Viser 1.1's client needs beyond ``'self'``, each named in :data:`EXPLORER_NEEDS`.
* :func:`docs_policy`: ``/docs`` (Swagger UI) and ``/redoc`` (ReDoc), served offline.
* :data:`STATIC_POLICY`: a page with no script or style at all (the token's hop page).
"""

from __future__ import annotations

import base64
import hashlib
import re
from typing import Iterable

#: The response header.
HEADER = "Content-Security-Policy"

#: What Viser's client (1.1) needs beyond its own origin: (directive, source, why).  Each was found in
#: Chromium by taking it away (the page then reports violations, or breaks); tests/test_gui_injection.py
#: uses the explorer under the policy and checks that no violation is reported.
EXPLORER_NEEDS = (
    ("script-src", "'wasm-unsafe-eval'",
     "the page's inline loader unpacks the client (a zstd blob) with WebAssembly; the client's own zstd "
     "decoder and the Gaussian-splat sorter are WebAssembly too"),
    ("script-src", "'unsafe-eval'",
     "the explorer's scripts in the page (clipboard, presentation mode, the Build tab's hover preview: "
     "frontend/page.py run_js) reach it as RunJavascriptMessage, which it runs with Function(source)"),
    ("style-src", "'unsafe-inline'", "Mantine and the loader write <style> elements"),
    ("worker-src", "blob:", "its websocket worker (and the splat sorter) are module workers made from blob: URLs"),
    ("img-src", "data:", "its icons and logo are data: URLs"),
    ("connect-src", "data:",
     "it fetches data: URLs: the splat sorter's WebAssembly as it loads, the environment map's image"),
)


def sha256_source(text: str) -> str:
    """The CSP source expression that allows an inline script (or style) whose text is ``text``."""
    digest = hashlib.sha256(text.encode("utf-8")).digest()
    return "'sha256-" + base64.b64encode(digest).decode("ascii") + "'"


_SCRIPT = re.compile(r"<script\b([^>]*)>(.*?)</script\s*>", re.IGNORECASE | re.DOTALL)


def inline_scripts(html: str) -> list[str]:
    """The texts of the inline ``<script>`` elements of ``html`` (those without ``src``)."""
    return [body for attrs, body in _SCRIPT.findall(html) if not re.search(r"\bsrc\s*=", attrs, re.IGNORECASE)]


def script_hashes(html: str) -> list[str]:
    """The hash sources of ``html``'s inline scripts."""
    return [sha256_source(s) for s in inline_scripts(html)]


def policy(directives: dict[str, Iterable[str]]) -> str:
    """The header's value: ``name source source; …`` in the given order."""
    return "; ".join(" ".join([name, *sources]) for name, sources in directives.items())


def explorer_policy(hashes: Iterable[str]) -> str:
    """The explorer page's policy: its own origin, the inline scripts whose ``hashes`` are given, and
    what Viser's client needs (:data:`EXPLORER_NEEDS`); websockets only to this server ('self' covers
    ws: and wss: of the page's own host and port); no frames, plugins, other bases or form targets,
    and no framing by other sites."""
    directives: dict[str, list[str]] = {
        "default-src": ["'self'"],
        "script-src": ["'self'", *dict.fromkeys(hashes)],
        "style-src": ["'self'"],
        "img-src": ["'self'"],
        "connect-src": ["'self'"],
        "worker-src": ["'self'"],
        "frame-src": ["'none'"],
        "object-src": ["'none'"],
        "base-uri": ["'self'"],
        "form-action": ["'self'"],
        "frame-ancestors": ["'self'"],
    }
    for name, source, _why in EXPLORER_NEEDS:
        directives[name].append(source)
    return policy(directives)


def docs_policy(hashes: Iterable[str]) -> str:
    """``/docs`` and ``/redoc``: their scripts from this server (Swagger UI's inline start-up script
    by hash), their inline styles, data: images and fonts, ReDoc's blob: worker, requests (the
    OpenAPI document, "Try it out") to this server only."""
    return policy({
        "default-src": ["'self'"],
        "script-src": ["'self'", *dict.fromkeys(hashes)],
        "style-src": ["'self'", "'unsafe-inline'"],
        "img-src": ["'self'", "data:"],
        "font-src": ["'self'", "data:"],
        "connect-src": ["'self'"],
        "worker-src": ["'self'", "blob:"],
        "frame-src": ["'none'"],
        "object-src": ["'none'"],
        "base-uri": ["'self'"],
        "form-action": ["'self'"],
        "frame-ancestors": ["'self'"],
    })


#: A page without scripts, styles or images of its own (the hop page of :mod:`grasp_explorer.guard`).
STATIC_POLICY = policy({"default-src": ["'none'"], "base-uri": ["'none'"], "form-action": ["'none'"],
                        "frame-ancestors": ["'none'"]})


def parse(value: str) -> dict[str, list[str]]:
    """A policy's directives (name -> sources), for checks and tests."""
    out: dict[str, list[str]] = {}
    for part in value.split(";"):
        words = part.split()
        if words:
            out.setdefault(words[0].lower(), words[1:])
    return out

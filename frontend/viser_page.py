"""Viser's page as the browser runs it, for its Content-Security-Policy.

Viser's ``index.html`` (1.1) is one inline loader script that unpacks the client (a zstd blob,
base-88 text in its ``data-p`` attribute) with WebAssembly and inserts it as an inline ``<style>``
and an inline ``<script type="module">``.  A policy that allows only the page's own scripts must name
both inline scripts by their hashes: :func:`viser_client` unpacks the client as the loader does, and
:func:`page_policy` gives the policy (:func:`grasp_explorer.csp.explorer_policy`) of the explorer's
page (Viser's with the explorer's own script, :mod:`grasp_explorer.frontend.web`) or of Viser's own
(:func:`viser_page_policy`, served on ``--viser-port``).
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import viser

from grasp_explorer import csp

#: Viser's prebuilt client.
CLIENT_BUILD = Path(viser.__file__).resolve().parent / "client" / "build"

#: The alphabet of the base-88 text in which Viser's page carries its packed client (index.html's loader).
_B88 = "!#$%()*+,-./0123456789:;=?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_abcdefghijklmnopqrstuvwxyz{|}~"
_LOADER = re.compile(r'<script data-p="([^"]*)" data-ss="(\d+)" data-cs="(\d+)">')


def _base88(text: str) -> bytes:
    """The loader's ``de``: groups of 5 characters -> 4 bytes (big-endian), a shorter last group ->
    one byte fewer than its characters."""
    digit = {c: i for i, c in enumerate(_B88)}
    out = bytearray()
    whole = len(text) - len(text) % 5
    for i in range(0, whole, 5):
        v = 0
        for c in text[i:i + 5]:
            v = v * 88 + digit[c]
        out += v.to_bytes(4, "big")
    if len(text) > whole:
        v = 0
        for c in text[whole:]:
            v = v * 88 + digit[c]
        out += v.to_bytes(len(text) - whole - 1, "big")
    return bytes(out)


def viser_client(index_html: str) -> tuple[str, str]:
    """(the style sheet, the module script) that Viser's page unpacks and inserts as inline
    ``<style>`` and ``<script type="module">`` elements (RuntimeError if it cannot be unpacked: Viser
    changed, and the page's policy could not allow its script)."""
    import zstandard  # viser's own dependency

    m = _LOADER.search(index_html)
    if m is None:
        raise RuntimeError("viser's index.html has no packed client where the explorer expects it (viser changed?)")
    ss, cs = int(m.group(2)), int(m.group(3))
    try:
        raw = zstandard.ZstdDecompressor().decompress(_base88(m.group(1)), max_output_size=ss + cs)
    except (KeyError, zstandard.ZstdError) as exc:
        raise RuntimeError(f"viser's packed client cannot be unpacked ({exc}; viser changed?)") from None
    if len(raw) != ss + cs:
        raise RuntimeError("viser's packed client is not the size its page says (viser changed?)")

    def text(b: bytes) -> str:  # as the page's TextDecoder reads it (a leading BOM dropped)
        return b.decode("utf-8", "replace").removeprefix("\ufeff")
    return text(raw[:ss]), text(raw[ss:])


def page_hashes(html: str) -> list[str]:
    """The hash sources of every script a page built on Viser's runs inline: its own inline scripts
    and the client its loader unpacks."""
    _style, code = viser_client(html)
    return csp.script_hashes(html) + [csp.sha256_source(code)]


@functools.lru_cache(maxsize=4)
def page_policy(html: str) -> str:
    """The Content-Security-Policy of a page built on Viser's (the explorer's, or Viser's own)."""
    return csp.explorer_policy(page_hashes(html))


def viser_page_policy() -> str:
    """The policy of Viser's own page (served as it is, on ``--viser-port``)."""
    return page_policy((CLIENT_BUILD / "index.html").read_text(encoding="utf-8"))



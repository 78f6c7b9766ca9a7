"""The escaping of every string that reaches the explorer's page (grasp_explorer.frontend.text).

``md_text`` must make any string into Markdown that shows exactly that string (folded to one line),
``md_lesson`` must keep a lesson's emphasis, code spans, lists and paragraphs and nothing else (no
HTML, links, images).  Both are checked against a CommonMark renderer (markdown-it-py, with raw HTML
on, as Viser's Markdown has it) on chosen and generated strings; tests/test_gui_injection.py checks
them in Viser's own Markdown in Chromium.
"""

from __future__ import annotations

import html
import re

import pytest
from hypothesis import given, settings, strategies as st

from grasp_explorer.frontend.text import (ELLIPSIS, MAX_TEXT, MD_PUNCTUATION, WORD_JOINER, md_attr, md_lesson,
                                          md_text, plain_text)

markdown_it = pytest.importorskip("markdown_it")
MD = markdown_it.MarkdownIt("commonmark", {"html": True}).enable("table").enable("strikethrough")

HOSTILE = [
    '<img src=x onerror="window.__pwned=1">',
    '<iframe srcdoc="<script>parent.__pwned=1</script>"></iframe>',
    "<svg><script>window.__pwned=1</script></svg>",
    "<script>window.__pwned=1</script>",
    "[click](javascript:alert(1))",
    "![x](/etc/passwd)",
    "<http://evil.example>",
    "**bold** _it_ `code` ~~gone~~ # head | cell |",
    "&amp; &lt; &#60; &copy;",
    "1. a list? - or + this",
    "> a quote",
    "back\\slash \\* and a trailing \\",
    "line one\nline two\r\nthree\tfour\x00five\u2028six",
    "it's \"quoted\"",
]
#: Viser's server-side rewriting of Markdown images into data URLs of server files.
VISER_IMAGE = re.compile(r"\!\[([^]]*)\]\(([^]]*)\)")


def rendered_text(markdown: str) -> str:
    """The text a browser would show for ``markdown`` (CommonMark, raw HTML allowed), with the word
    joiners (invisible) taken out."""
    out = MD.render(markdown)
    return html.unescape(re.sub(r"<[^>]+>", "", out)).strip().replace(WORD_JOINER, "")


def tags(markdown: str) -> set[str]:
    return set(re.findall(r"<([a-zA-Z][a-zA-Z0-9]*)", MD.render(markdown)))


# ------------------------------------------------------------------------------------------ md_text
@pytest.mark.parametrize("s", HOSTILE)
def test_md_text_shows_exactly_the_string_and_nothing_else(s):
    out = md_text(s)
    assert "<" not in out and ">" not in out and '"' not in out and "'" not in out
    assert tags(out) <= {"p"}, MD.render(out)
    assert rendered_text(out) == " ".join(plain_text(s).split())
    assert not VISER_IMAGE.search(out)


def test_md_text_escapes_every_meaningful_punctuation_and_html_special():
    s = "".join(sorted(MD_PUNCTUATION)) + "&<>\"'"
    out = md_text(s)
    for ch in MD_PUNCTUATION:
        assert "\\" + ch in out, ch
    for ch, entity in (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ('"', "&quot;"), ("'", "&#39;")):
        assert entity in out, ch
    assert rendered_text(out) == s


def test_md_text_folds_lines_and_cuts_absurd_lengths():
    assert md_text("a\nb\r\nc\td\u2028e") == "a b c d e"
    long = "x" * 10_000
    out = md_text(long)
    assert len(out) == MAX_TEXT and out.endswith(ELLIPSIS)
    assert md_text(long, limit=0) == long
    assert md_text("abcdef", limit=4) == "abc" + ELLIPSIS


def test_md_text_makes_no_autolink():
    for s in ("https://evil.example/x", "www.evil.example", "x@evil.example", "mailto:x@evil.example"):
        out = md_text(s)
        assert WORD_JOINER in out and rendered_text(out) == s


@settings(max_examples=400, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("<>&\"'\\`*_{}[]()#+-.!|~:@ ab1\n\t=^$;/")), max_size=60))
def test_md_text_of_any_string_is_that_string(s):
    out = md_text(s, limit=0)
    assert tags(out) <= {"p"}, (s, MD.render(out))
    assert rendered_text(out) == " ".join(plain_text(s, limit=0).split())
    assert not VISER_IMAGE.search(out)


def test_md_attr_and_plain_text():
    assert md_attr("c1.fx 'a' <b> & \"q\"") == "c1.fx &#x27;a&#x27; &lt;b&gt; &amp; &quot;q&quot;"
    assert plain_text("  two\nlines  ") == "two lines"
    assert plain_text("<img src=x>") == "<img src=x>"  # text places: React escapes, an entity would show


# ---------------------------------------------------------------------------------------- md_lesson
LESSON = ("**Two fingers** squeeze a *ball*; `E y` is the squeeze and `a < b && c` stays code.\n\n"
          "- first point\n- second, with **bold**\n  1. nested\n\n1. one\n2. two\n\n"
          "> *Edited from **x**.* quoted\n\nA last paragraph with [1 1 | 1 0 0]ᵀ and y > 0.69.")


def test_md_lesson_keeps_emphasis_code_lists_paragraphs_and_quotes():
    out = md_lesson(LESSON)
    rendered = MD.render(out)
    assert tags(out) == {"p", "strong", "em", "code", "ul", "ol", "li", "blockquote"}, rendered
    assert "<code>a &lt; b &amp;&amp; c</code>" in rendered and "<code>E y</code>" in rendered
    assert "[1 1 | 1 0 0]ᵀ and y &gt; 0.69." in rendered


@pytest.mark.parametrize("s", HOSTILE + [
    "`<img src=x onerror=1>` then <b>bold</b>",
    "`![x](/etc/passwd)` in code",
    "``unclosed <img src=x onerror=1>",
    "# heading\n\nsetext\n===\n\n---\n\n| a | b |\n|---|---|\n\n```\nfence <b>\n```\n\n~~~\nfence\n~~~",
    "\\[x\\](http://evil.example) and \\<b\\> and \\`",
    "- [ ] task\n- [x](javascript:1)",
    "<div>\n\n*md*\n\n</div>",
    "[ref]: http://evil.example\n\n[ref]",
])
def test_md_lesson_has_no_html_link_image_heading_table(s):
    out = md_lesson(s)
    allowed = {"p", "strong", "em", "code", "ul", "ol", "li", "blockquote", "br", "pre"}
    assert tags(out) <= allowed, MD.render(out)
    assert not VISER_IMAGE.search(out)


def test_md_lesson_keeps_a_code_span_as_written_but_breaks_viser_s_image_rewrite():
    assert md_lesson("`a <b> & c`") == "`a <b> & c`"
    assert md_lesson("`![x](/etc/passwd)`") == f"`!{WORD_JOINER}[x](/etc/passwd)`"
    assert md_lesson("``code with ` tick``") == "``code with ` tick``"


def test_md_lesson_escapes_of_the_lesson_stay_escapes():
    assert rendered_text(md_lesson("\\*not italic\\* and \\[x\\]")) == "*not italic* and [x]"


@settings(max_examples=400, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("<>&\"'\\`*_[]()!#|~-=+.:@ ab1\n")), max_size=80))
def test_md_lesson_of_any_string_has_no_html_link_or_image(s):
    out = md_lesson(s)
    allowed = {"p", "strong", "em", "code", "ul", "ol", "li", "blockquote", "br", "pre"}
    assert tags(out) <= allowed, (s, MD.render(out))
    assert not VISER_IMAGE.search(out)

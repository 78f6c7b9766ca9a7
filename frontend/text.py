"""Every string that reaches the explorer's page from outside the code goes through one of these.

Viser's Markdown widget (``gui.add_markdown``, a handle's ``.content``) renders raw HTML: an
``<iframe srcdoc="<script>…">`` or an SVG ``<script>`` in it runs with the page's origin.  A model's
name, lesson, contacts, joints, links and units, a link's parameters, an uploaded file's name and
contents, a presenter's name and any error message (which may echo any of these) are therefore put
into Markdown only through

* :func:`md_text` — plain text: HTML-escaped (``& < > " '``), CommonMark's (and GitHub's) meaningful
  ASCII punctuation backslash-escaped, so that it is shown literally, with no emphasis, link, image,
  autolink, code, heading, list, table or strikethrough; newlines folded to spaces; cut with an
  ellipsis past ``limit`` characters;
* :func:`md_lesson` — a model's lesson: the Markdown a lesson needs (bold, italics, inline code,
  lists, paragraphs, and the ``>`` quotes of an edited model's lesson) and nothing else: no raw HTML,
  no links or images, no headings, tables, strikethrough or code fences;
* :func:`md_attr` — text inside a quoted attribute of the HTML the code itself writes (a tooltip).

Viser shows a widget's label, hint, a dropdown's options, a notification's title and body, a
modal's title and a folder's or tab's name as text (React escapes them; checked in Chromium), so
:func:`plain_text` only folds newlines and cuts the length there: HTML-escaping them would show
``&lt;`` on the screen.

Viser's server also rewrites every Markdown image ``![alt](path)`` into a data URL of the image file
at ``path`` *on the server* (``viser._gui_handles._parse_markdown``, by a regular expression that
knows nothing of code spans); both Markdown functions leave no ``![`` in their output.
"""

from __future__ import annotations

import html
import re

#: The longest text :func:`md_text` and :func:`plain_text` keep (characters; longer: cut, with "…").
MAX_TEXT = 300
#: The longest message (an error, a link's problems) the panel shows.
MAX_MESSAGE = 2000
#: The longest lesson :func:`md_lesson` keeps (a model's lesson may have 20 000 characters).
MAX_LESSON = 20_000
ELLIPSIS = "…"

#: ASCII punctuation with a meaning in CommonMark or GitHub's Markdown (emphasis, code, links and
#: images, headings, lists, tables, strikethrough, autolinks, escapes), escaped in plain text.
MD_PUNCTUATION = frozenset("\\`*_{}[]()#+-.!|~")
#: HTML's special characters and what stands for them.
_HTML = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}
#: Control characters (C0, DEL, C1) and Unicode's line and paragraph separators: folded to spaces.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]+")
_ASCII_PUNCTUATION = frozenset("!\"#$%&'()*+,-./:;<=>?@[\\]^_`{|}~")
#: An invisible character that breaks what must not be read together: ``![`` inside a code span
#: (kept as written otherwise), so that viser's image rewriting finds none; an autolink.
WORD_JOINER = "\u2060"
#: Where GitHub's Markdown would make a link of plain text (``http://``, ``www.``, ``name@host``): it
#: finds them in the text *after* escapes are resolved, so a word joiner goes there instead.
_AUTOLINK = re.compile(r"(?<=:)(?=//)|(?<=www)(?=\.)|(?=@)", re.IGNORECASE)


def _cut(text: str, limit: int) -> str:
    if limit > 0 and len(text) > limit:
        return text[:max(limit - 1, 0)].rstrip() + ELLIPSIS
    return text


def plain_text(value: object, limit: int = MAX_TEXT) -> str:
    """``value`` for a place viser shows as text (a label, a hint, a notification): one line, at most
    ``limit`` characters (0: no limit), otherwise as it is."""
    return _cut(" ".join(_CONTROL.sub(" ", str(value)).split()), limit)


def md_text(value: object, limit: int = MAX_TEXT) -> str:
    """``value`` as Markdown that shows exactly its characters (one line, at most ``limit`` of them;
    0: no limit): nothing in it is HTML or Markdown any more, nor a link."""
    text = plain_text(value, limit)
    return _unlinked_markdown([(ch, _HTML.get(ch) or ("\\" + ch if ch in MD_PUNCTUATION else ch)) for ch in text])


def _unlinked_markdown(shown: list[tuple[str, str]]) -> str:
    """The Markdown of ``shown`` (pairs: a character as it will be shown, its Markdown), with a word
    joiner wherever the shown text would become an autolink."""
    cuts = {m.start() for m in _AUTOLINK.finditer("".join(ch for ch, _ in shown))}
    return "".join((WORD_JOINER if k in cuts else "") + md for k, (_, md) in enumerate(shown))


def md_attr(value: object, limit: int = MAX_TEXT) -> str:
    """``value`` inside a quoted attribute of raw HTML in Markdown (``<span title='…'>``): one line,
    HTML-escaped (Markdown is not read inside an HTML tag)."""
    return html.escape(plain_text(value, limit), quote=True)


# ------------------------------------------------------------------------------------- lessons
#: What a lesson's line may start with and keep: indentation, ``>`` quote markers, a list marker.
_LINE_START = re.compile(r"(?P<indent>[ \t]*)(?P<quote>(?:>[ \t]?)*)(?P<marker>(?:[-*+]|\d{1,9}[.)])(?=[ \t]|$))?")
#: A line of only ``-``, ``=``, ``*``, ``_`` (and blanks): a thematic break or a setext heading's line.
_RULE_LINE = re.compile(r"[ \t]*[-=*_][-=*_ \t]*")
#: Escaped in a lesson outside code spans: HTML's ``& < >``, links and images ``[ ] !``, headings
#: ``#``, tables ``|``, strikethrough and fences ``~``, escapes ``\``.
_LESSON_ESCAPE = frozenset("[]!#|~\\")


def _lesson_char(ch: str) -> str:
    if ch in "&<>":
        return _HTML[ch]
    return "\\" + ch if ch in _LESSON_ESCAPE else ch


def _literal(ch: str) -> str:
    """``ch`` shown as itself (an escaped character of the lesson: ``\\*`` stays a star)."""
    if ch in "&<>\"'":
        return _HTML[ch]
    return "\\" + ch if ch in _ASCII_PUNCTUATION else ch


def _lesson_inline(text: str) -> str:
    """One line of a lesson past its line-start markers: code spans kept, the rest escaped."""
    out: list[str] = []
    shown: list[tuple[str, str]] = []  # the text since the last code span: (character shown, its Markdown)

    def flush() -> None:
        out.append(_unlinked_markdown(shown))
        shown.clear()

    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\\":  # the lesson's own escape: the character after it is shown as itself
            if i + 1 < n and text[i + 1] in _ASCII_PUNCTUATION:
                shown.append((text[i + 1], _literal(text[i + 1])))
                i += 2
            else:
                shown.append(("\\", "\\\\"))
                i += 1
            continue
        if ch == "`":
            j = i
            while j < n and text[j] == "`":
                j += 1
            run = j - i
            close = _closing_run(text, j, run)
            if close is None:  # no closing run on this line: literal backticks
                shown.extend(("`", "\\`") for _ in range(run))
                i = j
                continue
            flush()
            out.append(text[i:j] + text[j:close].replace("![", "!" + WORD_JOINER + "[") + text[close:close + run])
            i = close + run
            continue
        shown.append((ch, _lesson_char(ch)))
        i += 1
    flush()
    return "".join(out)


def _closing_run(text: str, start: int, run: int):
    """Where the next run of exactly ``run`` backticks starts at or after ``start`` (None: none)."""
    i, n = start, len(text)
    while i < n:
        if text[i] != "`":
            i += 1
            continue
        j = i
        while j < n and text[j] == "`":
            j += 1
        if j - i == run:
            return i
        i = j
    return None


def md_lesson(value: object, limit: int = MAX_LESSON) -> str:
    """A lesson as Markdown with **bold**, *italics*, ``inline code``, lists, paragraphs and ``>``
    quotes, and nothing else: HTML's ``& < >`` and ``[ ] !`` (links, images), ``#`` (headings), ``|``
    (tables), ``~`` (strikethrough, fences) and lines that would be a rule or a setext heading are
    escaped, autolinks (``http://``, ``www.``, ``a@b``) broken by a word joiner; a code span (closed on
    its line) is kept as written.  A backslash of the lesson escapes the character after it, as in
    Markdown.  At most ``limit`` characters."""
    text = _cut(str(value).replace("\r\n", "\n").replace("\r", "\n"), limit)
    lines = []
    for line in text.split("\n"):
        line = _CONTROL.sub(" ", line.replace("\t", "    "))
        if _RULE_LINE.fullmatch(line) and line.strip():
            lines.append("".join("\\" + ch if ch in "-=*_" else ch for ch in line))
            continue
        m = _LINE_START.match(line)  # indentation, quote markers and a list marker stay Markdown's
        lines.append(line[:m.end()] + _lesson_inline(line[m.end():]))
    return "\n".join(lines)


__all__ = ["MAX_TEXT", "MAX_MESSAGE", "MAX_LESSON", "plain_text", "md_text", "md_attr", "md_lesson"]

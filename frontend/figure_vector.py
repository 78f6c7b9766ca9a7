"""A figure as vector graphics: SVG and PDF, written by hand (no plotting library), editable in Inkscape or
Illustrator (every arrow one path, every text real text) and crisp at any zoom.

:func:`vector_figure` lays the figure out as :mod:`grasp_explorer.frontend.figure` lays out a PNG (the
scene box and the caption panel with its legend, the same wrapping rules) and draws the scene's
:class:`~grasp_explorer.frontend.scene.picture.Picture` through :func:`~grasp_explorer.frontend.figure_marks.scene_marks`.
:meth:`VectorFigure.svg` writes SVG 1.1 (every string XML-escaped, no script); :meth:`VectorFigure.pdf`
writes a one-page PDF 1.4: one content stream (m, l, c, re, f, S, B operators, RGB colours), an ExtGState
per opacity, the object's translucent faces as a transparency group (a form XObject), and text in the
standard Helvetica (WinAnsi encoding) with Greek letters and the minus sign from the standard Symbol
font; 1 px of the figure is 0.75 pt (96 px per inch).  Text is measured with Helvetica's metrics
(:func:`text_width`), the font a PDF viewer draws it in and the one SVG asks for first.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Optional
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from .figure import BACKGROUNDS, Caption, Line, body_size, check_size, fit_caption, label_sizes, layout
from .figure_marks import Layer, Mark, View, label_marks, scene_marks
from .scene.picture import Picture

#: Helvetica's advance widths (1/1000 em) of the printable ASCII characters, from its AFM file.
_HELV = [278, 278, 355, 556, 556, 889, 667, 191, 333, 333, 389, 584, 278, 333, 278, 278, 556, 556, 556, 556, 556,
         556, 556, 556, 556, 556, 278, 278, 584, 584, 584, 556, 1015, 667, 667, 722, 722, 667, 611, 778, 722, 278,
         500, 667, 556, 833, 722, 778, 667, 778, 722, 667, 611, 722, 667, 944, 667, 667, 611, 278, 278, 278, 469,
         556, 333, 556, 556, 500, 556, 556, 278, 556, 556, 222, 222, 500, 222, 833, 556, 556, 556, 556, 333, 500,
         278, 556, 500, 722, 500, 500, 500, 334, 260, 334, 584]
#: Characters of the standard Symbol font (its code, its width) used for what WinAnsi lacks.
_SYMBOL = {"Δ": (0x44, 612), "Γ": (0x47, 603), "Σ": (0x53, 592), "Ω": (0x57, 768), "α": (0x61, 631), "β": (0x62, 549),
           "γ": (0x67, 411), "δ": (0x64, 494), "ε": (0x65, 439), "θ": (0x71, 521), "λ": (0x6C, 549), "π": (0x70, 549),
           "σ": (0x73, 603), "τ": (0x74, 439), "φ": (0x66, 521), "ω": (0x77, 686), "−": (0x2D, 549), "≤": (0xA3, 549),
           "≥": (0xB3, 549), "≠": (0xB9, 549), "±": (0xB1, 549), "→": (0xAE, 987), "∞": (0xA5, 713), "≈": (0xBB, 549)}
#: What has no glyph in either font (superscripts of Unicode's phonetic block).
_PLAIN = str.maketrans({"ᵀ": "T", "⁻": "-", "ᴿ": "R"})
#: Bold text is measured this much wider than Helvetica (Helvetica-Bold's letters are wider).
_BOLD = 1.08
PT_PER_PX = 0.75


def _winansi(ch: str) -> Optional[int]:
    """``ch``'s code in WinAnsi (cp1252), or None."""
    try:
        b = ch.encode("cp1252")
    except UnicodeEncodeError:
        return None
    return b[0] if len(b) == 1 else None


def text_width(text: str, px: float, bold: bool = False) -> float:
    """The width (px) of ``text`` set in Helvetica at ``px``."""
    total = 0
    for ch in text.translate(_PLAIN):
        o = ord(ch)
        if 32 <= o < 127:
            total += _HELV[o - 32]
        elif ch in _SYMBOL:
            total += _SYMBOL[ch][1]
        else:
            total += 556
    return total * px / 1000.0 * (_BOLD if bold else 1.0)


def _hex(c) -> str:
    return "#%02x%02x%02x" % tuple(int(v) for v in c)


@dataclass
class VectorFigure:
    """A composed vector figure: its layers (back to front) in a ``width`` × ``height`` px page."""

    width: int
    height: int
    background: tuple[int, int, int]
    layers: list[Layer]
    title: str = ""
    caption_lines: list[Line] = field(default_factory=list)

    def texts(self) -> list[str]:
        return [m.text for layer in self.layers for m in layer.marks if m.kind == "text"]

    # ------------------------------------------------------------------ SVG
    def svg(self) -> bytes:
        """The figure as a standalone SVG document (UTF-8)."""
        w, h = self.width, self.height
        out = ['<?xml version="1.0" encoding="UTF-8" standalone="no"?>',
               f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{w}" height="{h}" '
               f'viewBox="0 0 {w} {h}" font-family="Helvetica, Arial, \'Liberation Sans\', sans-serif">',
               f"<title>{escape(self.title)}</title>",
               f'<rect x="0" y="0" width="{w}" height="{h}" fill="{_hex(self.background)}"/>']
        for layer in self.layers:
            opacity = f' opacity="{layer.opacity:.3g}"' if layer.opacity < 1 else ""
            out.append(f"<g id={quoteattr(layer.name)}{opacity}>")
            out += [_svg_mark(m) for m in layer.marks]
            out.append("</g>")
        out.append("</svg>")
        return ("\n".join(out) + "\n").encode("utf-8")

    # ------------------------------------------------------------------ PDF
    def pdf(self) -> bytes:
        """The figure as a one-page PDF 1.4."""
        return _Pdf(self).bytes()


def _f(x: float) -> str:
    return f"{float(x):.2f}".rstrip("0").rstrip(".") if abs(float(x)) < 1e7 else "0"


def _svg_style(m: Mark) -> str:
    parts = [f'fill="{_hex(m.fill)}"' if m.fill is not None else 'fill="none"']
    if m.fill is not None and m.fill_alpha < 1:
        parts.append(f'fill-opacity="{m.fill_alpha:.3g}"')
    if m.stroke is not None and m.width > 0:
        parts.append(f'stroke="{_hex(m.stroke)}" stroke-width="{_f(m.width)}" stroke-linejoin="round" '
                     f'stroke-linecap="{m.cap}"')
        if m.stroke_alpha < 1:
            parts.append(f'stroke-opacity="{m.stroke_alpha:.3g}"')
        if m.dash:
            parts.append(f'stroke-dasharray="{_f(m.dash[0])} {_f(m.dash[1])}"')
    return " ".join(parts)


def _svg_mark(m: Mark) -> str:
    cls = f' class={quoteattr(m.role)}' if m.role else ""
    if m.kind == "circle":
        return f'<circle{cls} cx="{_f(m.pts[0])}" cy="{_f(m.pts[1])}" r="{_f(m.r)}" {_svg_style(m)}/>'
    if m.kind == "rect":
        (x0, y0), (x1, y1) = m.pts
        return (f'<rect{cls} x="{_f(x0)}" y="{_f(y0)}" width="{_f(x1 - x0)}" height="{_f(y1 - y0)}" rx="{_f(m.r)}" '
                f'{_svg_style(m)}/>')
    if m.kind == "text":
        weight = ' font-weight="bold"' if m.bold else ""
        anchor = ' text-anchor="middle"' if m.anchor == "middle" else ""
        return (f'<text{cls} x="{_f(m.pts[0])}" y="{_f(m.pts[1])}" font-size="{_f(m.size)}"{weight}{anchor} '
                f'fill="{_hex(m.fill or (0, 0, 0))}" xml:space="preserve">{escape(m.text)}</text>')
    d = "M" + " L".join(f"{_f(x)} {_f(y)}" for x, y in m.pts) + (" Z" if m.closed else "")
    return f'<path{cls} d="{d}" {_svg_style(m)}/>'


class _Pdf:
    """The PDF writer of one figure."""

    def __init__(self, fig: VectorFigure) -> None:
        self.fig = fig
        self.alphas: dict[tuple[float, float], str] = {}

    def _gs(self, fill: float, stroke: float) -> str:
        key = (round(fill, 3), round(stroke, 3))
        if key not in self.alphas:
            self.alphas[key] = f"GS{len(self.alphas) + 1}"
        return self.alphas[key]

    def _y(self, y: float) -> float:
        return self.fig.height - y

    def _path(self, pts: np.ndarray, closed: bool) -> str:
        ops = [f"{_f(pts[0][0])} {_f(self._y(pts[0][1]))} m"]
        ops += [f"{_f(x)} {_f(self._y(y))} l" for x, y in pts[1:]]
        return " ".join(ops) + (" h" if closed else "")

    def _circle(self, c, r: float) -> str:
        k = 0.5523 * r
        x, y = float(c[0]), self._y(float(c[1]))
        pts = [(x + r, y), (x + r, y + k, x + k, y + r, x, y + r), (x - k, y + r, x - r, y + k, x - r, y),
               (x - r, y - k, x - k, y - r, x, y - r), (x + k, y - r, x + r, y - k, x + r, y)]
        return (f"{_f(pts[0][0])} {_f(pts[0][1])} m " + " ".join(" ".join(_f(v) for v in p) + " c" for p in pts[1:])
                + " h")

    def _text(self, m: Mark) -> str:
        text = m.text.translate(_PLAIN)
        x = float(m.pts[0]) - (0.5 * text_width(text, m.size, m.bold) if m.anchor == "middle" else 0.0)
        regular, symbol = ("F2", "F3") if m.bold else ("F1", "F3")
        runs: list[tuple[str, bytes]] = []
        for ch in text:
            code = _winansi(ch)
            font, byte = (regular, code) if code is not None else (symbol, _SYMBOL[ch][0]) if ch in _SYMBOL \
                else (regular, ord("?"))
            if runs and runs[-1][0] == font:
                runs[-1] = (font, runs[-1][1] + bytes([byte]))
            else:
                runs.append((font, bytes([byte])))
        size = _f(m.size)
        body = " ".join(f"/{font} {size} Tf ({_pdf_string(b)}) Tj" for font, b in runs)
        r, g, b = (v / 255 for v in (m.fill or (0, 0, 0)))
        return f"BT {r:.3f} {g:.3f} {b:.3f} rg {_f(x)} {_f(self._y(float(m.pts[1])))} Td {body} ET"

    def _mark(self, m: Mark) -> str:
        if m.kind == "text":
            return self._text(m)
        ops = ["q"]
        fill, stroke = m.fill is not None, m.stroke is not None and m.width > 0
        if (fill and m.fill_alpha < 1) or (stroke and m.stroke_alpha < 1):
            ops.append(f"/{self._gs(m.fill_alpha if fill else 1.0, m.stroke_alpha if stroke else 1.0)} gs")
        if fill:
            ops.append("%.3f %.3f %.3f rg" % tuple(v / 255 for v in m.fill))
        if stroke:
            ops.append("%.3f %.3f %.3f RG %s w 1 j %d J" % (*(v / 255 for v in m.stroke), _f(m.width),
                                                           1 if m.cap == "round" else 0))
            if m.dash:
                ops.append(f"[{_f(m.dash[0])} {_f(m.dash[1])}] 0 d")
        if m.kind == "circle":
            ops.append(self._circle(m.pts, m.r))
        elif m.kind == "rect":
            (x0, y0), (x1, y1) = m.pts
            ops.append(f"{_f(x0)} {_f(self._y(y1))} {_f(x1 - x0)} {_f(y1 - y0)} re")
        else:
            ops.append(self._path(m.pts, m.closed and fill))
        ops.append("B" if fill and stroke else "f" if fill else "S")
        ops.append("Q")
        return " ".join(ops)

    def bytes(self) -> bytes:
        fig = self.fig
        w, h = fig.width, fig.height
        page_ops = [f"{PT_PER_PX} 0 0 {PT_PER_PX} 0 0 cm", "%.3f %.3f %.3f rg 0 0 %d %d re f" % (
            *(v / 255 for v in fig.background), w, h)]
        forms: list[bytes] = []
        for layer in fig.layers:
            if not layer.marks:
                continue
            body = "\n".join(self._mark(m) for m in layer.marks)
            if layer.opacity < 1:  # a transparency group, painted at the layer's opacity
                forms.append(body.encode("latin-1"))
                page_ops.append(f"q /{self._gs(layer.opacity, layer.opacity)} gs /Fm{len(forms)} Do Q")
            else:
                page_ops.append(body)
        content = "\n".join(page_ops).encode("latin-1")
        objs: list[bytes] = []  # object k + 1
        fonts = {"F1": "Helvetica", "F2": "Helvetica-Bold"}
        n_fixed = 6  # catalog, pages, page, content, fonts F1-F3 start at 5
        font_ids = {"F1": 5, "F2": 6, "F3": 7}
        first_gs = 8
        first_form = first_gs + len(self.alphas)
        res = ("<< /Font << " + " ".join(f"/{k} {v} 0 R" for k, v in font_ids.items()) + " >> /ExtGState << "
               + " ".join(f"/{name} {first_gs + i} 0 R" for i, name in enumerate(self.alphas.values())) + " >> /XObject << "
               + " ".join(f"/Fm{i + 1} {first_form + i} 0 R" for i in range(len(forms))) + " >> >>")
        del n_fixed
        wpt, hpt = _f(w * PT_PER_PX), _f(h * PT_PER_PX)
        objs.append(b"<< /Type /Catalog /Pages 2 0 R >>")
        objs.append(b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>")
        objs.append(f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {wpt} {hpt}] /Contents 4 0 R /Resources {res} "
                    f"/Group << /Type /Group /S /Transparency /CS /DeviceRGB >> >>".encode())
        objs.append(_stream(content))
        for key in ("F1", "F2"):
            objs.append(f"<< /Type /Font /Subtype /Type1 /BaseFont /{fonts[key]} /Encoding /WinAnsiEncoding >>".encode())
        objs.append(b"<< /Type /Font /Subtype /Type1 /BaseFont /Symbol >>")
        for (fa, sa) in self.alphas:
            objs.append(f"<< /Type /ExtGState /ca {fa:.3f} /CA {sa:.3f} >>".encode())
        for body in forms:
            objs.append(_stream(body, f"/Type /XObject /Subtype /Form /BBox [0 0 {w} {h}] /Resources {res} "
                                      f"/Group << /Type /Group /S /Transparency /CS /DeviceRGB >>"))
        out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
        offsets = []
        for i, body in enumerate(objs):
            offsets.append(len(out))
            out += f"{i + 1} 0 obj\n".encode() + body + b"\nendobj\n"
        xref = len(out)
        out += f"xref\n0 {len(objs) + 1}\n0000000000 65535 f \n".encode()
        out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
        title = _pdf_string(fig.title.translate(_PLAIN).encode("cp1252", "replace"))
        out += (f"trailer\n<< /Size {len(objs) + 1} /Root 1 0 R /Info << /Title ({title}) /Producer (Grasp Explorer) >> >>\n"
                f"startxref\n{xref}\n%%EOF\n").encode("latin-1")
        return bytes(out)


def _stream(data: bytes, extra: str = "") -> bytes:
    packed = zlib.compress(data, 6)
    return (f"<< {extra} /Length {len(packed)} /Filter /FlateDecode >>\nstream\n".encode() + packed
            + b"\nendstream")


def _pdf_string(b: bytes) -> str:
    """``b`` as the inside of a PDF literal string: ``\\``, ``(`` and ``)`` escaped, other bytes octal
    beyond ASCII."""
    out = []
    for byte in b:
        ch = chr(byte)
        if ch in "\\()":
            out.append("\\" + ch)
        elif 32 <= byte < 127:
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return "".join(out)


def _caption_marks(cap: Caption, lay, width: int, height: int, background: str, text: str
                   ) -> tuple[list[Mark], list[Line]]:
    """The caption panel: its background, its lines (real text) and the legend's swatches."""
    bg, fg, dim = BACKGROUNDS[background]
    px0, py0, px1, py1 = lay.panel
    panel_bg = tuple(int(0.94 * c + 0.06 * (255 - c)) for c in bg)
    marks = [Mark("rect", np.array([[px0, py0], [px1, py1]], float), fill=panel_bg, role="caption-panel")]
    placed, _ = fit_caption(lambda t, px, bold: text_width(t, px, bold), cap, lay.panel, width, height, text)
    for ln in placed:
        marks.append(Mark("text", np.array([ln.x, ln.y + 0.8 * ln.px], float), fill=dim if ln.kind == "sub" else fg,
                          text=ln.text, size=ln.px, bold=ln.bold, role=f"caption-{ln.kind}"))
        if ln.kind == "legend" and ln.colour is not None:
            s, top, x = 0.95 * ln.nominal, ln.y + 0.12 * ln.nominal, ln.x - 1.5 * ln.nominal
            marks.append(Mark("rect", np.array([[x, top], [x + s, top + s]]), fill=tuple(ln.colour), role="legend-swatch"))
    return marks, placed


def vector_figure(pic: Picture, cap: Caption, width: int, height: int, camera: tuple, background: str = "white",
                  text: str = "slide") -> VectorFigure:
    """The figure of ``pic`` seen by ``camera`` = (position, look-at, up, fov) in the scene box of a ``width``
    × ``height`` figure, with the caption's legend reduced to what the picture draws, its text sized for
    ``text`` (:data:`~grasp_explorer.frontend.figure.TEXT_SIZES`)."""
    width, height = check_size(width, height)
    body = body_size(width, height, text)
    if background not in BACKGROUNDS:
        raise ValueError(f"Background: choose one of {', '.join(BACKGROUNDS)}, not {background!r}")
    lay = layout(width, height)
    sx0, sy0, sx1, sy1 = lay.scene
    position, look_at, up, fov = camera
    view = View(position, look_at, up, fov, (sx1 - sx0, sy1 - sy0), (sx0, sy0))
    layers = scene_marks(pic, view)
    sizes = label_sizes(sy1 - sy0, body, text)
    layers.append(Layer("labels", label_marks(pic, view, lambda t, px: text_width(t, px), sizes)))
    caption, lines = _caption_marks(cap.drawn_only(pic.drawn()), lay, width, height, background, text)
    layers.append(Layer("caption", caption))
    return VectorFigure(width, height, BACKGROUNDS[background][0], layers, title=cap.title, caption_lines=lines)

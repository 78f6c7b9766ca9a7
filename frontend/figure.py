"""A figure to take away: its layout, caption and camera, and the PNG composed (Pillow + numpy only).

:func:`layout` lays a figure of ``width`` × ``height`` pixels out as a caption panel and the scene: the
panel (on the left of a landscape figure, at the bottom of a portrait one) gives the model's name and
preset, the state (y, z and the wrench, with their units), what is shown and the legend (one swatch per
arrow family and cone state that the picture draws: :meth:`Caption.drawn_only`).  :func:`typeset` and
:func:`fit_caption` set its lines with any text measure (Pillow's fonts here, Helvetica's metrics in
:mod:`grasp_explorer.frontend.figure_vector`), breaking them only where :func:`pieces` allows (never
inside a parenthesised vector, nor between a number and its unit).  Text is sized for a slide (a 34 px
body, 56 px title on 1920×1080, scaled with the figure) or for a paper (:data:`TEXT_SIZES`) and shrinks
only when the panel cannot hold it.  :func:`frame_camera` keeps a camera's direction and frames what
is drawn; :func:`project` is its pinhole.

:func:`compose` makes the PNG: the browser's render of the framed camera (RGBA with a transparent
background, see :func:`scene_box`) over the chosen background (:data:`BACKGROUNDS`), the scene's labels
drawn again over viser's (the same centres, from :func:`project`), up to a third larger, and the panel.

Nothing here knows about viser or the session: the explorer's Share tab
(:mod:`grasp_explorer.frontend.panels.share`) renders and fills a :class:`Caption`.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable, Collection, Optional, Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

#: Sizes a figure may have (pixels per side); the default is a 1920×1080 slide.
MIN_SIDE, MAX_SIDE = 320, 4096
DEFAULT_SIZE = (1920, 1080)
#: Background and text colours.
BACKGROUNDS = {"white": ((255, 255, 255), (25, 25, 25), (95, 95, 95)),
               "dark": ((22, 24, 28), (238, 238, 238), (170, 170, 170))}
#: Text sizes (px) of a 1920×1080 figure.
BODY_PX, TITLE_PX = 34, 56
#: The smallest body text (px); below it the panel drops sections rather than shrink further.
MIN_BODY_PX = 10
#: The scene's labels on a figure: their text size (px) per 1080 px of scene height, at most LABEL_PX and
#: at least viser's own (VISER_LABEL_PX, what the browser shows); they cover viser's, at the same places.
LABEL_PX = 32
VISER_LABEL_PX = 24
#: The caption panel's share of a landscape figure's width (of a portrait figure's height).
PANEL_SHARE = 0.3
#: Text sizes a figure can be made for: ``slide`` (read from the back of a room: a 34 px body on a 1920×1080
#: figure, scaled with it) or ``paper`` (a body of PAPER_BODY_PT when the figure is printed PAPER_WIDTH_PT
#: wide, a journal's column: 7 pt at 3.5 in, whatever its pixel size; the caption without its "Shown"
#: lines, which the legend says).
TEXT_SIZES = ("slide", "paper")
PAPER_BODY_PT, PAPER_WIDTH_PT = 7.0, 252.0
#: A paper's title, in body sizes (a slide's is TITLE_PX / BODY_PX).
PAPER_TITLE = 1.3


def body_size(width: int, height: int, text: str = "slide") -> int:
    """The caption's body size (px) a ``width`` × ``height`` figure starts from (see :data:`TEXT_SIZES`)."""
    if text not in TEXT_SIZES:
        raise ValueError(f"Text size: choose one of {', '.join(TEXT_SIZES)}, not {text!r}")
    if text == "paper":
        return max(MIN_BODY_PX, int(round(width * PAPER_BODY_PT / PAPER_WIDTH_PT)))
    return max(MIN_BODY_PX, int(round(BODY_PX * min(width / 1920, height / 1080))))


def label_sizes(scene_height: float, body: int, text: str = "slide") -> list[float]:
    """The sizes (px) a figure tries for the scene's labels, largest first: for a slide, LABEL_PX down to
    viser's own per 1080 px of scene height; for a paper, 0.9 of the body size down to two thirds of it."""
    if text == "paper":
        return [body * k for k in (0.9, 0.82, 0.74, 0.68)]
    unit = scene_height / 1080
    return [px * unit for px in range(LABEL_PX, VISER_LABEL_PX - 1, -2)]

_FONT_DIRS = ("/usr/share/fonts/truetype/dejavu", "/usr/share/fonts/dejavu", "/usr/share/fonts/TTF",
              "/usr/local/share/fonts", "/Library/Fonts", "C:/Windows/Fonts")


@dataclass(frozen=True)
class Caption:
    """What a figure says about its state: title, subtitle, lines of values and of what is shown, and
    the legend (RGB colour, text) in drawing order."""

    title: str
    subtitle: str
    values: tuple[str, ...]
    shown: tuple[str, ...]
    legend: tuple[tuple[tuple[int, int, int], str], ...]
    #: What each legend entry stands for (t, t_p, E1, P2, torque, A, inside, outside), in the legend's order,
    #: or () for a legend that is not keyed (kept whole by :meth:`drawn_only`).
    legend_keys: tuple[str, ...] = ()

    def drawn_only(self, drawn: Collection[str]) -> "Caption":
        """The caption with only the legend entries whose key is in ``drawn`` (what the picture draws)."""
        if len(self.legend_keys) != len(self.legend):
            return self
        keep = [(entry, key) for entry, key in zip(self.legend, self.legend_keys) if key in drawn]
        return replace(self, legend=tuple(e for e, _ in keep), legend_keys=tuple(k for _, k in keep))


@dataclass(frozen=True)
class Layout:
    """Where a figure's parts go (pixel boxes ``(x0, y0, x1, y1)``, ends exclusive)."""

    width: int
    height: int
    scene: tuple[int, int, int, int]
    panel: tuple[int, int, int, int]


@dataclass
class Figure:
    """A composed figure: the image, and where its text and swatches were drawn (for checks)."""

    image: Image.Image
    layout: Layout
    text_boxes: list[tuple[str, tuple[int, int, int, int]]]
    swatches: list[tuple[tuple[int, int, int], tuple[int, int, int, int]]]
    body_px: int
    labels: list[tuple[str, tuple[int, int, int, int]]] = field(default_factory=list)

    def png(self) -> bytes:
        buf = io.BytesIO()
        self.image.save(buf, format="PNG", optimize=False, compress_level=6)
        return buf.getvalue()


def check_size(width: object, height: object) -> tuple[int, int]:
    """``(width, height)`` as integers in [MIN_SIDE, MAX_SIDE] (ValueError naming the field otherwise)."""
    out = []
    for name, v in (("Width", width), ("Height", height)):
        try:
            x = float(v)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(f"{name}: not a number ({v!r})") from None
        if not (x == x and MIN_SIDE <= x <= MAX_SIDE) or x != int(x):
            raise ValueError(f"{name}: must be a whole number of pixels between {MIN_SIDE} and {MAX_SIDE}, got {v!r}")
        out.append(int(x))
    return out[0], out[1]


def layout(width: int, height: int) -> Layout:
    """The caption panel beside the scene (landscape: on the left) or under it (portrait)."""
    if width >= height:
        pw = int(round(PANEL_SHARE * width))
        return Layout(width, height, scene=(pw, 0, width, height), panel=(0, 0, pw, height))
    ph = int(round(PANEL_SHARE * height))
    return Layout(width, height, scene=(0, 0, width, height - ph), panel=(0, height - ph, width, height))


def scene_box(width: int, height: int) -> tuple[int, int]:
    """The size (width, height) of the scene's render in a ``width`` × ``height`` figure."""
    x0, y0, x1, y1 = layout(width, height).scene
    return x1 - x0, y1 - y0


@lru_cache(maxsize=2)
def _font_path(bold: bool) -> Optional[Path]:
    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    return next((Path(d) / name for d in _FONT_DIRS if (Path(d) / name).exists()), None)


@lru_cache(maxsize=64)
def font(px: int, bold: bool = False) -> ImageFont.ImageFont:
    """A sans-serif font of ``px`` pixels that has Greek letters and maths signs (DejaVu Sans when the
    system has it, else Pillow's own scalable font, which has not: see :func:`printable`)."""
    path = _font_path(bold)
    if path is not None:
        return ImageFont.truetype(str(path), px)
    return ImageFont.load_default(size=px)


#: What a text becomes in Pillow's own font (Latin only: Δ, −, § … would be boxes).
_ASCII = str.maketrans({"Δ": "d", "−": "-", "·": "*", "§": "S", "×": "x", "τ": "tau", "μ": "mu", "Γ": "Gamma",
                        "…": "...", "ᵀ": "^T", "⁻": "^-", "¹": "1", "²": "2"})


def printable(text: str) -> str:
    """``text`` as the figure's font can draw it: as it is with DejaVu Sans, else with its Greek letters
    and maths signs spelt in ASCII (a machine without fonts, such as a slim container)."""
    return text if _font_path(False) is not None else text.translate(_ASCII)


#: A word that is a number ("3", "−0.5", "(−3", "1e-06,"), and one that reads as a unit ("N", "mm", "N·mm", "rad,").
_NUMBER = re.compile(r"^[(\[]?[−+-]?(\d+\.?\d*|\.\d+)(e[−+-]?\d+)?[,;)\]]*$")
_UNIT = re.compile(r"^[^\W\d_]{1,3}([·/][^\W\d_]{1,3})?[,;.)\]]*$")


def pieces(text: str) -> list[str]:
    """``text`` cut at the spaces a line may break at: never inside parentheses or brackets (a vector
    "(−3 N, 2 N, −3 N)" stays whole), nor between a number (or a closing parenthesis) and the unit after it
    ("1 N", "(0, 1, 0) N"), nor before a last word of one or two letters; the pieces keep their inner
    spaces."""
    out: list[str] = []
    depth = 0
    for word in text.split(" "):
        glue = bool(out) and (depth > 0 or (_UNIT.match(word) is not None
                                             and (_NUMBER.match(out[-1].rsplit(" ", 1)[-1]) is not None
                                                  or out[-1].endswith((")", "]")))))
        if glue:
            out[-1] += " " + word
        else:
            out.append(word)
        depth = max(0, depth + word.count("(") + word.count("[") - word.count(")") - word.count("]"))
    if len(out) > 1 and len(out[-1]) <= 2:  # no line of one letter at the end ("… + P" / "z")
        out[-2:] = [f"{out[-2]} {out[-1]}"]
    return out


def wrap(measure: Callable[[str], float], text: str, width: float) -> list[str]:
    """``text`` broken into lines no wider than ``width`` (``measure``: a text's width) at the spaces
    :func:`pieces` allows (a piece longer than that stays whole)."""
    lines, line = [], ""
    for w in pieces(text):
        trial = w if not line else f"{line} {w}"
        if measure(trial) <= width or not line:
            line = trial
        else:
            lines.append(line)
            line = w
    if line:
        lines.append(line)
    return lines


def _blocks(cap: Caption, sections: int = 3) -> list[tuple[str, str, Optional[tuple[int, int, int]]]]:
    """The panel's lines in order (the legend first: it is what a figure cannot do without): (kind, text,
    swatch colour) with kind title/sub/head/body/legend; ``sections`` < 3 leaves out the last ones
    (Shown, then State) of a figure too small for them."""
    out: list[tuple[str, str, Optional[tuple[int, int, int]]]] = [("title", cap.title, None), ("sub", cap.subtitle, None),
                                                                   ("head", "Legend", None)]
    out += [("legend", t, c) for c, t in cap.legend]
    if sections >= 2:
        out.append(("head", "State", None))
        out += [("body", v, None) for v in cap.values]
    if sections >= 3:
        out.append(("head", "Shown", None))
        out += [("body", v, None) for v in cap.shown]
    return [(kind, printable(text), colour) for kind, text, colour in out]


#: A measure of text: the width of ``text`` at ``px`` pixels, bold or not.
Measure = Callable[[str, int, bool], float]


@dataclass(frozen=True)
class Line:
    """A line of the caption panel: its kind (title, sub, head, body, legend), text, swatch colour (the
    first line of a legend entry), top-left corner, the size it is drawn at and the size of its kind."""

    kind: str
    text: str
    colour: Optional[tuple[int, int, int]]
    x: int
    y: int
    px: int
    nominal: int

    @property
    def bold(self) -> bool:
        return self.kind in ("title", "head")


def typeset(measure: Measure, cap: Caption, box: tuple[int, int, int, int], body: int,
            sections: int = 3, title: float = TITLE_PX / BODY_PX) -> tuple[list[Line], int]:
    """The caption's lines placed in ``box`` at body size ``body`` (the title ``title`` times it), and the
    bottom of the last."""
    x0, y0, x1, _ = box
    pad = int(round(0.9 * body))
    left, right = x0 + pad, x1 - pad
    y = y0 + pad
    placed = []
    sizes = {"title": int(round(body * title)), "sub": int(round(0.8 * body)), "head": body,
             "body": int(round(0.88 * body)), "legend": int(round(0.88 * body))}
    for kind, text, colour in _blocks(cap, sections):
        px = max(sizes[kind], 8)
        bold = kind in ("title", "head")
        if kind == "head":
            y += int(round(0.55 * body))
        indent = int(round(1.5 * px)) if kind == "legend" else 0
        room = right - left - indent
        for k, line in enumerate(wrap(lambda t: measure(t, px, bold), text, room)):
            lpx = px
            wide = measure(line, px, bold)
            if wide > room:  # one piece wider than the panel (a small figure): that line smaller
                lpx = max(4, int(px * room / wide))
            placed.append(Line(kind, line, colour if k == 0 else None, left + indent, y, lpx, px))
            y += int(round(1.28 * px))
    return placed, y + pad


def fit_caption(measure: Measure, cap: Caption, panel: tuple[int, int, int, int], width: int,
                height: int, text: str = "slide") -> tuple[list[Line], int]:
    """The caption typeset in ``panel`` of a ``width`` × ``height`` figure, and its body size: the body size
    the figure starts from (:func:`body_size`), shrunk until the caption fits; a figure too small for
    all of it at MIN_BODY_PX keeps the title and the legend (then the state)."""
    py1 = panel[3]
    start = body_size(width, height, text)
    for sections in (3, 2, 1) if text == "slide" else (2, 1):
        body = start
        while True:
            placed, bottom = typeset(measure, cap, panel, body, sections, TITLE_PX / BODY_PX if text == "slide"
                                     else PAPER_TITLE)
            if bottom <= py1 or body <= MIN_BODY_PX:
                break
            body -= 1
        if bottom <= py1:
            break
    return [p for p in placed if p.y + p.nominal <= py1], body  # (a legend longer than the panel: what fits)


def _pil_measure(draw: ImageDraw.ImageDraw) -> Measure:
    return lambda text, px, bold: draw.textlength(text, font=font(px, bold=bold))


def compose(render: Optional[np.ndarray], width: int, height: int, cap: Caption,
            background: str = "white", labels: Sequence[tuple[str, float, float]] = (), text: str = "slide") -> Figure:
    """The figure: ``render`` (an (h, w, 4) RGBA or (h, w, 3) RGB array of the scene, or None for
    none) over the background in the scene box (scaled to fit it, keeping its aspect, if its size
    differs), the scene's ``labels`` (text and centre in the render's pixels, see :func:`project`)
    drawn over it, each kept inside the scene box, and the caption panel; its text sized for ``text``
    (:data:`TEXT_SIZES`)."""
    width, height = check_size(width, height)
    body_size(width, height, text)  # (a bad text size is refused before anything is drawn)
    if background not in BACKGROUNDS:
        raise ValueError(f"Background: choose one of {', '.join(BACKGROUNDS)}, not {background!r}")
    bg, fg, dim = BACKGROUNDS[background]
    lay = layout(width, height)
    img = Image.new("RGB", (width, height), bg)
    sx0, sy0, sx1, sy1 = lay.scene
    scale, ox, oy = 1.0, sx0, sy0  # where the render's pixels go
    if render is not None:
        arr = np.asarray(render)
        if arr.ndim != 3 or arr.shape[2] not in (3, 4):
            raise ValueError(f"the render must be an (h, w, 3 or 4) image, not of shape {arr.shape}")
        scene = Image.fromarray(arr.astype(np.uint8), "RGBA" if arr.shape[2] == 4 else "RGB").convert("RGBA")
        bw, bh = sx1 - sx0, sy1 - sy0
        if scene.size != (bw, bh):
            scale = min(bw / scene.width, bh / scene.height)
            scene = scene.resize((max(1, round(scene.width * scale)), max(1, round(scene.height * scale))),
                                 Image.LANCZOS)
        ox, oy = sx0 + (bw - scene.width) // 2, sy0 + (bh - scene.height) // 2
        base = Image.new("RGBA", scene.size, bg + (255,))
        base.alpha_composite(scene)
        img.paste(base.convert("RGB"), (ox, oy))
    draw = ImageDraw.Draw(img)
    sizes = label_sizes(lay.scene[3] - lay.scene[1], body_size(width, height, text), text)
    label_boxes = _draw_labels(draw, labels, scale, ox, oy, lay.scene, sizes)
    px0, py0, px1, py1 = lay.panel
    panel_bg = tuple(int(0.94 * c + 0.06 * (255 - c)) for c in bg)
    draw.rectangle((px0, py0, px1 - 1, py1 - 1), fill=panel_bg)
    placed, body = fit_caption(_pil_measure(draw), cap, lay.panel, width, height, text)
    text_boxes, swatches = [], []
    for ln in placed:
        ink = dim if ln.kind == "sub" else fg
        fnt = font(ln.px, bold=ln.bold)
        draw.text((ln.x, ln.y), ln.text, font=fnt, fill=ink)
        text_boxes.append((ln.text, tuple(int(v) for v in draw.textbbox((ln.x, ln.y), ln.text, font=fnt))))
        if ln.kind == "legend" and ln.colour is not None:
            px = ln.nominal
            s = int(round(0.95 * px))
            top = ln.y + int(round(0.12 * px))
            sw = (ln.x - int(round(1.5 * px)), top, ln.x - int(round(1.5 * px)) + s, top + s)
            draw.rectangle(sw, fill=tuple(ln.colour))
            swatches.append((tuple(ln.colour), sw))
    return Figure(img, lay, text_boxes, swatches, body, label_boxes)



#: The margin a framed figure keeps around what it shows, per side, as a share of the scene box.
FRAME_MARGIN = 0.05


def _basis(position, look_at, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's forward, right and up unit vectors."""
    f = np.asarray(look_at, float) - np.asarray(position, float)
    f = f / max(float(np.linalg.norm(f)), 1e-300)
    right = np.cross(f, np.asarray(up, float))
    right = right / max(float(np.linalg.norm(right)), 1e-300)
    return f, right, np.cross(right, f)


def frame_camera(points, position, look_at, up, box: tuple[int, int], margin: float = FRAME_MARGIN
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """The camera (position, look-at, vertical field of view) looking the way the given one does that
    frames ``points`` (n, 3) in a scene box of ``box`` = (w, h) pixels: moved sideways (in its own image
    plane) until the points' projected bounding box is centred, backed off if a point is behind it or too
    near, and its field of view narrowed or widened until that box fills the scene box but ``margin`` of
    it on each side along the tighter axis."""
    pts = np.asarray(points, float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    pos = np.asarray(position, float).copy()
    f, right, true_up = _basis(position, look_at, up)
    dist = max(float(np.linalg.norm(np.asarray(look_at, float) - pos)), 1e-9)
    if not len(pts):
        return pos, pos + dist * f, float(2.0 * np.arctan(np.tan(0.5 * 0.7)))
    spread = max(float(np.linalg.norm(pts.max(0) - pts.min(0))), 1e-9)
    nearest = float(((pts - pos) @ f).min())
    if nearest < 0.25 * spread:  # a point behind the camera or at its lens: back off
        pos -= f * (0.25 * spread - nearest)
    for _ in range(12):  # centre the projected box (perspective: a few steps)
        rel = pts - pos
        d = rel @ f
        u, v = (rel @ right) / d, (rel @ true_up) / d
        cu, cv = 0.5 * (u.max() + u.min()), 0.5 * (v.max() + v.min())
        if abs(cu) + abs(cv) <= 1e-9 * (np.ptp(u) + np.ptp(v) + 1e-300):
            break
        pos += (cu * right + cv * true_up) * float(np.median(d))
    rel = pts - pos
    d = rel @ f
    u, v = np.abs(rel @ right) / d, np.abs(rel @ true_up) / d
    w, h = box
    tan_half = max(float(v.max()), float(u.max()) * h / w, 1e-6) / (1.0 - 2.0 * margin)
    return pos, pos + dist * f, float(2.0 * np.arctan(tan_half))


def project(points, position, look_at, up, fov: float, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (x right, y down, from the top-left corner) of ``points`` (n, 3) seen by a
    pinhole camera at ``position`` looking at ``look_at`` with ``up``, vertical field of view ``fov``
    (radians), in an image of ``size`` = (w, h); and which points are in front of the camera."""
    pts = np.asarray(points, float).reshape(-1, 3)
    pos = np.asarray(position, float)
    f = np.asarray(look_at, float) - pos
    f = f / max(float(np.linalg.norm(f)), 1e-300)
    right = np.cross(f, np.asarray(up, float))
    right = right / max(float(np.linalg.norm(right)), 1e-300)
    true_up = np.cross(right, f)
    rel = pts - pos
    depth = rel @ f
    ahead = depth > 1e-9
    focal = 0.5 * size[1] / np.tan(0.5 * fov)
    d = np.where(ahead, depth, 1.0)
    xy = np.stack([0.5 * size[0] + focal * (rel @ right) / d, 0.5 * size[1] - focal * (rel @ true_up) / d], axis=1)
    return xy, ahead


def _draw_labels(draw: ImageDraw.ImageDraw, labels: Sequence[tuple[str, float, float]], scale: float,
                 ox: float, oy: float, box: tuple[int, int, int, int],
                 sizes: Sequence[float] = ()) -> list[tuple[str, tuple[int, int, int, int]]]:
    """The scene's labels as viser draws them (black text on a white box), larger, centred where viser
    put them so that each covers viser's own (never moved, which would uncover it), kept inside
    ``box``.  A label that would overlap one drawn before is drawn smaller, down to viser's own size
    (the scene placed those apart)."""
    x0, y0, x1, y1 = box
    sizes = [max(8, int(round(px))) for px in (sizes or label_sizes(y1 - y0, BODY_PX))]
    placed: list[tuple[str, tuple[int, int, int, int]]] = []
    for text, x, y in labels:
        if not text:
            continue
        text = printable(text)
        cx, cy = ox + scale * float(x), oy + scale * float(y)
        if not (np.isfinite(cx) and np.isfinite(cy)) or not (x0 <= cx < x1 and y0 <= cy < y1):
            continue  # off the picture
        for px in sizes:
            fnt = font(px)
            half_w, half_h = 0.5 * draw.textlength(text, font=fnt) + 0.3 * px, 0.72 * px
            bx = min(max(cx, x0 + half_w + 1), x1 - half_w - 1)
            by = min(max(cy, y0 + half_h + 1), y1 - half_h - 1)
            rect = (int(bx - half_w), int(by - half_h), int(bx + half_w), int(by + half_h))
            if not any(_overlaps(rect, r) for _, r in placed):
                break
        draw.rounded_rectangle(rect, radius=max(2, px // 6), fill=(255, 255, 255), outline=(200, 200, 200))
        draw.text((0.5 * (rect[0] + rect[2]), 0.5 * (rect[1] + rect[3])), text, font=fnt, fill=(0, 0, 0), anchor="mm")
        placed.append((text, rect))
    return placed


def _overlaps(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]

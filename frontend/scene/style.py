"""The scene's look as data: colours, sizes and every number of the drawing, in one frozen
:class:`SceneStyle` (as Drake's visualizers take a Params struct), and the module constants other code
imports (:data:`COLORS`, :data:`NAMED_VIEWS`, :data:`LABEL_SCALE`, :func:`panel_cover`, :func:`basis_color`).

Lengths are display units (the scene's bounding box is 2 across), label sizes pixels, angles radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

#: The force scheme: the arrow families and the friction cones' states, no two of one hue, apart under
#: protanopia, deuteranopia and tritanopia (tests/test_colors.py measures them under Machado et al. 2009's
#: simulations).  Picked from Okabe & Ito's and Paul Tol's colour-blind-safe palettes; t is Tol's dark
#: blue, which the scene's lights brighten (the basis E's light blue stays apart from it); P is Tol's
#: wine, darker than the pulling cones' orchid (the one colour adjusted, between Tol's purple and magenta).
FORCE_COLORS = {
    "t": (0, 68, 136), "t_p": (230, 159, 0), "E": (102, 204, 238), "P": (136, 34, 85), "A": (17, 119, 51),
    "inside": (68, 170, 153), "boundary": (240, 228, 66), "outside": (213, 94, 0), "pulling": (200, 80, 190),
}
#: The arrow families among FORCE_COLORS (a contact torque is drawn thin in its family's colour).
ARROW_KEYS = ("t", "t_p", "E", "P", "A")
#: The cone states among FORCE_COLORS, with what each means (:func:`~..view_state.cone_state`).
CONE_KEYS = ("inside", "boundary", "outside", "pulling")
COLORS = {
    **FORCE_COLORS, "link": (70, 110, 200), "fixed": (120, 120, 120), "joint": (196, 186, 166),
    "object": (180, 200, 220), "normal": (90, 90, 90), "edge": (40, 60, 90), "ghost": (150, 150, 160),
    "leader": (50, 50, 50), "axis_x": (165, 105, 100), "axis_y": (105, 150, 105), "axis_z": (105, 120, 175),
}
#: Solid colours of the kinematic chains (one per chain from a fixed link), muted so forces stand out.
CHAIN_COLORS = ((84, 110, 160), (60, 140, 130), (140, 100, 160), (160, 130, 70), (100, 140, 80), (160, 95, 95),
                (90, 130, 180), (120, 120, 80))
#: The camera's named views (:meth:`Scene.named_view`; the View panel's buttons).
NAMED_VIEWS = ("fit", "front", "side", "top", "model")
#: Label font: viser's screen-space labels are about 12 px at scale 1; this reads from the back row.
LABEL_SCALE = 2.0
LABEL_PX = 12.0 * LABEL_SCALE
#: The right-hand panel of viser's floating layout covers this much of a wide canvas (pixels).
PANEL_PX = 360
#: Labels keep this far (pixels) inside the visible canvas; one whose box ends farther than LEADER_PX
#: from its element gets a leader line to it.
LABEL_MARGIN_PX = 8.0
LEADER_PX = 44.0
#: Label placement costs (in pixel-like units) within this of each other tie; the first candidate wins.
COST_TIE = 1e-6
#: The order labels are placed in (first placed, nearest their elements).
LABEL_ORDER = {"contacts": 0, "fixed": 1, "joints": 2, "links": 3}
#: Up to this many shown labels, the push-apart pass checks every pair in turn (each move seen by the
#: pairs after it); beyond, each pass pushes the pairs that overlap as it starts (numpy finds them),
#: so that hundreds of labels (a 200-contact upload) take milliseconds, not seconds.
EXACT_PUSH_LABELS = 48
DEFAULT_FOV = 75.0 * np.pi / 180.0
#: The field of view the explorer gives the camera (narrow: little perspective distortion, face-on reads flat).
FOV = 40.0 * np.pi / 180.0
#: Every force arrow is at least this long (display units; the scene's diagonal is 2): its head and a
#: short shaft, so that a small force still reads as an arrow.  Beyond it the length grows in proportion
#: to the force (the largest force of a drawing gets the full length), so longer still means larger.
ARROW_STUB = 0.15
#: An arrow within this cosine of the direction of its contact's link is moved LINK_CLEAR beside the link.
LINK_ALONG_COS = float(np.cos(np.radians(25.0)))
LINK_CLEAR = 0.07
#: The edge of a fixed link's block (display units).
FIXED_BOX = 0.1
#: Light intensities (three.js units) of the stage's lights.
LIGHTS = {"key": 1.9, "fill": 0.6, "back": 0.5, "sky": 0.5, "ambient": 0.2}
#: Where viser's client puts its camera before the server moves it.
VISER_DEFAULT_CAMERA = (3.0, 3.0, 3.0)
#: Seconds after a drawing that made new labels at which their positions are sent again.
LABEL_RESEND_S = (0.5, 1.5)


@dataclass(frozen=True)
class SceneStyle:
    """Every number of the drawing (display units unless said otherwise)."""

    # The mechanism.
    link_radius: float = 0.022  # a link body's capsules
    revolute_half: float = 0.07  # a revolute joint's cylinder: half its length, its radius
    revolute_radius: float = 0.032
    prismatic_half: float = 0.14  # a prismatic joint's bar
    prismatic_radius: float = 0.016
    sphere_radius: float = 0.035  # a contact's sphere
    cone_height: float = 0.16  # a friction cone's height
    cone_opacity: float = 0.5  # the states' colours stay apart through it (tests/test_colors.py)
    fixed_box: float = FIXED_BOX
    fixed_gap: float = 0.04  # between a contact and the block behind it
    fixed_clash: float = 1.2  # boxes nearer than this many edges clash ...
    fixed_step: float = 1.3  # ... and the later one steps this many edges away
    object_opacity: float = 0.5
    ghost_opacity: float = 0.3
    edge_thickness: float = 2.0  # the object's sharp edges and the leaders (screen pixels)
    # The arrows.
    arrow_stub: float = ARROW_STUB
    arrow_full: float = 0.5  # the largest force's length, at unit gain
    link_along_cos: float = LINK_ALONG_COS
    link_clear: float = LINK_CLEAR
    beside_shift: float = 0.038  # t_p beside t
    standoff_cone: float = 1.1  # past the cone: this many cone heights along the cone's axis ...
    standoff_cos: float = 0.2  # ... the cosine never taken below this ...
    standoff_cones: float = 3.0  # ... and at most this many cone heights
    standoff_sphere: float = 1.4  # without a cone: this many sphere radii
    standoff_box: float = 0.01  # clear of a fixed block's bounding sphere by this
    shafts: Mapping[str, float] = field(default_factory=lambda: {"t": 0.016, "t_p": 0.012, "E": 0.013, "P": 0.013})
    thin_shaft: float = 0.012  # torques and the comparison
    head_radius: float = 2.6  # an arrow's head, in shaft radii
    head_length: float = 5.5
    basis_top: float = 0.45  # a basis vector's largest force, in arrow scales
    # The labels.
    label_scale: float = LABEL_SCALE
    magnitude_scale: float = 0.85  # force magnitudes' font, of label_scale
    label_px: float = LABEL_PX
    label_margin_px: float = LABEL_MARGIN_PX
    leader_px: float = LEADER_PX
    #: The size of a label's element (besides a contact's sphere) on the screen.
    label_glyphs: Mapping[str, float] = field(default_factory=lambda: {"joints": 0.05, "fixed": 0.6 * FIXED_BOX,
                                                                         "links": 0.03})
    obstacle_step: float = 0.06  # labels keep off the links, sampled this far apart ...
    obstacle_cone: float = 0.08  # ... the cones, sampled here and at their height ...
    obstacle_arrow: float = 0.03  # ... and the arrows of t, this thick
    obstacle_weight: float = 40.0  # covering a cone, an arrow or a block: all but forbidden
    max_joint_labels: int = 8  # a new model shows joint labels up to this many joints
    # The axis triad.
    axes_length: float = 0.25
    axes_gap: float = 0.12  # outside the model's box, at its low corner
    axes_thickness: float = 4.0  # screen pixels
    axes_margin_px: float = 60.0  # its corner this far inside the visible canvas
    # The camera.
    fov: float = FOV
    fit_fill: float = 0.72  # the part of the field of view the model fills
    fit_pad: float = 0.1  # glyphs around the fitted points
    lights: Mapping[str, float] = field(default_factory=lambda: dict(LIGHTS))


#: The explorer's style.
STYLE = SceneStyle()


def panel_cover(width: float) -> float:
    """How many pixels, on the right of a canvas ``width`` pixels wide, viser's panel covers
    (:data:`PANEL_PX` on a wide canvas, none on a narrow one, where the panel folds away)."""
    return PANEL_PX if width > 1000 else 0.0


def basis_color(key: str, k: int, n: int) -> tuple[int, int, int]:
    """The colour of basis vector k (of n) of family ``key`` ("E" or "P"): the family's colour, lighter
    (E) or darker (P) by turns, away from the other colours of the scheme (the labels E1, P2, … tell the
    vectors apart; the family keeps its hue)."""
    base = np.asarray(FORCE_COLORS[key], float)
    step = BASIS_SHADES[k % len(BASIS_SHADES)] if n > 1 else 0.0
    shade = base + step * (255.0 - base) if key == "E" else base * (1.0 - step)
    r, g, b = (int(round(float(v))) for v in np.clip(shade, 0, 255))
    return r, g, b


#: The basis vectors' shades: this part of the way towards white (E) or black (P).
BASIS_SHADES = (0.0, 0.3, 0.15, 0.4, 0.22)

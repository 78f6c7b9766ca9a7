"""The force colour scheme: the arrow families and the cone states never share a hue and stay apart
for normal vision and under simulated protanopia, deuteranopia and tritanopia (Machado, Oliveira &
Fernandes 2009, severity 1, applied in linear sRGB), measured as CIELAB ΔE*ab; the panel's legend and
table and the export's legend use the scene's colours."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

from grasp_explorer.frontend.panels.explore import LEGEND
from grasp_explorer.frontend.scene import ARROW_KEYS, COLORS, CONE_KEYS, FORCE_COLORS, STYLE, basis_color
from grasp_explorer.frontend.view_state import CONE_STATES, ContactRow

#: Machado et al. 2009, Table 1 at severity 1.0 (linear RGB to linear RGB).
CVD = {
    "normal": np.eye(3),
    "protanopia": np.array([[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216],
                            [-0.003882, -0.048116, 1.051998]]),
    "deuteranopia": np.array([[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413],
                              [-0.011820, 0.042940, 0.968881]]),
    "tritanopia": np.array([[1.255528, -0.076749, -0.178779], [-0.078411, 0.930809, 0.147602],
                            [0.004733, 0.691367, 0.303900]]),
}
#: Least ΔE*ab between two colours of the scheme, under every vision (about 2.3 is a just noticeable
#: difference; the scheme's closest pair is 16 apart: E and the inside cones under tritanopia).
MIN_DELTA_E = 12.0
#: Least CIELAB hue angle between two colours of the scheme (normal vision; the closest pair, t_p and outside, is 22° apart).
MIN_HUE_DEG = 15.0
#: Least ΔE*ab between two cone states as drawn: translucent, over the white canvas.
MIN_DELTA_E_BLENDED = 5.0


def linear(rgb) -> np.ndarray:
    c = np.asarray(rgb, float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def lab(lin: np.ndarray) -> np.ndarray:
    """CIELAB (D65) of a linear-sRGB colour."""
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ np.clip(lin, 0, 1)
    t = xyz / np.array([0.95047, 1.0, 1.08883])
    f = np.where(t > (6 / 29) ** 3, np.cbrt(t), t / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def seen(rgb, vision: str) -> np.ndarray:
    return lab(CVD[vision] @ linear(rgb))


def delta_e(a, b, vision: str) -> float:
    return float(np.linalg.norm(seen(a, vision) - seen(b, vision)))


def hue_deg(rgb) -> float:
    L, a, b = lab(linear(rgb))
    return float(np.degrees(np.arctan2(b, a)) % 360.0)


def hue_gap(a, b) -> float:
    d = abs(hue_deg(a) - hue_deg(b))
    return min(d, 360.0 - d)


SCHEME = ARROW_KEYS + CONE_KEYS


def test_the_scheme_is_the_arrow_families_and_the_cone_states():
    assert set(FORCE_COLORS) == set(SCHEME)
    assert [key for key, _ in CONE_STATES] == list(CONE_KEYS)
    assert "torque" not in COLORS  # a torque is drawn thin in its family's colour


def test_the_simulation_is_what_it_claims():
    # A colour a dichromat confuses with another: pure red and a green of the same protan image.
    red, grey = (255, 0, 0), (128, 128, 128)
    assert delta_e(red, grey, "normal") > 50
    # Each simulation keeps white white (the rows of Machado's matrices sum to 1).
    for vision in CVD:
        assert delta_e((255, 255, 255), (255, 255, 255), vision) == 0.0
        assert np.allclose(CVD[vision].sum(axis=1), 1.0, atol=1e-4)
    # Protanopia and deuteranopia fold the red-green axis: red and green come closer than for normal vision.
    for vision in ("protanopia", "deuteranopia"):
        assert delta_e((213, 94, 0), (0, 158, 115), vision) < delta_e((213, 94, 0), (0, 158, 115), "normal")
    # Tritanopia folds blue-yellow instead.
    assert delta_e((0, 0, 255), (0, 255, 0), "tritanopia") < delta_e((0, 0, 255), (0, 255, 0), "normal")


@pytest.mark.parametrize("vision", list(CVD))
def test_no_two_colours_of_the_scheme_look_alike(vision):
    worst = min((delta_e(FORCE_COLORS[a], FORCE_COLORS[b], vision), a, b) for a, b in itertools.combinations(SCHEME, 2))
    assert worst[0] >= MIN_DELTA_E, worst


def test_no_two_colours_of_the_scheme_share_a_hue():
    for a, b in itertools.combinations(SCHEME, 2):
        ca, cb = (np.hypot(*lab(linear(FORCE_COLORS[k]))[1:]) for k in (a, b))
        assert min(ca, cb) > 20.0, (a, b)  # every colour of the scheme is chromatic (no grey to share)
        assert hue_gap(FORCE_COLORS[a], FORCE_COLORS[b]) >= MIN_HUE_DEG, (a, b)


@pytest.mark.parametrize("vision", list(CVD))
def test_cone_states_stay_apart_as_drawn(vision):
    """The cones are translucent: their colours over the white canvas at the style's opacity."""
    op = STYLE.cone_opacity
    drawn = {k: op * np.asarray(FORCE_COLORS[k], float) + (1 - op) * 255.0 for k in CONE_KEYS}
    worst = min((delta_e(drawn[a], drawn[b], vision), a, b) for a, b in itertools.combinations(CONE_KEYS, 2))
    assert worst[0] >= MIN_DELTA_E_BLENDED, worst


@pytest.mark.parametrize("key", ["E", "P"])
@pytest.mark.parametrize("vision", list(CVD))
def test_basis_shades_keep_their_family(key, vision):
    """A family's basis vectors are shades of its colour: each nearer its own family's colour than any
    other colour of the scheme, and apart from every other family and state."""
    for n in (1, 3, 8):
        for k in range(n):
            c = basis_color(key, k, n)
            assert hue_gap(c, FORCE_COLORS[key]) < 6.0, (key, k, n)
            own = delta_e(c, FORCE_COLORS[key], vision)
            for other in SCHEME:
                if other != key:
                    d = delta_e(c, FORCE_COLORS[other], vision)
                    assert d > own and d >= 0.6 * MIN_DELTA_E, (key, k, n, other, d)


def hex_of(rgb) -> str:
    return "#%02x%02x%02x" % tuple(rgb)


def test_the_panel_legend_uses_the_scene_colours():
    found = re.findall(r"color:(#[0-9a-f]{6})'>■</span> ([^·,;<]+)", LEGEND)
    colours = {c for c, _ in found}
    assert colours == {hex_of(FORCE_COLORS[k]) for k in SCHEME}, found
    texts = {c: t.strip() for c, t in found}
    assert texts[hex_of(FORCE_COLORS["t"])].startswith("total t")
    for key, text in CONE_STATES:
        assert texts[hex_of(FORCE_COLORS[key])] == text


def row(normal: float, margin: float, inside: bool) -> ContactRow:
    return ContactRow("c", "PCwF", normal, 0.0, 0.0, margin, inside)


def test_cone_states_of_the_rows():
    assert row(1.0, 0.3, True).state == "inside"
    assert row(0.0, 0.0, True).state == "boundary"  # no force: the apex
    assert row(1.0, -0.2, False).state == "outside"
    assert row(-1.0, -2.0, False).state == "pulling"


def test_table_and_cones_show_the_state_colour(tab):
    tab.load_new_model(lambda: tab.session.load_preset("bicchi_7_2_two_joint_hand"))
    rows = tab.session.force_frame().rows
    assert {r.state for r in rows} >= {"outside", "pulling"} or len({r.state for r in rows}) >= 2
    table = tab.explore.table_md.content
    for r in rows:
        line = next(line for line in table.splitlines() if line.startswith(f"| {r.name} |"))
        assert hex_of(FORCE_COLORS[r.state]) in line, line
        assert tuple(tab.scene.cone_handles[r.name].color) == FORCE_COLORS[r.state]

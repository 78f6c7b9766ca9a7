"""The View panel's fixed arrow scale (force units per scene unit, the tab's view state's ``arrows.scale``):
with it, the drawn arrows' lengths beyond their stub are proportional to |force| across a slider change,
with the same factor; without it each picture is scaled to its largest force; a follower gets it."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.follower import arrows_payload, followed_view
from grasp_explorer.frontend.scene import STYLE

PRESET = "bicchi_7_2_two_joint_hand"


def t_arrows(tab) -> tuple[np.ndarray, np.ndarray]:
    """The t arrows drawn now: (lengths beyond the stub, |force| of each), in the order they are drawn."""
    h = tab.scene.forces.arrow_nodes["t"]
    pts = np.asarray(h.points, float)
    lengths = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1) - STYLE.arrow_stub
    mech = tab.scene.mech
    F = mech.F @ np.asarray(tab.session.response().t, float)
    fl = np.linalg.norm(F, axis=1)
    return lengths, fl[fl > 1e-9 * fl.max()]


def slide(tab, k: int, value: float) -> None:
    tab.explore.set_slider("y", k, value)


@pytest.fixture
def fresh(tab):
    tab.load_new_model(lambda: tab.session.load_preset(PRESET))
    yield tab
    tab.view.fixed.value = False
    tab.view.scale_changed()


def test_fixed_scale_draws_lengths_proportional_to_force(fresh):
    tab = fresh
    tab.view.scale_in.value = 0.8
    tab.view.fixed.value = True
    tab.view.scale_changed()
    assert tab.view_state.arrows.scale == 0.8
    ratios = []
    for y1 in (-0.3, -1.46, 1.2):
        slide(tab, 0, y1)
        lengths, forces = t_arrows(tab)
        assert len(lengths) == len(forces) > 0
        ratios.append(lengths / forces)
    ratios = np.concatenate(ratios)
    # Every arrow of every picture: 1/0.8 scene units per force unit (float32 points: ~1e-6 relative).
    assert np.allclose(ratios, 1 / 0.8, rtol=1e-5), ratios
    assert tab.scene.arrow_scale == pytest.approx(0.8)


def test_without_it_each_picture_is_scaled_to_its_largest_force(fresh):
    tab = fresh
    scales = []
    for y1 in (-0.3, -1.46):
        slide(tab, 0, y1)
        lengths, forces = t_arrows(tab)
        scales.append(tab.scene.arrow_scale)
        # The largest component of t and t_p gets the full length at unit gain, whatever its size.
        peak = max(float(np.abs(tab.session.response().t).max()), float(np.abs(tab.session.load_share()).max()))
        assert np.allclose(lengths / forces, 1.0 / scales[-1], rtol=1e-5)
        assert scales[-1] == pytest.approx(peak / (STYLE.arrow_full - STYLE.arrow_stub), rel=1e-9)
    assert scales[0] != pytest.approx(scales[1], rel=1e-3)  # the scale changed with the picture


def test_fix_the_current_scale_keeps_it_across_a_slider_change(fresh):
    tab = fresh
    slide(tab, 0, -0.3)
    before = tab.scene.arrow_scale
    tab.view.fix_current()
    assert tab.view.fixed.value is True
    assert tab.view_state.arrows.scale == pytest.approx(before, rel=1e-3)  # shown to 4 digits
    lengths_a, forces_a = t_arrows(tab)
    slide(tab, 0, -1.46)
    lengths_b, forces_b = t_arrows(tab)
    assert tab.scene.arrow_scale == tab.view_state.arrows.scale
    # The longest arrow grows with the largest force (per picture it would stay the full length).
    assert lengths_b.max() / lengths_a.max() == pytest.approx(forces_b.max() / forces_a.max(), rel=1e-5)
    assert forces_b.max() / forces_a.max() > 1.2


def test_a_new_model_drops_the_fixed_scale(fresh):
    tab = fresh
    tab.view.fix_current()
    assert tab.view_state.arrows.scale is not None
    tab.load_new_model(lambda: tab.session.load_preset("bicchi_7_4_limb_and_chest"))
    assert tab.view_state.arrows.scale is None and tab.view.fixed.value is False


def test_a_follower_gets_the_fixed_scale(fresh):
    tab = fresh
    tab.view.fix_current()
    payload = arrows_payload(tab.view_state)
    view = followed_view(payload, tab.view_state, tab.session.dims)
    assert view.arrows.scale == tab.view_state.arrows.scale
    bad = dict(payload, scale=-1.0)
    with pytest.raises(ValueError):
        followed_view(bad, tab.view_state, tab.session.dims)


def test_a_follower_tab_shows_and_draws_the_presenter_s_scale(fresh):
    """A follower's tab shown a presenter's view state (Tab.show_view): its View panel ticks the fixed
    scale with the presenter's number, and its arrows are drawn at it."""
    tab = fresh
    from dataclasses import replace

    from grasp_explorer.frontend.view_state import ViewState

    presenter = ViewState(arrows=replace(tab.view_state.arrows, scale=2.5), labels=dict(tab.view_state.labels))
    tab.show_view(followed_view(arrows_payload(presenter), tab.view_state, tab.session.dims))
    assert tab.view_state.arrows.scale == 2.5
    assert tab.view.fixed.value is True and tab.view.scale_in.value == 2.5
    assert tab.scene.arrow_scale == 2.5
    lengths, forces = t_arrows(tab)
    assert np.allclose(lengths / forces, 1 / 2.5, rtol=1e-5)

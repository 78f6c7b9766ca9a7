"""Label placement with obstacles, as geometry on the scene camera's picture (the fitted view at 1920×1080,
the projector the layout uses), on every preset at its default state: no shown label box covers an arrow
of t (shaft or head), a friction cone or the axis triad; each label is nearer its own element than any other element of
its kind (or, placed far, joined to it by a leader line); every fixed link's block has exactly one label, the one nearest it."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.scene import STYLE
from grasp_explorer.presets import preset_ids

PRESETS = preset_ids()


def label_boxes(tab):
    """The shown labels of the mechanism: (spot, screen centre, half size, screen anchor)."""
    proj = tab.scene.camera.projector()
    out = []
    for spot in tab.scene.labels:
        if not tab.view_state.label_on(spot.group):
            continue
        (centre,), _ = proj.project(spot.position[None])
        (anchor,), _ = proj.project(spot.anchor[None])
        half = 0.5 * np.array([(0.56 * len(spot.text) + 1.0) * STYLE.label_px, 1.45 * STYLE.label_px])
        out.append((spot, centre, half, anchor))
    return proj, out


def box_gap(centre: np.ndarray, half: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance (px) from each point to the box (0 inside)."""
    return np.linalg.norm(np.maximum(np.abs(np.asarray(pts).reshape(-1, 2) - centre) - half, 0.0), axis=1)


def arrow_samples(tab, proj):
    """Screen samples of the t arrows as drawn (their shafts and heads), with the radius (px) each covers."""
    h = tab.scene.forces.arrow_nodes.get("t")
    if h is None or not h.visible:
        return np.zeros((0, 2)), np.zeros(0)
    pts, radii = [], []
    shaft = STYLE.shafts["t"]
    for tail, tip in np.asarray(h.points, float):
        for u in np.linspace(0.0, 1.0, 25):
            p = tail + u * (tip - tail)
            head = np.linalg.norm(tip - p) < STYLE.head_length * shaft
            pts.append(p)
            radii.append((STYLE.head_radius if head else 1.0) * shaft)
    q, z = proj.project(np.array(pts))
    return q, np.array(radii) * proj.focal / z


def cone_samples(tab, proj):
    """Screen samples of every friction cone's surface (apex, rings up to its base)."""
    mech, st = tab.scene.mech, STYLE
    geo = mech.source.system.geometry
    pts = []
    for i, mu in enumerate(mech.friction):
        if mu is None:
            continue
        p, n = mech.k * geo.contact_positions[i], mech.normals[i]
        a = np.cross(n, [1.0, 0.0, 0.0])
        if np.linalg.norm(a) < 0.1:
            a = np.cross(n, [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        for h in np.linspace(0.35, 1.0, 5) * st.cone_height:  # (the apex is inside the contact's sphere)
            for ang in np.linspace(0.0, 2 * np.pi, 16, endpoint=False):
                pts.append(p - h * n + mu * h * (np.cos(ang) * a + np.sin(ang) * b))
    if not pts:
        return np.zeros((0, 2))
    return proj.project(np.array(pts))[0]


@pytest.fixture(params=PRESETS)
def preset(request, tab):
    tab.load_new_model(lambda: tab.session.load_preset(request.param))
    return request.param


def test_no_label_covers_an_arrow_or_a_cone(tab, preset):
    proj, boxes = label_boxes(tab)
    arrows, widths = arrow_samples(tab, proj)
    cones = cone_samples(tab, proj)
    lines = np.asarray(tab.scene.nodes["/world/axes/lines"].points, float)
    triad = proj.project(np.concatenate([a + np.linspace(0, 1, 9)[:, None] * (b - a) for a, b in lines]))[0]
    for spot, centre, half, _ in boxes:
        assert not (box_gap(centre, half, triad) <= 0.0).any(), f"{preset}: label {spot.text!r} covers the axis triad"
        if len(arrows):
            hit = box_gap(centre, half, arrows) < widths
            assert not hit.any(), f"{preset}: label {spot.text!r} covers a t arrow at {arrows[hit][0]}"
        if len(cones):
            hit = box_gap(centre, half, cones) <= 0.0
            assert not hit.any(), f"{preset}: label {spot.text!r} covers a friction cone at {cones[hit][0]}"


def test_each_label_nearest_its_own_element(tab, preset):
    _, boxes = label_boxes(tab)
    for spot, centre, half, anchor in boxes:
        own = box_gap(centre, half, anchor)[0]
        if own > STYLE.leader_px:  # far: a leader line joins it to its element (and names it)
            assert tab.scene.nodes.get(f"{spot.handle.name}/leader") is not None, (preset, spot.text)
            continue
        others = [a for s, _, _, a in boxes  # (two elements at one place, as two joints on one axis: either)
                  if s.group == spot.group and s is not spot and np.linalg.norm(a - anchor) > 2.0]
        if others:
            nearest = box_gap(centre, half, np.array(others)).min()
            assert own < nearest, (f"{preset}: label {spot.text!r} ({spot.group}) is {own:.0f} px from its "
                                   f"element, {nearest:.0f} px from another")


def test_one_label_per_fixed_block(tab, preset):
    # (A robot's fixed body drawn by its meshes has no blocks to label: one label, at its first place.)
    robot, seen = tab.scene.mech.robot.bodies, set()
    blocks = [(link, c) for link, c in tab.scene.fixed_boxes
              if link not in robot or not (link in seen or seen.add(link))]
    labels = [s for s in tab.scene.labels if s.group == "fixed"]
    assert len(labels) == len(blocks), preset
    assert len({s.handle.name for s in labels}) == len(labels)
    for (link, c), spot in zip(blocks, labels):
        assert spot.element == link and spot.text == f"{link} (fixed)"
        assert np.allclose(spot.anchor, c)
    # Each block's label nearest that block (on the screen: boxes' gaps).
    proj, boxes = label_boxes(tab)
    shown = [(s, centre, half) for s, centre, half, _ in boxes if s.group == "fixed"]
    for s, centre, half in shown:
        own = box_gap(centre, half, proj.project(s.anchor[None])[0])[0]
        for link, c in blocks:
            if not np.allclose(c, s.anchor):
                assert own < box_gap(centre, half, proj.project(c[None])[0])[0], (preset, s.text)

"""The figure composer (grasp_explorer.frontend.figure): layout, text inside the image, the legend, the camera."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_explorer.frontend.figure import (BACKGROUNDS, MAX_SIDE, MIN_SIDE, Caption, check_size, compose,
                                            layout, project, scene_box)

CAP = Caption(title="§7.4 Three-joint limb and chest", subtitle="preset bicchi_7_4_limb_and_chest · lengths in mm, forces in N",
              values=("y1 (c1.fy) = 1 N", "y2 (c3.fz) = 0.5 N", "z1 (c3.mn) = 0 N·mm", "w force = (0, 1, 0) N",
                      "w moment = (-100, 0, 0) N·mm"),
              shown=("arrows: total force t, load share t_p; arrow scale 1", "labels: contacts, joints"),
              legend=(((220, 40, 40), "total force t = t_p + E y + P z"), ((40, 90, 220), "load share t_p = −G_K^R w"),
                      ((40, 190, 70), "cone: force inside, compressive"), ((225, 50, 50), "cone: outside / pulling")))


def fake_render(w: int, h: int) -> np.ndarray:
    """A transparent RGBA render with an opaque grey-blue disc in the middle (a stand-in for the scene)."""
    img = np.zeros((h, w, 4), np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]
    disc = (xx - w / 2) ** 2 + (yy - h / 2) ** 2 < (0.3 * min(w, h)) ** 2
    img[disc] = (120, 140, 170, 255)
    return img


def inside(box, outer) -> bool:
    return outer[0] <= box[0] and outer[1] <= box[1] and box[2] <= outer[2] and box[3] <= outer[3]


def overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@pytest.mark.parametrize("size", [(1920, 1080), (1280, 720), (3840, 2160), (720, 1280), (320, 320)])
@pytest.mark.parametrize("background", ["white", "dark"])
def test_composition_puts_scene_text_and_legend_inside_the_image(size, background):
    w, h = size
    bw, bh = scene_box(w, h)
    fig = compose(fake_render(bw, bh), w, h, CAP, background)
    assert fig.image.size == (w, h)
    lay = fig.layout
    px = np.asarray(fig.image)
    # The scene: its centre shows the render, its corner the background (the render was transparent there).
    sx0, sy0, sx1, sy1 = lay.scene
    assert tuple(px[(sy0 + sy1) // 2, (sx0 + sx1) // 2]) == (120, 140, 170)
    assert tuple(px[sy0 + 2, sx1 - 3]) == BACKGROUNDS[background][0]
    # Every line of text and every swatch inside the caption panel (so inside the image), none overlapping.
    boxes = [b for _, b in fig.text_boxes] + [b for _, b in fig.swatches]
    assert all(inside(b, lay.panel) for b in boxes), [b for b in boxes if not inside(b, lay.panel)]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not overlap(boxes[i], boxes[j]), (boxes[i], boxes[j])
    assert not overlap(lay.panel, lay.scene)
    # The legend: one swatch per entry, drawn in its colour.
    assert [c for c, _ in fig.swatches] == [c for c, _ in CAP.legend]
    for colour, (x0, y0, x1, y1) in fig.swatches:
        patch = px[y0 + 1:y1 - 1, x0 + 1:x1 - 1].reshape(-1, 3)
        assert patch.size and (patch == colour).all(axis=1).mean() > 0.9
    texts = " ".join(t for t, _ in fig.text_boxes)
    # Everything from 720 px up; a figure too small for all of it keeps the title and the legend.
    words = ("Legend", "State", "Shown", "y1", "N·mm", "bicchi_7_4_limb_and_chest") if min(w, h) >= 720 else ("Legend",)
    for word in words + ("Three-joint", "total force t"):
        assert word in texts


def test_text_is_sized_for_the_back_of_a_room_and_shrinks_only_to_fit():
    fig = compose(None, 1920, 1080, CAP)
    assert fig.body_px == 34  # the caption fits at the full size
    heights = [b[3] - b[1] for t, b in fig.text_boxes if t.startswith("y1")]
    assert heights and heights[0] >= 24  # a 30 px line of text, its glyphs ~24 px tall
    long = Caption(CAP.title, CAP.subtitle, tuple(f"y{k} (c{k}.fy) = {k} N" for k in range(1, 41)), CAP.shown, CAP.legend)
    small = compose(None, 1920, 1080, long)
    assert 10 <= small.body_px < 34
    assert all(inside(b, small.layout.panel) for _, b in small.text_boxes)


def test_portrait_figures_put_the_caption_under_the_scene():
    lay = layout(1080, 1920)
    assert lay.panel[1] == lay.scene[3] and lay.panel[3] == 1920
    lay = layout(1920, 1080)
    assert lay.panel[2] == lay.scene[0] and lay.panel[0] == 0


def test_a_render_of_another_size_is_scaled_to_fit_keeping_its_aspect():
    bw, bh = scene_box(1920, 1080)
    fig = compose(fake_render(bw // 2, bh // 2), 1920, 1080, CAP)
    px = np.asarray(fig.image)
    sx0, sy0, sx1, sy1 = fig.layout.scene
    assert tuple(px[(sy0 + sy1) // 2, (sx0 + sx1) // 2]) == (120, 140, 170)
    disc = (px[sy0:sy1, sx0:sx1] == (120, 140, 170)).all(axis=2)
    rows = np.flatnonzero(disc.any(axis=1))
    assert abs((rows[-1] - rows[0]) - 0.6 * bh) < 0.03 * bh  # the disc scaled back to 0.6 of the box height


@pytest.mark.parametrize("w, h, field", [(5000, 1080, "Width"), (1920, 100, "Height"), ("abc", 1080, "Width"),
                                         (1920.5, 1080, "Width"), (float("nan"), 1080, "Width"),
                                         (MAX_SIDE + 1, MAX_SIDE, "Width")])
def test_sizes_are_bounded_and_errors_name_the_field(w, h, field):
    with pytest.raises(ValueError, match=field):
        check_size(w, h)
    assert check_size(MIN_SIDE, MAX_SIDE) == (MIN_SIDE, MAX_SIDE)
    with pytest.raises(ValueError, match="Background"):
        compose(None, 1920, 1080, CAP, "purple")


def test_project_is_a_pinhole_camera():
    pos, look, up = np.array([0.0, -5.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 1.0])
    xy, ahead = project([[0, 0, 0], [1, 0, 0], [0, 0, 1], [0, -10, 0]], pos, look, up, np.pi / 2, (800, 600))
    assert ahead.tolist() == [True, True, True, False]
    focal = 300.0  # half the height over tan(45°)
    assert np.allclose(xy[:3], [[400, 300], [400 + focal / 5, 300], [400, 300 - focal / 5]])


def test_scene_labels_are_drawn_inside_the_scene_where_viser_put_them():
    w, h = 1920, 1080
    bw, bh = scene_box(w, h)
    labels = [("c1", bw / 2, bh / 2), ("c2", bw / 2 + 300, bh / 2), ("chest (fixed)", 4.0, 20.0),
              ("far away", 5 * bw, bh / 2), ("j1", bw - 2.0, bh - 2.0), ("", 10.0, 10.0),
              ("j2", bw / 2 + 300, bh / 2 + 45)]  # close below c2: drawn smaller to stay apart
    fig = compose(fake_render(bw, bh), w, h, CAP, "white", labels)
    drawn = dict(fig.labels)
    assert set(drawn) == {"c1", "c2", "chest (fixed)", "j1", "j2"}  # off the picture: not drawn; empty: nothing
    sx0, sy0, sx1, sy1 = fig.layout.scene
    for text, (x0, y0, x1, y1) in fig.labels:
        assert sx0 <= x0 and x1 <= sx1 and sy0 <= y0 and y1 <= sy1, text
    assert drawn["c1"][3] - drawn["c1"][1] >= 44  # ~32 px text on a 1080 px scene: readable from the back
    boxes = list(drawn.values())
    assert not any(overlap(boxes[i], boxes[j]) for i in range(len(boxes)) for j in range(i + 1, len(boxes)))
    assert drawn["j2"][3] - drawn["j2"][1] < drawn["c2"][3] - drawn["c2"][1]
    # Each is centred where the render put it (so it covers viser's own label there).
    for text, (cx, cy) in (("c1", (bw / 2, bh / 2)), ("j2", (bw / 2 + 300, bh / 2 + 45))):
        x0, y0, x1, y1 = drawn[text]
        assert abs((x0 + x1) / 2 - (sx0 + cx)) <= 1 and abs((y0 + y1) / 2 - (sy0 + cy)) <= 1, text
    x0, y0, x1, y1 = drawn["c1"]
    px = np.asarray(fig.image)
    patch = px[y0 + 3:y1 - 3, x0 + 3:x1 - 3].reshape(-1, 3)
    assert (patch == 255).all(axis=1).mean() > 0.5 and (patch < 80).all(axis=1).any()  # black text on white


def test_without_system_fonts_the_text_is_spelt_in_ascii(monkeypatch):
    from grasp_explorer.frontend import figure

    monkeypatch.setattr(figure, "_FONT_DIRS", ())
    figure._font_path.cache_clear()
    figure.font.cache_clear()
    try:
        assert figure.printable("Δq −G_K^R w · N·mm §7.4") == "dq -G_K^R w * N*mm S7.4"
        fig = compose(None, 1280, 720, CAP)
        texts = " ".join(t for t, _ in fig.text_boxes)
        assert "S7.4 Three-joint" in texts and "−" not in texts and "·" not in texts
    finally:
        figure._font_path.cache_clear()
        figure.font.cache_clear()


def test_text_for_a_paper_is_a_size_in_points_at_a_column_width():
    from grasp_explorer.frontend.figure import PAPER_BODY_PT, PAPER_WIDTH_PT, body_size, label_sizes
    for w, h in ((1000, 640), (2000, 1280), (640, 900)):
        # 7 pt when printed 3.5 in wide, whatever the pixels (to the pixel's rounding).
        assert abs(body_size(w, h, "paper") * PAPER_WIDTH_PT / w - PAPER_BODY_PT) <= 0.5 * PAPER_WIDTH_PT / w
    assert body_size(1000, 640, "paper") > body_size(1000, 640, "slide")
    assert max(label_sizes(416, 28, "paper")) < 28 < max(label_sizes(1080, 34, "slide"))
    with pytest.raises(ValueError, match="Text size"):
        body_size(1000, 640, "huge")
    with pytest.raises(ValueError, match="Text size"):
        compose(None, 1000, 640, CAP, text="huge")
    # A paper's caption leaves out the "Shown" lines; a slide's keeps them.
    assert "Shown" not in [t for t, _ in compose(None, 1000, 640, CAP, text="paper").text_boxes]
    assert "Shown" in [t for t, _ in compose(None, 1920, 1080, CAP).text_boxes]

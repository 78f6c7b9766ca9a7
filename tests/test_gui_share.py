"""The Share tab in a real headless browser: Save figure and Export HTML.

* *Save figure* downloads a PNG of the size asked for, on a white or a dark background, that is not
  blank and carries the legend in the colours the arrows are drawn in.
* *Export HTML*: the file, opened from ``file://`` in a second browser context after the server has
  stopped and with every request that is not ``file:``/``data:``/``blob:`` blocked, draws the scene
  and plays its animation.

Artefacts: tests/artifacts/50_figure_white.png, 51_figure_dark.png (the saved figures, 1920×1080),
52_export_html.png (the exported file playing offline), saved_figure_7_1.png (for the README);
53_figure_svg.png, 54_figure_pdf.png, 55_figure_png_paper.png (SVG drawn by Chromium, PDF by pdftoppm,
PNG: a paper column's figure, 1000×640), 56_share_tab_formats.png (the tab's choices).
"""

from __future__ import annotations

import io
import shutil

import numpy as np
from PIL import Image

from support import ARTIFACTS, LiveServer
from grasp_explorer.frontend.figure import BACKGROUNDS, layout
from grasp_explorer.frontend.scene import COLORS, scene_picture
from grasp_explorer.main import build_app
from support import wait_ms
from support import choose, dims_text, open_tab, row_input, shot, tab_of, wait_for


def set_number(page, label: str, value) -> None:
    box = row_input(page, label)
    box.fill(str(value))
    box.press("Enter")


def near(pixels: np.ndarray, colour, tol: int = 12) -> int:
    """How many pixels of ``pixels`` (n, 3) are within ``tol`` of ``colour`` in every channel."""
    return int((np.abs(pixels.astype(int) - np.asarray(colour, int)) <= tol).all(axis=1).sum())


def wait_fitted(tab) -> None:
    assert wait_for(lambda: np.linalg.norm(np.subtract(tab.client.camera.position, tab.scene.fitted.position)) < 1e-2,
                    20), "the camera never took the fitted view"


def save_figure(page, tab, size, background) -> Image.Image:
    set_number(page, "Width (px)", size[0])
    set_number(page, "Height (px)", size[1])
    choose(page, "Background", background)
    assert wait_for(lambda: (int(tab.share.width.value), int(tab.share.height.value), tab.share.background.value)
                    == (size[0], size[1], background), 10)
    with page.expect_download(timeout=wait_ms(60_000)) as download:
        page.get_by_role("button", name="Save figure").click()
    d = download.value
    assert d.suggested_filename == f"bicchi_7_1_simple_gripper_{size[0]}x{size[1]}_{background}.png"
    return Image.open(io.BytesIO(open(d.path(), "rb").read()))


def test_save_figure_downloads_the_png_asked_for(browser, app_server):
    app, srv = app_server
    page = open_tab(browser, srv.url, (1920, 1080))
    tab = tab_of(app)
    pid = "bicchi_7_1_simple_gripper"
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
    set_number(page, "y1 (", 1.0)
    assert wait_for(lambda: tab.session.y[0] == 1.0, 10)
    page.get_by_label("Show load share t_p").check()
    assert wait_for(lambda: "t_p" in tab.view_state.arrows.shown, 10)
    wait_fitted(tab)
    page.get_by_role("tab", name="Share").click()
    for size, background, name in (((1920, 1080), "white", "50_figure_white"), ((1920, 1080), "dark", "51_figure_dark"),
                                   ((1280, 720), "white", None)):
        img = save_figure(page, tab, size, background)
        if name:
            img.save(ARTIFACTS / f"{name}.png")
        assert img.size == size and img.mode in ("RGB", "RGBA")
        px = np.asarray(img.convert("RGB"))
        lay = layout(*size)
        sx0, sy0, sx1, sy1 = lay.scene
        scene = px[sy0:sy1, sx0:sx1].reshape(-1, 3)
        assert scene.astype(float).std(axis=0).max() > 10, "the scene region is blank"
        bg = BACKGROUNDS[background][0]
        assert near(scene, bg, 2) > 0.3 * len(scene)  # the chosen background behind the (transparent) render
        # The force arrows are in the render (shaded): the total force t dark blue, the load share t_p orange.
        r, g, b = (scene[:, k].astype(int) for k in range(3))
        assert ((b > r + 70) & (b > g + 30)).sum() > 300, "no blue arrows (t)"
        assert ((r > b + 90) & (g > b + 40) & (r > g)).sum() > 100, "no orange arrows (t_p)"
        # The scene's labels are drawn on the figure, inside the scene (white boxes, black text).
        assert tab.share.last_labels and {"c1", "c2", "c3"} <= {t for t, _ in tab.share.last_labels}
        assert all(sx0 <= x0 and x1 <= sx1 and sy0 <= y0 and y1 <= sy1 for _, (x0, y0, x1, y1) in tab.share.last_labels)
        # The legend (in the caption panel): swatches in the arrows' and the cones' colours.
        px0, py0, px1, py1 = lay.panel
        panel = px[py0:py1, px0:px1].reshape(-1, 3)
        with tab.lock:
            drawn = scene_picture(tab.scene).drawn()
        assert {"t", "t_p"} <= drawn and drawn & {"inside", "outside"}
        for key in ("t", "t_p", "inside", "outside"):  # a swatch for each family drawn, none for another
            if key in drawn:
                assert near(panel, COLORS[key], 3) > (200 if size[0] == 1920 else 80), key
            elif all(np.abs(np.subtract(COLORS[key], COLORS[k])).max() > 20 for k in drawn):
                assert near(panel, COLORS[key], 3) == 0, key
        if name and background == "white":
            shutil.copy(ARTIFACTS / f"{name}.png", ARTIFACTS / "saved_figure_7_1.png")
    page.get_by_text("Saved bicchi_7_1_simple_gripper_1280x720_white.png").first.wait_for(timeout=wait_ms(5_000))
    # A browser that never answers: the panel says so (instead of waiting for ever).
    real = tab.client.get_render

    def never(*args, **kwargs):
        raise TimeoutError("no frame")
    tab.client.get_render = never
    try:
        page.get_by_role("button", name="Save figure").click()
        page.get_by_text("the browser did not send its render within 20 s").first.wait_for(timeout=wait_ms(10_000))
    finally:
        tab.client.get_render = real
    page.close()


def scene_pixels(path) -> np.ndarray:
    """The scene part of a 1920×1080 screenshot of an exported page: left of the caption box, above
    the player's bar, below the "software WebGL" notice."""
    return np.asarray(Image.open(path).convert("RGB"))[160:1000, 0:1480].astype(int)


def test_export_html_plays_offline_with_the_server_stopped(browser, tmp_path):
    app = build_app()
    with LiveServer(app) as srv:
        page = open_tab(browser, srv.url, (1920, 1080))
        tab = tab_of(app)
        page.get_by_text(dims_text("bicchi_7_4_limb_and_chest")).first.wait_for(timeout=wait_ms(15_000))
        set_number(page, "y1 (", 1.0)
        assert wait_for(lambda: tab.session.y[0] == 1.0, 10)
        wait_fitted(tab)
        page.get_by_role("tab", name="Share").click()
        with page.expect_download(timeout=wait_ms(60_000)) as download:
            page.get_by_role("button", name="Export HTML").click()
        d = download.value
        assert d.suggested_filename == "bicchi_7_4_limb_and_chest.html"
        path = tmp_path / d.suggested_filename
        d.save_as(path)
        page.get_by_text("Saved bicchi_7_4_limb_and_chest.html").first.wait_for(timeout=wait_ms(5_000))
        page.close()
    app.state.explorer.stop()  # the server is gone: nothing can answer the file
    html = path.read_text(encoding="utf-8")
    assert "y1 (c1.fy) = 1 N" in html
    context = browser.new_context(viewport={"width": 1920, "height": 1080})
    asked: list[str] = []

    def only_local(route):
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:")):
            route.continue_()
        else:
            asked.append(url)
            route.abort()
    context.route("**/*", only_local)
    try:
        page = context.new_page()
        page.goto(path.as_uri())
        page.locator("#grasp-caption").wait_for(timeout=wait_ms(30_000))
        page.locator("canvas").first.wait_for(timeout=wait_ms(30_000))
        notice = page.locator(".mantine-Notification-closeButton")
        assert wait_for(lambda: notice.count() > 0, 10)
        notice.first.click()
        first = tmp_path / "first.png"
        assert wait_for(lambda: page.screenshot(path=str(first)) is not None
                        and scene_pixels(first).std(axis=(0, 1)).max() > 10, 30), "the scene is not drawn"
        # The recording plays (a 1 s still, then the swing): a later picture differs in the scene.
        later = tmp_path / "later.png"

        def moved() -> bool:
            page.screenshot(path=str(later))
            return np.abs(scene_pixels(later) - scene_pixels(first)).max(axis=2).astype(bool).mean() > 0.002
        assert wait_for(moved, 30), "the animation does not play"
        shutil.copy(later, ARTIFACTS / "52_export_html.png")
        assert page.locator("#grasp-legend li").count() >= 3
        assert asked == [], f"the exported page asked the network for {asked[:5]}"
    finally:
        context.close()


def grid_like(rgb: np.ndarray) -> np.ndarray:
    """Pixels (h, w, 3) in the floor grid's greys: neutral, between the grid's section and cell colours."""
    c = rgb.astype(int)
    return ((c.max(axis=2) - c.min(axis=2)) <= 6) & (c.min(axis=2) >= 160) & (c.max(axis=2) <= 225)


def download(page, fmt: str):
    choose(page, "Format", fmt)
    with page.expect_download(timeout=wait_ms(60_000)) as d:
        page.get_by_role("button", name="Save figure").click()
    return d.value


def test_figures_for_papers_png_svg_and_pdf(browser, app_server, tmp_path):
    """The three formats at a paper column's size (1000×640, text for a paper): the PNG without the floor grid (a render
    of the same camera with the grid shows it), framed; the SVG drawn by Chromium (artefact
    53_figure_svg.png, with its labels as text); the PDF rendered by pdftoppm when poppler is there
    (artefact 54_figure_pdf.png)."""
    import xml.etree.ElementTree as ET

    from grasp_explorer.frontend.figure import frame_camera, scene_box

    app, srv = app_server
    page = open_tab(browser, srv.url, (1920, 1080))
    tab = tab_of(app)
    pid = "bicchi_7_4_limb_and_chest"
    choose(page, "Preset", pid)
    page.get_by_text(dims_text(pid)).first.wait_for(timeout=wait_ms(15_000))
    set_number(page, "y1 (", -3.0)
    assert wait_for(lambda: tab.session.y[0] == -3.0, 10)
    page.get_by_label("Show load share t_p").check()
    assert wait_for(lambda: "t_p" in tab.view_state.arrows.shown, 10)
    wait_fitted(tab)
    page.get_by_role("tab", name="Share").click()
    size = (1000, 640)
    set_number(page, "Width (px)", size[0])
    set_number(page, "Height (px)", size[1])
    assert wait_for(lambda: (int(tab.share.width.value), int(tab.share.height.value)) == size, 10)
    choose(page, "Text size", "paper")
    assert wait_for(lambda: tab.share.text_size.value == "paper", 10)
    choose(page, "Format", "SVG")
    assert wait_for(lambda: tab.share.format.value == "SVG", 10)
    shot(page, "56_share_tab_formats")  # the Share tab with its Format and Text size choices
    # PNG: the render without the grid.
    d = download(page, "PNG")
    assert d.suggested_filename == f"{pid}_1000x640_white.png"
    img = Image.open(d.path()).convert("RGB")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    img.save(ARTIFACTS / "55_figure_png_paper.png")
    lay = layout(*size)
    sx0, sy0, sx1, sy1 = lay.scene
    scene = np.array(img)[sy0:sy1, sx0:sx1]
    for _, (x0, y0, x1, y1) in tab.share.last_labels:  # the labels' boxes (grey outlines) are no grid
        scene[max(0, y0 - sy0 - 2):y1 - sy0 + 2, max(0, x0 - sx0 - 2):x1 - sx0 + 2] = 255
    box = scene_box(*size)
    cam = tab.client.camera
    with tab.lock:
        pic = scene_picture(tab.scene)
    position, _, fov = frame_camera(pic.points(), cam.position, cam.look_at, cam.up_direction, box)
    with_grid = tab.client.get_render(box[1], box[0], wxyz=cam.wxyz, position=position, fov=fov,
                                      transport_format="png", timeout=20)
    over = Image.new("RGBA", (box[0], box[1]), (255, 255, 255, 255))
    over.alpha_composite(Image.fromarray(with_grid).convert("RGBA"))
    grid_ref = int(grid_like(np.asarray(over.convert("RGB"))).sum())
    in_figure = int(grid_like(scene).sum())
    print(f"grid-grey pixels: {in_figure} in the figure, {grid_ref} in a render with the grid")
    assert grid_ref > 1000, f"the grid is not in view ({grid_ref} px): the check could not fail"
    assert in_figure < 0.05 * grid_ref, (in_figure, grid_ref)
    # Framed: the scene's ink spans most of the scene box along one axis.
    ink = (np.abs(scene.astype(int) - 255).max(axis=2) > 30)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    span = max((rows[-1] - rows[0]) / ink.shape[0], (cols[-1] - cols[0]) / ink.shape[1])
    assert span > 0.8, span
    # SVG: parses, and Chromium draws it (the arrows in the scene's red, the labels as text).
    d = download(page, "SVG")
    assert d.suggested_filename == f"{pid}_1000x640_white.svg"
    svg = tmp_path / d.suggested_filename
    d.save_as(svg)
    root = ET.fromstring(svg.read_bytes())
    assert {"c1", "c2", "c3"} <= {"".join(t.itertext()) for t in root.iter("{http://www.w3.org/2000/svg}text")}
    view = browser.new_page(viewport={"width": size[0], "height": size[1]})
    try:
        view.goto(svg.as_uri())
        assert view.evaluate("document.querySelectorAll('text').length") > 10
        assert view.evaluate("document.querySelectorAll('script').length") == 0
        view.screenshot(path=str(ARTIFACTS / "53_figure_svg.png"))
    finally:
        view.close()
    shown = np.asarray(Image.open(ARTIFACTS / "53_figure_svg.png").convert("RGB"))[:, lay.scene[0]:]
    assert near(shown.reshape(-1, 3), COLORS["t"], 3) > 200, "no arrow of t in the SVG as drawn"
    assert near(shown.reshape(-1, 3), COLORS["t_p"], 3) > 50, "no arrow of t_p in the SVG as drawn"
    # PDF: its structure (tests/test_figure_vector.py checks it in depth); a picture where poppler is.
    d = download(page, "PDF")
    assert d.suggested_filename == f"{pid}_1000x640_white.pdf"
    pdf = tmp_path / d.suggested_filename
    d.save_as(pdf)
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF-1.4") and b"/BaseFont /Helvetica" in data
    if shutil.which("pdftoppm"):
        import subprocess
        subprocess.run(["pdftoppm", "-r", "96", "-png", "-singlefile", str(pdf), str(ARTIFACTS / "54_figure_pdf")],
                       check=True, timeout=60)
        drawn = np.asarray(Image.open(ARTIFACTS / "54_figure_pdf.png").convert("RGB"))
        assert drawn.shape[:2] == (size[1], size[0])
        assert near(drawn[:, lay.scene[0]:].reshape(-1, 3), COLORS["t"], 3) > 200
    page.close()

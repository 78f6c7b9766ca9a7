"""The explorer's Sweep tab in a real headless browser (Playwright driving Debian's Chromium).

A sweep table (``run_sweep(serial=True)``, written as Parquet or CSV) is uploaded
through the tab's file input; its points are drawn on the object as one batched
mesh, coloured by the chosen column; clicking a point loads that grasp.

A click on one *instance* of a batched mesh cannot be aimed from Playwright (the
spheres are a few pixels wide somewhere in a WebGL canvas), so :func:`click_point`
sends the message the browser sends for such a click — a ``SceneNodeClickMessage``
with the node's name, the instance index and the tab's owner id (the viser client
fills ``instance_index`` from three.js' ``instanceId`` for batched meshes) — into
the tab's websocket connection on viser's event loop.  From there it goes through
viser's own dispatch (owner scoping, node-name lookup, the thread pool) to the
``on_click`` callback the explorer registered, exactly as a real click would.
One real mouse click is made too, on a sphere :func:`clear_point` picks in front
and away from everything else, at the pixel where the tab's camera projects it.
Screenshots go to tests/artifacts/30_sweep_*.png.
"""

from __future__ import annotations

import asyncio
import json
import re

import numpy as np
import pytest

from grasp_explorer.engine import decompose, load_model
from grasp_explorer.sweeps import SweepTable, run_sweep
from support import scroll_to, wait_ms
from support import choose, open_tab, shot, tab_of, wait_for

NODE = "/world/sweep/points"


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """Two surface sweeps (48 grid points each) and one without a contact parameter, as files."""
    out = tmp_path_factory.mktemp("sweeps")
    specs = {
        # The palm contact c3 of the simple gripper over the object: dim E stays 1 everywhere.
        "palm": {"name": "palm contact c3", "base": {"preset": "bicchi_7_1_simple_gripper"},
                 "parameters": [{"kind": "contact_surface", "contact": "c3"}],
                 "sampling": {"method": "grid", "points": 48}, "outputs": ["dims", "properties", "t_p"]},
        # The upper-arm contact c2 of the limb-and-chest grasp (the default preset): e is 3 at
        # 34 placements and 2 at 14 (and p 3 or 4).
        "arm": {"name": "upper-arm contact c2", "base": {"preset": "bicchi_7_4_limb_and_chest"},
                "parameters": [{"kind": "contact_surface", "contact": "c2"}],
                "sampling": {"method": "grid", "points": 48}, "outputs": ["dims", "properties", "t_p"]},
        # No contact parameter: a vertical load, drawn as a chart.
        "load": {"name": "vertical load", "base": {"preset": "bicchi_7_1_simple_gripper"},
                 "parameters": [{"kind": "load", "component": "fz", "range": {"min": -2, "max": 2}}],
                 "sampling": {"method": "grid", "points": 12}, "outputs": ["dims", "optimal"]},
    }
    tables, files = {}, {}
    for key, spec in specs.items():
        table = run_sweep(spec, serial=True, progress=False)
        tables[key] = table
        files[key] = table.write(out / f"{key}.parquet")
        files[key + "_csv"] = table.write(out / f"{key}.csv")
        assert files[key].suffix == ".parquet" and files[key].stat().st_size < 100_000
    assert {r["e"] for r in tables["arm"].rows} == {2, 3}
    assert {r["e"] for r in tables["palm"].rows} == {1}
    return tables, files


def upload(page, path) -> None:
    page.get_by_role("tab", name="Sweep").click()
    page.locator("input[type=file][accept='.parquet,.csv']").first.set_input_files(str(path))


def dims_line(d: dict) -> str:
    return f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}"


def click_point(app, tab, index: int) -> None:
    """What the browser sends when instance ``index`` of the sweep's points is clicked (module docstring)."""
    from viser import _messages

    client = tab.client
    message = _messages.SceneNodeClickMessage(
        name=NODE, instance_index=index, ray_origin=(0.0, 0.0, 5.0), ray_direction=(0.0, 0.0, -1.0),
        screen_pos=(0.5, 0.5), modifier=None, owner=str(client.client_id))
    loop = app.state.explorer.server.get_event_loop()
    asyncio.run_coroutine_threadsafe(
        client._websock_connection._handle_incoming_message(client.client_id, message), loop).result(10)


def on_screen(tab, canvas_box, points: np.ndarray):
    """Pixel coordinates and camera depths of scene ``points`` (display units) for the tab's camera."""
    from grasp_explorer.frontend.geometry import quaternion_matrix

    cam = tab.client.camera
    R = quaternion_matrix(np.asarray(cam.wxyz, float))  # camera to world, OpenCV axes: x right, y down, z ahead
    pc = (np.asarray(points, float) - np.asarray(cam.position, float)) @ R
    th = np.tan(cam.fov / 2)
    nx, ny = pc[:, 0] / pc[:, 2] / (th * cam.aspect), pc[:, 1] / pc[:, 2] / th
    px = canvas_box["x"] + (nx + 1) / 2 * canvas_box["width"]
    py = canvas_box["y"] + (ny + 1) / 2 * canvas_box["height"]
    return np.stack([px, py], 1), pc[:, 2]


def clear_point(tab, page) -> tuple[int, float, float]:
    """A sweep point in front, well away (on screen) from the other points and the contacts and their labels."""
    bb = page.locator("canvas").first.bounding_box()
    xy, depth = on_screen(tab, bb, scene_node(tab).batched_positions)
    others, _ = on_screen(tab, bb, tab.scene.k * tab.session.system.geometry.contact_positions)
    best, room = None, -1.0
    for i in np.argsort(depth)[:12]:
        d = np.linalg.norm(np.vstack([np.delete(xy, i, 0), others]) - xy[i], axis=1).min()
        if d > room:
            best, room = int(i), float(d)
    return best, float(xy[best, 0]), float(xy[best, 1])


def scene_node(tab):
    """The sweep's batched mesh as viser's scene holds it for this tab (None if absent)."""
    handle = tab.client.scene._handle_from_node_name.get(NODE)
    return None if handle is None or handle._impl.removed else handle


def test_surface_sweep_colour_map_and_click_loads_the_grasp(browser, app_server, sweeps):
    app, srv = app_server
    tables, files = sweeps
    page = open_tab(browser, srv.url)
    tab = tab_of(app)

    # 1. The palm sweep: its base (the simple gripper) is not the tab's model, so it is loaded first.
    palm = tables["palm"]
    upload(page, files["palm"])
    page.get_by_text("48 points").first.wait_for(timeout=wait_ms(15_000))
    assert wait_for(lambda: tab.session.model == palm.base_model, 10)
    assert tab.preset.value == "bicchi_7_1_simple_gripper"
    page.get_by_text(dims_line(decompose(load_model(palm.base_model)).dims)).first.wait_for(timeout=wait_ms(10_000))
    page.get_by_text("0 with errors").first.wait_for(timeout=wait_ms(5_000))
    page.get_by_text("e = 1 (48 points)").first.wait_for(timeout=wait_ms(5_000))
    node = scene_node(tab)
    assert node is not None
    centres = np.asarray(node.batched_positions)
    assert centres.shape == (48, 3)
    # Each sphere sits at its row's contact position (display units), just outside the surface.
    surface = tab.scene.k * np.array([[r[f"c3.{a}"] for a in "xyz"] for r in palm.rows])
    assert np.linalg.norm(centres - surface, axis=1).max() < 0.1
    shot(page, "30_sweep_palm_uploaded")

    # 2. The upper-arm sweep of the default preset: dim E varies over the surface.
    arm = tables["arm"]
    upload(page, files["arm"])
    page.get_by_text("upper-arm contact c2").first.wait_for(timeout=wait_ms(15_000))
    assert wait_for(lambda: tab.session.model == arm.base_model, 10)
    page.get_by_text("e = 2 (14 points)").first.wait_for(timeout=wait_ms(10_000))
    page.get_by_text("e = 3 (34 points)").first.wait_for(timeout=wait_ms(5_000))
    assert tab.sweep.colour_by.value == "e"
    assert wait_for(lambda: scene_node(tab) is not None and len(scene_node(tab).batched_positions) == 48, 10)
    colours = np.asarray(scene_node(tab).batched_colors)
    e = np.array([r["e"] for r in arm.rows])
    assert len({tuple(c) for c in colours[e == 2]}) == 1 and len({tuple(c) for c in colours[e == 3]}) == 1
    assert tuple(colours[e == 2][0]) != tuple(colours[e == 3][0])
    scroll_to(page.get_by_text("Click a point", exact=False).first)
    shot(page, "31_sweep_dim_E")

    # A real click in the page on a sphere that nothing hides loads its point (the camera is the
    # one the base model's load set; the viser client reports it back).
    real, x, y = clear_point(tab, page)
    page.mouse.click(x, y)
    assert wait_for(lambda: tab.session.model == arm.model_of(real), 10), f"clicking point {real} at {x}, {y}"
    page.get_by_text(dims_line(arm.rows[real])).first.wait_for(timeout=wait_ms(10_000))
    page.get_by_text(f"Loaded point {real}").first.wait_for(timeout=wait_ms(10_000))

    # 3. Colour by a continuous column: eight bins between its min and max.
    choose(page, "Colour by", "t_p.c1.fy")
    assert wait_for(lambda: tab.sweep.colour is not None and tab.sweep.colour.column == "t_p.c1.fy", 10)
    fy = [r["t_p.c1.fy"] for r in arm.rows]
    page.get_by_text("the 8 bins").first.wait_for(timeout=wait_ms(10_000))
    legend = tab.sweep.legend_md.content
    lo, hi = re.search(r"min \*\*(\S+)\*\*.* \*\*(\S+)\*\* max", legend).groups()
    assert float(lo) == pytest.approx(min(fy), rel=1e-6) and float(hi) == pytest.approx(max(fy), rel=1e-6)
    assert len({tuple(c) for c in np.asarray(scene_node(tab).batched_colors)}) > 2
    shot(page, "32_sweep_colour_by_t_p")
    choose(page, "Colour by", "e")
    page.get_by_text("e = 2 (14 points)").first.wait_for(timeout=wait_ms(10_000))

    # 4. A click on a point where dim E drops to 2 loads that grasp (an edit; the camera stays).
    i = int(np.flatnonzero(e == 2)[0])
    assert tab.sweep.drawn_rows[i] == i
    click_point(app, tab, i)
    assert wait_for(lambda: tab.session.model == arm.model_of(i), 10), "the click did not load the point"
    row = arm.rows[i]
    assert {k: row[k] for k in "tqhep"} == tab.session.dims
    assert row["e"] == 2 and row["p"] == 4
    page.get_by_text(dims_line(row)).first.wait_for(timeout=wait_ms(10_000))
    page.get_by_text(f"Loaded point {row['point']}").first.wait_for(timeout=wait_ms(10_000))
    page.get_by_text("— e = 2").first.wait_for(timeout=wait_ms(5_000))
    # The points were redrawn after the edit's full redraw (which resets the scene), the loaded one larger.
    assert wait_for(lambda: scene_node(tab) is not None, 10)
    assert float(np.asarray(scene_node(tab).batched_scales)[i]) > 1.0
    props = tab.session.decomposition.properties
    assert all(props[k] == row[k] for k in ("defective", "indeterminate", "redundant", "graspable", "hyperstatic"))
    shot(page, "33_sweep_point_loaded")

    # 5. "Point" + "Load point": any point by its number.
    j = int(np.flatnonzero(e == 3)[-1])
    box = page.get_by_label("Point", exact=True)
    box.fill(str(j))
    box.press("Enter")
    assert wait_for(lambda: tab.sweep.point_in.value == j, 10)
    page.get_by_role("button", name="Load point").click()
    assert wait_for(lambda: tab.session.model == arm.model_of(j), 10)
    page.get_by_text(dims_line(arm.rows[j])).first.wait_for(timeout=wait_ms(10_000))
    page.get_by_text(f"Loaded point {j}").first.wait_for(timeout=wait_ms(10_000))

    # 6. Edits keep the overlay: undo (back to point i) redraws the scene, and the points with it.
    before = scene_node(tab)
    page.get_by_role("tab", name="Build").click()
    page.get_by_role("button", name="Undo last edit").click()
    assert wait_for(lambda: tab.session.model == arm.model_of(i), 10)
    assert wait_for(lambda: scene_node(tab) is not None and scene_node(tab) is not before, 10)
    assert len(scene_node(tab).batched_positions) == 48

    # 7. Loading another preset unloads the sweep.
    choose(page, "Preset", "kerr_roth_7_5")
    assert wait_for(lambda: tab.session.preset == "kerr_roth_7_5", 10)
    page.get_by_role("tab", name="Sweep").click()
    page.get_by_text("No sweep loaded.").first.wait_for(timeout=wait_ms(10_000))
    assert scene_node(tab) is None and tab.sweep.table is None
    page.close()


def test_csv_table_and_a_file_that_is_not_a_sweep(browser, app_server, sweeps, tmp_path):
    app, srv = app_server
    tables, files = sweeps
    arm = tables["arm"]
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    upload(page, files["arm_csv"])
    page.get_by_text("arm.csv").first.wait_for(timeout=wait_ms(15_000))
    page.get_by_text("e = 2 (14 points)").first.wait_for(timeout=wait_ms(10_000))
    assert wait_for(lambda: scene_node(tab) is not None, 10)
    from_csv = SweepTable.read(files["arm_csv"])
    assert [r["e"] for r in from_csv.rows] == [r["e"] for r in arm.rows]
    k = 5
    click_point(app, tab, k)
    assert wait_for(lambda: tab.session.model == arm.model_of(k), 10)
    page.get_by_text(dims_line(arm.rows[k])).first.wait_for(timeout=wait_ms(10_000))

    # Not a sweep table: a model JSON, and a Parquet file without a sweep in its metadata.
    import pyarrow as pa
    import pyarrow.parquet as pq

    bad = tmp_path / "grasp.csv"
    bad.write_text(json.dumps(arm.base_model))
    upload(page, bad)
    page.get_by_text("grasp.csv: not a sweep table").first.wait_for(timeout=wait_ms(10_000))
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"e": [1, 2, 3]}), plain)
    upload(page, plain)
    page.get_by_text("no sweep in its metadata").first.wait_for(timeout=wait_ms(10_000))
    shot(page, "34_sweep_refused")
    # The loaded sweep and grasp stay.
    assert tab.sweep.table is not None and tab.session.model == arm.model_of(k)
    page.close()


def test_sweep_without_a_contact_parameter_is_a_chart(browser, app_server, sweeps):
    app, srv = app_server
    tables, files = sweeps
    load = tables["load"]
    page = open_tab(browser, srv.url)
    tab = tab_of(app)
    upload(page, files["load"])
    page.get_by_text("12 points").first.wait_for(timeout=wait_ms(15_000))
    assert wait_for(lambda: tab.session.model == load.base_model, 10)
    assert scene_node(tab) is None  # nothing to place on the object
    choose(page, "Colour by", "cost")
    page.get_by_text("cost against load.fz").first.wait_for(timeout=wait_ms(10_000))
    page.locator(".uplot").first.wait_for(timeout=wait_ms(10_000))
    scroll_to(page.locator(".uplot").first)
    shot(page, "35_sweep_chart")
    box = page.get_by_label("Point", exact=True)
    box.fill("7")
    box.press("Enter")
    assert wait_for(lambda: tab.sweep.point_in.value == 7, 10)
    page.get_by_role("button", name="Load point").click()
    assert wait_for(lambda: tab.session.model == load.model_of(7), 10)
    assert tab.session.model["load"]["wrench"][2] == pytest.approx(load.rows[7]["load.fz"])
    page.get_by_text("Loaded point 7").first.wait_for(timeout=wait_ms(10_000))
    page.close()


def test_colours_legend_and_refusals_without_a_browser(sweeps):
    """The colouring and the checks of an upload, on their own (frontend/sweep_table.py)."""
    from grasp_explorer.frontend.inputs import InputError
    from grasp_explorer.frontend.sweep_table import GREY, colour_columns, colouring, read_table, scale_colour

    tables, files = sweeps
    arm = tables["arm"]
    table = read_table(files["arm"].read_bytes(), "arm.parquet")
    cols = colour_columns(table, table.spec)
    assert "e" in cols and "graspable" in cols and "t_p.c1.fy" in cols
    assert not {"point", "error", "c2.x", "c2.nz"} & set(cols)
    rows = [dict(r) for r in arm.rows]
    rows[0].update({k: None for k in "tqhep"}, error="singular")  # a failed point is grey
    c = colouring(rows, "e")
    assert tuple(c.colours[0]) == GREY and "error: the point could not be decomposed (1 point)" in c.legend
    e = np.array([r["e"] for r in rows[1:]])
    assert {tuple(x) for x in c.colours[1:][e == 2]} == {scale_colour(0.0)}
    assert {tuple(x) for x in c.colours[1:][e == 3]} == {scale_colour(1.0)}
    fy = colouring(rows, "t_p.c1.fy")
    assert len({tuple(x) for x in fy.colours[1:]}) > 2 and "the 8 bins" in fy.legend
    for data, message in ((b"", "the file is empty"), (b"point,e\n0,1\n", "not a sweep table"),
                          (b"PAR1 not really", "not a sweep table"),
                          (json.dumps(arm.base_model).encode(), "not a sweep table")):
        with pytest.raises(InputError, match=message):
            read_table(data, "x")

"""Figures for papers, without a browser: the Share tab's SVG and PDF (grasp_explorer.frontend.figure_vector)
drawn from the scene's own primitives (grasp_explorer.frontend.scene.picture), framed on what is drawn,
with the legend of what is drawn only, and caption lines that never break inside a vector or between a
number and its unit.

* The SVG parses (xml.etree), has its labels and legend as <text>, no <script> and no event attribute, and
  a hostile model's names come out as the very text (escaped), never as markup.
* The PDF's structure: every xref offset points at its "N 0 obj", startxref at the xref, the trailer's
  /Size; with qpdf and pdftotext on the machine (Debian's qpdf and poppler-utils), qpdf --check passes and
  the text extracted has the labels, the legend and the hostile name.
* Legend entries iff drawn: each entry of the caption's legend is in the figure exactly when the picture
  draws that family (contact torques off and on; the load share off and on; the cones' states).
* Framing: the projected bounding box of the object, mechanism and arrows fills the scene box but the
  margin along its tighter axis, and stays inside it.
"""

from __future__ import annotations

import copy
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from grasp_explorer.frontend.export import caption
from grasp_explorer.frontend.inputs import InputError
from grasp_explorer.frontend.figure import FRAME_MARGIN, frame_camera, pieces, project, scene_box, wrap
from grasp_explorer.frontend.figure_vector import text_width, vector_figure
from grasp_explorer.frontend.scene import Arrows, scene_picture
from grasp_explorer.presets import read_preset

SVG_NS = "{http://www.w3.org/2000/svg}"
HOSTILE = '<b>&"x'
HOSTILE_TITLE = "<svg><script>__pwned=1</script></svg>"
SIZE = (1200, 700)


def figure_of(tab, size=SIZE, background="white"):
    """The tab's vector figure, the picture it draws and its caption (the fitted view's direction)."""
    v = tab.scene.fitted
    pic = scene_picture(tab.scene)
    pos, look, fov = frame_camera(pic.points(), v.position, v.target, v.up, scene_box(*size))
    cap = caption(tab.session, tab.view_state.arrows, dict(tab.view_state.labels))
    return vector_figure(pic, cap, size[0], size[1], (pos, look, v.up, fov), background), pic, cap


def show(tab, preset=None, arrows=frozenset({"t"}), y=None, z=None, model=None):
    if model is not None:
        tab.load_new_model(lambda: tab.session.load_model_dict(model))
    elif preset is not None and tab.session.preset != preset:
        tab._preset_chosen(preset)
    s = tab.session
    tab.view_state.arrows = Arrows(frozenset(arrows), "all", 1.0)
    s.y = np.zeros(s.y.size) if y is None else np.asarray(y, float)
    s.z = np.zeros(s.z.size) if z is None else np.asarray(z, float)
    tab.redraw_forces()


def svg_texts(data: bytes) -> list[str]:
    root = ET.fromstring(data)
    return ["".join(t.itertext()) for t in root.iter(f"{SVG_NS}text")]


def renamed(model, old: str, new: str):
    """``model`` with every string equal to ``old`` (a contact's name and its references) made ``new``."""
    if isinstance(model, dict):
        return {k: renamed(v, old, new) for k, v in model.items()}
    if isinstance(model, list):
        return [renamed(v, old, new) for v in model]
    return new if model == old else model


def test_svg_has_real_text_for_labels_and_legend_and_no_script(tab):
    show(tab, "bicchi_7_4_limb_and_chest", arrows={"t", "t_p"}, y=[1.0, 0.5, 0.0])
    fig, pic, cap = figure_of(tab)
    data = fig.svg()
    root = ET.fromstring(data)
    assert root.tag == f"{SVG_NS}svg" and root.get("width") == str(SIZE[0])
    texts = svg_texts(data)
    for label in ("c1", "c2", "c3", "chest (fixed)"):
        assert label in texts, label
    legend = [text for _, text in cap.drawn_only(pic.drawn()).legend]
    assert legend and all(any(entry.startswith(line) or line.startswith(entry[:12]) for line in texts) for entry in legend)
    # Nothing that runs: no script element, no event attribute, no reference to outside.
    tags = {el.tag for el in root.iter()}
    assert f"{SVG_NS}script" not in tags and f"{SVG_NS}foreignObject" not in tags
    for el in root.iter():
        assert not [a for a in el.attrib if a.lower().startswith("on") or "href" in a.lower()], el.attrib
    # Each arrow is one path, in the colour the scene drew it in.
    arrows = [el for el in root.iter(f"{SVG_NS}path") if "arrow" in (el.get("class") or "").split()]
    assert len(arrows) == len(pic.arrows)
    assert {el.get("fill") for el in arrows} == {"#%02x%02x%02x" % a.color for a in pic.arrows}


def test_hostile_names_are_text_in_the_svg_and_the_pdf(tab):
    model = renamed(copy.deepcopy(read_preset("bicchi_7_4_limb_and_chest")), "c1", HOSTILE)
    model["name"] = HOSTILE_TITLE
    show(tab, model=model, arrows={"t"})
    assert tab.session.system.name == HOSTILE_TITLE
    fig, _, _ = figure_of(tab)
    data = fig.svg()
    assert b"<script" not in data and b"<b>" not in data
    root = ET.fromstring(data)  # parses: every string escaped
    assert f"{SVG_NS}script" not in {el.tag for el in root.iter()}
    texts = svg_texts(data)
    assert HOSTILE in texts  # the contact's label, as text
    assert any(HOSTILE_TITLE in t for t in texts) or "".join(texts).find("<svg><script>") >= 0
    assert root.find(f"{SVG_NS}title").text == HOSTILE_TITLE
    pdf = fig.pdf()
    check_pdf_structure(pdf)
    if shutil.which("pdftotext"):
        text = pdf_text(pdf)
        assert HOSTILE in text and "<svg><script>" in text


def pdf_text(pdf: bytes) -> str:
    out = subprocess.run(["pdftotext", "-", "-"], input=pdf, capture_output=True, check=True, timeout=60)
    return out.stdout.decode("utf-8")


def check_pdf_structure(pdf: bytes) -> None:
    """The file's cross-reference table and trailer are right: each offset points at its object."""
    assert pdf.startswith(b"%PDF-1.4\n") and pdf.rstrip().endswith(b"%%EOF")
    start = int(re.search(rb"startxref\s+(\d+)\s+%%EOF\s*$", pdf).group(1))
    assert pdf[start:start + 4] == b"xref"
    head = re.match(rb"xref\s+0 (\d+)\s+", pdf[start:])
    count = int(head.group(1))
    rows = pdf[start + head.end():].split(b"\n")[:count]
    assert rows[0].startswith(b"0000000000 65535 f")
    for n, row in enumerate(rows[1:], start=1):
        offset = int(row[:10])
        assert pdf[offset:].startswith(f"{n} 0 obj".encode()), (n, pdf[offset:offset + 20])
    trailer = pdf[pdf.rindex(b"trailer"):]
    assert pdf.rindex(b"trailer") > start
    assert int(re.search(rb"/Size (\d+)", trailer).group(1)) == count
    assert count - 1 == len(re.findall(rb"(?m)^\d+ 0 obj", pdf))
    # Every stream's /Length is its length.
    for m in re.finditer(rb"/Length (\d+) /Filter /FlateDecode >>\nstream\n", pdf):
        end = m.end() + int(m.group(1))
        assert pdf[end:end + 10] == b"\nendstream"


def test_pdf_is_valid_and_its_text_extracts(tab, tmp_path):
    show(tab, "bicchi_7_4_limb_and_chest", arrows={"t", "t_p"}, y=[-3.0, 2.0, -3.0])
    fig, pic, cap = figure_of(tab)
    pdf = fig.pdf()
    check_pdf_structure(pdf)
    if shutil.which("qpdf"):
        (tmp_path / "figure.pdf").write_bytes(pdf)
        out = subprocess.run(["qpdf", "--check", str(tmp_path / "figure.pdf")], capture_output=True, timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
    if shutil.which("pdftotext"):
        text = pdf_text(pdf)
        for word in ("c1", "c2", "chest (fixed)", "Legend", "total force t", "load share t", "−G_K^R w", "N·mm"):
            assert word in text, word


def test_the_legend_lists_what_is_drawn_and_only_that(tab):
    """Each keyed legend entry is in the figure iff the picture draws that family."""
    cases = [("bicchi_7_4_limb_and_chest", {"t"}, None, [0.0, 0.0, 0.0]),
             ("bicchi_7_4_limb_and_chest", {"t", "t_p"}, None, [1.0, 0.0, 0.0]),
             ("bicchi_7_4_limb_and_chest", {"t", "P"}, [40.0, 30.0, 20.0], None),  # soft fingers' moments: torques
             ("two_arm_hug", {"t", "E"}, None, None)]
    saw_torques = {True: 0, False: 0}
    for preset, arrows, z, y in cases:
        show(tab, preset, arrows=arrows, y=y, z=z)
        fig, pic, cap = figure_of(tab)
        drawn = pic.drawn()
        texts = " ".join(fig.texts())
        assert len(cap.legend_keys) == len(cap.legend)
        for key, (_, text) in zip(cap.legend_keys, cap.legend):
            assert (text in texts) == (key in drawn), (preset, arrows, key, text)
        saw_torques["torque" in drawn] += 1
        assert ("contact torques" in texts) == any(a.key == "torque" for a in pic.arrows)
        assert ("load share" in texts) == ("t_p" in arrows)
    assert saw_torques[True] and saw_torques[False], saw_torques  # both cases met: the check can fail


@pytest.mark.parametrize("preset", ["bicchi_7_1_simple_gripper", "bicchi_7_4_limb_and_chest", "two_arm_hug",
                                    "prattichizzo_1996_case_4"])
def test_the_figure_is_framed_on_the_object_mechanism_and_arrows(tab, preset):
    show(tab, preset, arrows={"t", "t_p"})
    v = tab.scene.fitted
    pic = scene_picture(tab.scene)
    for size in ((1200, 700), (700, 900)):
        box = scene_box(*size)
        pos, look, fov = frame_camera(pic.points(), v.position, v.target, v.up, box)
        xy, ahead = project(pic.points(), pos, look, v.up, fov, box)
        assert ahead.all()
        lo, hi = xy.min(0), xy.max(0)
        fill = (hi - lo) / np.asarray(box, float)
        tol = 1e-6
        assert (lo >= -tol).all() and (hi <= np.asarray(box) + tol).all(), (lo, hi, box)
        assert fill.max() >= 1 - 2 * FRAME_MARGIN - 1e-3, fill  # fills the box but the margin on its tighter axis
        centre = 0.5 * (lo + hi) - 0.5 * np.asarray(box, float)
        assert np.abs(centre).max() <= 1e-3 * max(box), centre
        # The direction of view is the browser's.
        d0 = np.subtract(v.target, v.position)
        assert np.allclose(np.subtract(look, pos) / np.linalg.norm(np.subtract(look, pos)), d0 / np.linalg.norm(d0))


@pytest.mark.parametrize("text", ["y in the paper's basis = (−3 N, 2 N, −3 N)", "w force = (0, 1, 0) N",
                                  "w moment = (-100, 0, 0) N·mm", "y1 (c1.fy) = -0.5 N", "margin 0.25 rad, 3 mm"])
def test_captions_never_break_inside_a_vector_or_before_a_unit(text):
    unbreakable = ["(−3 N, 2 N, −3 N)", "(0, 1, 0) N", "(-100, 0, 0) N·mm", "-0.5 N", "0.25 rad,", "3 mm"]
    full = text_width(text, 20)
    for width in np.linspace(10, full + 10, 60):
        lines = wrap(lambda t: text_width(t, 20), text, width)
        assert " ".join(lines) == text
        for piece in unbreakable:
            if piece in text:
                assert any(piece in line for line in lines), (width, lines)
        for line in lines:
            assert line.count("(") == line.count(")"), lines
    assert pieces("a (b c) = ddd") == ["a", "(b c)", "=", "ddd"] and pieces("dims: t=3 q=2") == ["dims:", "t=3", "q=2"]
    assert pieces("t = t_p + P z") == ["t", "=", "t_p", "+", "P z"]  # no one-letter last line


def test_the_share_tab_saves_svg_and_pdf(tab):
    show(tab, "bicchi_7_1_simple_gripper", arrows={"t", "t_p"}, y=[1.0])
    v = tab.scene.fitted
    cam = tab.client.camera
    cam.position, cam.look_at, cam.up_direction = tuple(v.position), tuple(v.target), tuple(v.up)
    cam.wxyz = (1.0, 0.0, 0.0, 0.0)
    sent = []
    tab.client.send_file_download = lambda name, data, **kw: sent.append((name, data))
    try:
        for fmt, check, text in (("SVG", lambda b: ET.fromstring(b), "slide"), ("PDF", check_pdf_structure, "paper")):
            tab.share.format.value, tab.share.text_size.value = fmt, text
            tab.share.width.value, tab.share.height.value = 960, 600
            tab.share.save_figure()
            name, data = sent[-1]
            assert name == f"bicchi_7_1_simple_gripper_960x600_white.{fmt.lower()}"
            check(data)
            assert "Saved" in tab.share.figure_md.content
        tab.share.format.value = "GIF"
        with pytest.raises(InputError, match="Format"):
            tab.share.save_figure()
    finally:
        del tab.client.send_file_download
        tab.share.format.value, tab.share.text_size.value = "PNG", "slide"


def test_the_cli_writes_a_figure_without_a_browser(tmp_path, capsys):
    """``grasp-explorer figure``: the Share tab's vector figure from a preset, as SVG or PDF by the suffix."""
    from grasp_explorer.cli import main

    svg, pdf = tmp_path / "hand.svg", tmp_path / "hand.pdf"
    args = ["--preset", "bicchi_7_2_two_joint_hand", "--y=-0.3,0", "--basis", "paper", "--arrows", "t,t_p"]
    assert main(["figure", *args, "-o", str(svg)]) == 0
    assert main(["figure", *args, "--size", "800x500", "--text", "slide", "-o", str(pdf)]) == 0
    assert f"{svg}: SVG, 1000x640 px" in capsys.readouterr().out
    root = ET.fromstring(svg.read_bytes())
    assert root.get("width") == "1000" and root.get("height") == "640"
    texts = svg_texts(svg.read_bytes())
    assert {"c1", "c2", "c3"} <= set(texts) and any("load share" in t for t in texts)
    # y in the paper's basis, its vector whole on one line.
    assert any(re.search(r"\([−-]0\.3 N, 0 N\)", t) for t in texts), [t for t in texts if "N" in t]
    check_pdf_structure(pdf.read_bytes())
    assert b"/MediaBox [0 0 600 375]" in pdf.read_bytes()  # 800 × 500 px at 0.75 pt


@pytest.mark.parametrize("args, field", [
    (["--preset", "bicchi_7_2_two_joint_hand", "-o", "x.png"], "format"),
    (["--preset", "bicchi_7_2_two_joint_hand", "--size", "10x10", "-o", "x.svg"], "size"),
    (["--preset", "bicchi_7_2_two_joint_hand", "--size", "big", "-o", "x.svg"], "size"),
    (["--preset", "no_such_preset", "-o", "x.svg"], "preset"),
    (["--preset", "bicchi_7_2_two_joint_hand", "--y", "1,2,3", "-o", "x.svg"], "y"),
])
def test_the_cli_refuses_bad_figure_options_naming_the_field(tmp_path, capsys, monkeypatch, args, field):
    from grasp_explorer.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["figure", *args]) == 2
    assert re.match(rf"error: {field}\b", capsys.readouterr().err)
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def rest():
    """The REST API alone, served on loopback (its heavy requests in worker processes)."""
    import httpx

    from grasp_explorer.main import build_app
    from support import LiveServer

    with LiveServer(build_app(explorer=False)) as srv, httpx.Client(base_url=srv.url, timeout=60) as c:
        yield c


def test_rest_answers_the_figure_with_its_media_type(rest):
    body = {"preset": "bicchi_7_4_limb_and_chest", "y": [1, 0.5, 0],
            "options": {"arrows": ["t", "t_p"], "width": 900, "height": 600}}
    for fmt, media in (("svg", "image/svg+xml"), ("pdf", "application/pdf")):
        r = rest.post("/api/export/figure", json={**body, "options": {**body["options"], "format": fmt}})
        assert r.status_code == 200, r.text[:300]
        assert r.headers["content-type"] == media
        assert r.headers["content-disposition"] == f'attachment; filename="bicchi_7_4_limb_and_chest_900x600.{fmt}"'
        if fmt == "svg":
            texts = svg_texts(r.content)
            assert {"c1", "c2", "c3"} <= set(texts) and any("load share" in t for t in texts)
        else:
            check_pdf_structure(r.content)


@pytest.mark.parametrize("body, loc", [
    ({}, ["body"]),
    ({"preset": "no_such_preset"}, ["body", "preset"]),
    ({"preset": "bicchi_7_4_limb_and_chest", "options": {"format": "png"}}, ["body", "options", "format"]),
    ({"preset": "bicchi_7_4_limb_and_chest", "options": {"width": 5000}}, ["body", "options", "width"]),
    ({"preset": "bicchi_7_4_limb_and_chest", "options": {"transient": True}}, ["body", "options", "transient"]),
    ({"preset": "bicchi_7_4_limb_and_chest", "y": [1, 2]}, ["body", "y"]),
])
def test_rest_refuses_a_bad_figure_request_naming_the_field(rest, body, loc):
    r = rest.post("/api/export/figure", json=body)
    assert r.status_code == 422, r.text[:300]
    assert loc in [p["loc"] for p in r.json()["detail"]], r.json()


def test_behind_the_object_is_decided_along_the_ray_and_in_chunks():
    """A point is behind the object's front surface iff a front triangle covers it and is nearer; a mesh
    of many faces gives the same answer in chunks."""
    from grasp_explorer.frontend.figure_marks import _behind

    tri = np.array([[[0, 0, 5.0], [10, 0, 5.0], [0, 10, 5.0]]])  # one front triangle at depth 5
    q = np.array([[1.0, 1.0], [1.0, 1.0], [9.0, 9.0]])
    assert _behind(q, np.array([6.0, 4.0, 6.0]), tri).tolist() == [True, False, False]
    rng = np.random.default_rng(1)
    many = np.concatenate([rng.uniform(0, 100, (3000, 3, 2)), rng.uniform(1, 10, (3000, 3, 1))], axis=2)
    pts, d = rng.uniform(0, 100, (900, 2)), rng.uniform(1, 10, 900)
    whole = np.concatenate([_behind(pts[i:i + 1], d[i:i + 1], many) for i in range(len(pts))])
    assert (_behind(pts, d, many) == whole).all() and whole.any() and not whole.all()

"""Where a click on a robot model puts a contact (frontend/robot_picking.py), without the explorer: the
link whose posed mesh is nearest a point (against a second path through world-posed meshes and trimesh's
own proximity query), ties decided by the URDF's order within a stated tolerance, far points, a ray on a
link, and the object's nearest surface point with its inward normal (sphere: on the sphere to the
mesh's own faceting, normal radial; box: a face's, an edge's and a corner's)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from grasp_explorer.engine.linalg import first_minimum
from grasp_explorer.frontend import robot_picking as rp
from grasp_explorer.frontend.geometry import shape_mesh
from grasp_explorer.presets import preset_path

SPHERE = "allegro_fingertip_sphere"


@pytest.fixture(scope="module")
def sphere_doc() -> dict:
    return json.loads(preset_path(SPHERE).read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def posed(sphere_doc):
    return rp.pose_document(sphere_doc)


def brute_nearest(posed, point) -> str:
    """The rule, by the book: every link measured, the first within the tolerance of the least."""
    d = rp.link_distances(posed, point)
    names = list(d)
    return names[first_minimum(np.array([d[n] for n in names]), rp.TIE * rp.robot_size(posed))]


def test_each_preset_contact_is_nearest_its_own_link(sphere_doc, posed):
    # The preset's fingertips touch the sphere (gaps under 0.05 mm); every other link is at least 1.5 mm off.
    for c in sphere_doc["contacts"]:
        d = rp.link_distances(posed, c["position"])
        others = sorted(v for k, v in d.items() if k != c["link"])
        assert d[c["link"]] < 0.05 < 1.5 < others[0], (c["name"], d[c["link"]], others[0])
        assert rp.nearest_link(posed, c["position"]) == c["link"]


def test_distances_agree_with_trimesh_on_meshes_posed_in_the_world(posed):
    """The link-frame path against a second one: each mesh moved into the world, trimesh's own query."""
    world = rp.posed_link_meshes(posed)
    assert list(world) == [link for link in posed.tree.links if link in world] and len(world) == 21
    size = rp.robot_size(posed)
    rng = np.random.default_rng(25)
    lo, hi = np.min([m.bounds[0] for m in world.values()], 0), np.max([m.bounds[1] for m in world.values()], 0)
    for p in rng.uniform(lo - 0.2 * size, hi + 0.2 * size, size=(6, 3)):
        mine = rp.link_distances(posed, p)
        for link, mesh in world.items():
            _c, ref, _f = trimesh.proximity.closest_point(mesh, p[None, :])
            assert abs(mine[link] - ref[0]) <= 1e-9 * size, (link, mine[link], ref[0])


def test_the_pruned_search_is_the_rule_everywhere_and_far_away(posed):
    """nearest_link skips links whose bounding box is too far: it still gives what measuring every link
    gives, near the hand, around it and at 1000 robot sizes."""
    size = rp.robot_size(posed)
    centre = np.mean([T[:3, 3] for T in posed.poses.values()], axis=0)
    rng = np.random.default_rng(7)
    points = [centre + size * rng.uniform(-0.6, 0.6, 3) for _ in range(15)]
    points += [centre + 1000.0 * size * v / np.linalg.norm(v) for v in rng.normal(size=(4, 3))]
    for p in points:
        assert rp.nearest_link(posed, p) == brute_nearest(posed, p)


def test_the_fingertip_links_win_near_the_sphere(sphere_doc, posed):
    """A point on the sphere just outside the index (thumb) contact picks the index (thumb) tip."""
    c = np.asarray(sphere_doc["object"]["center"], float)
    r = sphere_doc["object"]["shape"]["radius"]
    for name, link in (("index", "link_3.0_tip"), ("thumb", "link_15.0_tip")):
        p = np.asarray(next(x for x in sphere_doc["contacts"] if x["name"] == name)["position"], float)
        on_sphere = c + r * (p - c) / np.linalg.norm(p - c)
        moved = on_sphere + 2.0 * np.cross(p - c, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(p - c, [0, 0, 1]))
        assert rp.nearest_link(posed, on_sphere) == link
        assert rp.nearest_link(posed, moved) == link


def two_boxes(first: str, second: str, gap_b: float = 0.0) -> dict:
    """A robot of two equal boxes mirrored about the y-z plane (``second``'s box ``gap_b`` m farther out),
    the links listed in the URDF as ``first``, ``second``."""
    xml = f"""<robot name="pair">
      <link name="base"/>
      <link name="{first}"><visual><origin xyz="{-0.05 if first == 'a' else 0.05 + gap_b} 0 0"/>
        <geometry><box size="0.02 0.02 0.02"/></geometry></visual></link>
      <link name="{second}"><visual><origin xyz="{0.05 + gap_b if first == 'a' else -0.05} 0 0"/>
        <geometry><box size="0.02 0.02 0.02"/></geometry></visual></link>
      <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="jb" type="revolute"><parent link="base"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    </robot>"""
    return {"version": 1, "name": "pair", "units": {"length": "mm", "force": "N"},
            "robot": {"urdf_xml": xml, "stiffness": {"default": 100.0}},
            "object": {"shape": {"type": "sphere", "radius": 10.0}, "center": [0.0, 0.0, 100.0]}}


@pytest.mark.parametrize("order", [("a", "b"), ("b", "a")])
def test_a_tie_goes_to_the_link_first_in_the_urdf(order):
    """Box a at x = -50 mm, box b at x = +50 mm: on the plane between them, near or 1000 sizes away, the
    link listed first wins; a difference well above the tolerance decides by distance."""
    posed = rp.pose_document(two_boxes(*order))
    size = rp.robot_size(posed)
    for p in ([0.0, 0.0, 0.0], [0.0, 3.0, -7.0], [0.0, 1e3 * size, 0.0]):
        d = rp.link_distances(posed, p)
        assert abs(d["a"] - d["b"]) <= 1e-12 * max(d.values())  # a tie up to rounding
        assert rp.nearest_link(posed, p) == order[0]
    assert rp.nearest_link(posed, [1e-3 * size, 0.0, 0.0]) == "b"
    assert rp.nearest_link(posed, [-1e-3 * size, 0.0, 0.0]) == "a"


def test_within_the_tolerance_is_a_tie_beyond_it_is_not():
    """b's box a little farther out than a's: by less than TIE × size it still ties (the first listed,
    b, wins); by ten times that, a wins."""
    base = rp.robot_size(rp.pose_document(two_boxes("b", "a")))
    small = 0.1 * rp.TIE * base / 1000.0  # metres: the URDF's unit; the model is in mm
    assert rp.nearest_link(rp.pose_document(two_boxes("b", "a", gap_b=small)), [0.0, 0.0, 0.0]) == "b"
    big = 10.0 * rp.TIE * base / 1000.0
    assert rp.nearest_link(rp.pose_document(two_boxes("b", "a", gap_b=big)), [0.0, 0.0, 0.0]) == "a"


def test_a_robot_without_visuals_is_measured_from_its_link_frames():
    doc = two_boxes("a", "b")
    doc["robot"]["urdf_xml"] = doc["robot"]["urdf_xml"].replace("<geometry><box size=\"0.02 0.02 0.02\"/></geometry>", "")
    doc["robot"]["urdf_xml"] = doc["robot"]["urdf_xml"].replace("<visual>", "").replace("</visual>", "")
    doc["robot"]["urdf_xml"] = doc["robot"]["urdf_xml"].replace('<origin xyz="-0.05 0 0"/>', "").replace(
        '<origin xyz="0.05 0 0"/>', "")
    posed = rp.pose_document(doc)
    assert rp.link_meshes(posed) == {}
    assert rp.nearest_link(posed, [1.0, 2.0, 3.0]) == "base"  # all three frames at the origin: the first link


def test_bad_points_are_refused(posed):
    for bad in ([np.nan, 0, 0], [0, 0], [np.inf, 1, 1]):
        with pytest.raises(ValueError, match="three finite numbers"):
            rp.nearest_link(posed, bad)
        with pytest.raises(ValueError, match="three finite numbers"):
            rp.nearest_object_point(trimesh.creation.box(), bad)


def test_a_ray_meets_the_link_it_is_cast_at(posed):
    world = rp.posed_link_meshes(posed)
    mesh = world["link_7.0_tip"]
    k = int(np.argmax(mesh.area_faces))
    target = mesh.triangles_center[k]
    origin = target + 300.0 * mesh.face_normals[k]
    hit = rp.pick_link(posed, "link_7.0_tip", origin, -mesh.face_normals[k])
    size = rp.robot_size(posed)
    assert hit is not None and np.linalg.norm(hit - origin) <= np.linalg.norm(target - origin) + 1e-9 * size
    _c, d, _f = trimesh.proximity.closest_point(mesh, hit[None, :])
    assert d[0] <= 1e-9 * size  # on the link's surface
    # Cast away from the link: no hit; link_ray_point then takes the ray's point nearest the link.
    assert rp.pick_link(posed, "link_7.0_tip", origin, mesh.face_normals[k]) is None
    away = rp.link_ray_point(posed, "link_7.0_tip", origin, -mesh.face_normals[k] + [0.0, 0.0, 5.0])
    assert np.all(np.isfinite(away))


def sphere_bounds(mesh: trimesh.Trimesh, c: np.ndarray, r: float) -> tuple[float, float]:
    """How far inside the sphere a faceted point may be (the least face-plane distance from the centre),
    and the largest angle between a face's normal and the radius to its points (the faceting's)."""
    inner = float(np.min(np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles[:, 0] - c)))
    radial = (mesh.triangles - c) / np.linalg.norm(mesh.triangles - c, axis=2, keepdims=True)
    cos = np.einsum("ij,ikj->ik", mesh.face_normals, radial)
    return inner, float(np.arccos(np.clip(cos.min(), -1.0, 1.0)))


def test_the_nearest_object_point_of_a_sphere(sphere_doc):
    """Outside, inside, near a vertex: the point is on the mesh, r from the centre to the faceting, and
    the normal points to the centre to the faceting's angle; it is trimesh's nearest point."""
    obj = sphere_doc["object"]
    c, r = np.asarray(obj["center"], float), float(obj["shape"]["radius"])
    mesh = shape_mesh(obj, np.zeros((0, 3)))  # centred on the object's centre
    inner, angle = sphere_bounds(mesh, c, r)
    assert 0.99 * r < inner < r and 0.0 < angle < 0.2  # icosphere(3): about 0.1 % and 3°
    rng = np.random.default_rng(3)
    points = [c + s * r * v / np.linalg.norm(v) for v, s in zip(rng.normal(size=(12, 3)), rng.uniform(0.3, 3.0, 12))]
    points.append(c + 1.5 * (mesh.vertices[0] - c))  # a vertex's own direction: its five faces tie there
    for q in points:
        p, n = rp.nearest_object_point(mesh, q)
        assert inner - 1e-9 * r <= np.linalg.norm(p - c) <= r + 1e-9 * r
        assert abs(np.linalg.norm(n) - 1.0) < 1e-12
        radial = (c - p) / np.linalg.norm(c - p)
        assert n @ radial >= np.cos(angle) - 1e-12
        _c, ref, _f = trimesh.proximity.closest_point(mesh, q[None, :])
        assert abs(np.linalg.norm(p - q) - ref[0]) <= 1e-9 * r
    # At the vertex the normal is between its faces: radial to the centre within the faceting's angle / 2.
    p, n = rp.nearest_object_point(mesh, points[-1])
    np.testing.assert_allclose(p, mesh.vertices[0], atol=1e-9 * r)
    assert n @ (c - p) / np.linalg.norm(c - p) >= np.cos(0.5 * angle)


def test_the_nearest_object_point_of_a_box_face_edge_and_corner():
    box = trimesh.creation.box(extents=[20.0, 40.0, 60.0])  # half sizes 10, 20, 30
    p, n = rp.nearest_object_point(box, [25.0, 3.0, -4.0])  # beyond the +x face
    np.testing.assert_allclose(p, [10.0, 3.0, -4.0], atol=1e-9 * 60)
    np.testing.assert_allclose(n, [-1.0, 0.0, 0.0], atol=1e-12)
    p, n = rp.nearest_object_point(box, [9.0, 3.0, -4.0])  # inside, nearest the +x face
    np.testing.assert_allclose(p, [10.0, 3.0, -4.0], atol=1e-9 * 60)
    np.testing.assert_allclose(n, [-1.0, 0.0, 0.0], atol=1e-12)
    p, n = rp.nearest_object_point(box, [15.0, 27.0, 5.0])  # beyond the edge x = 10, y = 20
    np.testing.assert_allclose(p, [10.0, 20.0, 5.0], atol=1e-9 * 60)
    np.testing.assert_allclose(n, -np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0), atol=1e-12)
    # A corner: its three faces (cut into one or two triangles there) count once each.
    for corner in np.array([[1, 1, 1], [-1, 1, -1], [1, -1, -1], [-1, -1, 1]], float):
        p, n = rp.nearest_object_point(box, corner * [15.0, 25.0, 35.0])
        np.testing.assert_allclose(p, corner * [10.0, 20.0, 30.0], atol=1e-9 * 60)
        np.testing.assert_allclose(n, -corner / np.sqrt(3.0), atol=1e-12)

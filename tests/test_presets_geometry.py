"""Geometric consistency of the shipped presets (``models/*.json``).

For every preset whose object has a box, sphere, cylinder or convex-hull shape:

* every contact lies on the object's surface (distance < ``SURFACE_TOL``);
* every contact normal is the *inward* surface normal there (within
  ``ANGLE_TOL``; on an edge or vertex any adjacent face's normal is accepted);
* no revolute joint origin is strictly inside the object (a prismatic joint's
  origin is irrelevant, see ``grasp_explorer.engine.model.Joint``).

For every preset: a non-empty ``source`` and ``lesson``, and ``load_model`` +
``decompose`` succeed with ``e + p == h`` (E and P split ker G, eq. 31).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from grasp_explorer.engine import decompose, load_model

MODELS = Path(__file__).resolve().parents[1] / "models"
PRESETS = sorted(MODELS.glob("*.json"))
SHAPES = ("box", "sphere", "cylinder", "convex_hull")

#: mm: how far a contact may be from the surface.
SURFACE_TOL = 0.5
#: degrees: how far a contact normal may be from the inward surface normal.
ANGLE_TOL = 2.0
#: mm: a joint origin counts as inside only if it is deeper than this (origins on a face are allowed).
INSIDE_TOL = 1e-6


def _load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


class Solid:
    """A convex solid given by its surface features.

    ``features(p)`` returns ``(distance, inward_normal)`` for every surface
    feature (face, cap, lateral surface): the distance from ``p`` to that
    feature and the inward unit normal of the surface there.  ``depth(p)`` is
    how far ``p`` is inside the solid (negative outside).
    """

    def features(self, p: np.ndarray) -> list[tuple[float, np.ndarray]]:
        raise NotImplementedError

    def depth(self, p: np.ndarray) -> float:
        raise NotImplementedError


class Box(Solid):
    def __init__(self, size, center):
        self.half = 0.5 * np.asarray(size, dtype=float)
        self.center = np.asarray(center, dtype=float)

    def features(self, p):
        local = p - self.center
        out = []
        for axis in range(3):
            for sign in (1.0, -1.0):
                # distance from p to the face rectangle {x_axis = sign * half, |x_other| <= half}
                gap = local.copy()
                gap[axis] = local[axis] - sign * self.half[axis]
                for other in range(3):
                    if other != axis:
                        gap[other] = max(abs(local[other]) - self.half[other], 0.0)
                n = np.zeros(3)
                n[axis] = -sign
                out.append((float(np.linalg.norm(gap)), n))
        return out

    def depth(self, p):
        return float(np.min(self.half - np.abs(p - self.center)))


class Sphere(Solid):
    def __init__(self, radius, center):
        self.radius = float(radius)
        self.center = np.asarray(center, dtype=float)

    def features(self, p):
        r = p - self.center
        norm = float(np.linalg.norm(r))
        n = -r / norm if norm > 0 else np.zeros(3)
        return [(abs(norm - self.radius), n)]

    def depth(self, p):
        return self.radius - float(np.linalg.norm(p - self.center))


class Cylinder(Solid):
    def __init__(self, radius, height, axis, center):
        self.radius = float(radius)
        self.half = 0.5 * float(height)
        self.axis = _unit(axis)
        self.center = np.asarray(center, dtype=float)

    def _split(self, p):
        local = p - self.center
        a = float(local @ self.axis)
        radial = local - a * self.axis
        return a, radial, float(np.linalg.norm(radial))

    def features(self, p):
        a, radial, rho = self._split(p)
        out = []
        # lateral surface: the normal points to the axis
        lateral = np.hypot(rho - self.radius, max(abs(a) - self.half, 0.0))
        out.append((float(lateral), -radial / rho if rho > 0 else np.zeros(3)))
        # the two caps (discs of the cylinder's radius)
        for sign in (1.0, -1.0):
            cap = np.hypot(a - sign * self.half, max(rho - self.radius, 0.0))
            out.append((float(cap), -sign * self.axis))
        return out

    def depth(self, p):
        a, _, rho = self._split(p)
        return min(self.radius - rho, self.half - abs(a))


class Hull(Solid):
    """A convex hull of points (base frame); facets from ``scipy.spatial.ConvexHull``."""

    def __init__(self, points):
        hull = ConvexHull(np.asarray(points, dtype=float))
        # rows (n, d) with n the outward unit normal: n.x + d <= 0 inside
        self.normals = hull.equations[:, :3]
        self.offsets = hull.equations[:, 3]

    def features(self, p):
        signed = self.normals @ p + self.offsets
        outside = float(np.max(signed))
        # Distance to the supporting plane of each facet; a point near the
        # surface lies on a facet whose plane is within the tolerance.  The
        # check below also requires |max signed| small, so points far from
        # the hull (but near some facet plane) are not accepted.
        return [(max(abs(float(s)), abs(outside)), -n) for s, n in zip(signed, self.normals)]

    def depth(self, p):
        return -float(np.max(self.normals @ p + self.offsets))


def _solid(model: dict) -> Solid:
    obj = model["object"]
    shape = obj["shape"]
    center = obj.get("center", [0.0, 0.0, 0.0])
    kind = shape["type"]
    if kind == "box":
        return Box(shape["size"], center)
    if kind == "sphere":
        return Sphere(shape["radius"], center)
    if kind == "cylinder":
        return Cylinder(shape["radius"], shape["height"], shape.get("axis", [0.0, 0.0, 1.0]), center)
    if kind == "convex_hull":
        return Hull(shape["points"])  # points are in the base frame; center is not added
    raise AssertionError(f"unexpected shape {kind}")


def _has_shape(path: Path) -> bool:
    shape = (_load(path).get("object") or {}).get("shape") or {}
    return shape.get("type") in SHAPES


SHAPED = [p for p in PRESETS if _has_shape(p)]


def _ids(paths):
    return [p.name for p in paths]


def test_presets_found():
    names = {p.name for p in SHAPED}
    assert {"kerr_roth_7_5.json", "three_finger_power_grasp.json", "two_arm_hug.json"} <= names
    assert {p.name for p in PRESETS if p.name.startswith("bicchi_7_")} <= names


@pytest.mark.parametrize("path", SHAPED, ids=_ids(SHAPED))
def test_contacts_on_surface(path):
    model = _load(path)
    solid = _solid(model)
    bad = []
    for c in model["contacts"]:
        p = np.asarray(c["position"], dtype=float)
        dist = min(d for d, _ in solid.features(p))
        if dist >= SURFACE_TOL:
            bad.append(f"{c['name']} at {c['position']} is {dist:.3g} mm from the surface")
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("path", SHAPED, ids=_ids(SHAPED))
def test_contact_normals_inward(path):
    model = _load(path)
    solid = _solid(model)
    bad = []
    for c in model["contacts"]:
        p = np.asarray(c["position"], dtype=float)
        n = _unit(c["normal"])
        feats = solid.features(p)
        near = [m for d, m in feats if d < SURFACE_TOL] or [min(feats, key=lambda f: f[0])[1]]
        angles = [np.degrees(np.arccos(np.clip(float(n @ m), -1.0, 1.0))) for m in near]
        if min(angles) > ANGLE_TOL:
            bad.append(f"{c['name']}: normal {c['normal']} is {min(angles):.3g} deg from the inward surface normal "
                       f"{np.round(near[int(np.argmin(angles))], 4).tolist()}")
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("path", SHAPED, ids=_ids(SHAPED))
def test_joint_origins_outside(path):
    model = _load(path)
    solid = _solid(model)
    bad = []
    for j in model.get("joints", []):
        if j.get("type", "revolute") != "revolute":
            continue
        depth = solid.depth(np.asarray(j.get("origin", [0.0, 0.0, 0.0]), dtype=float))
        if depth > INSIDE_TOL:
            bad.append(f"{j['name']} origin {j.get('origin')} is {depth:.3g} mm inside the object")
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("path", PRESETS, ids=_ids(PRESETS))
def test_source_and_lesson(path):
    model = _load(path)
    assert (model.get("source") or "").strip(), "empty source"
    assert (model.get("lesson") or "").strip(), "empty lesson"


@pytest.mark.parametrize("path", PRESETS, ids=_ids(PRESETS))
def test_decomposition_splits_ker_G(path):
    dec = decompose(load_model(path))
    dims = dec.dims
    assert dims["e"] + dims["p"] == dims["h"], dims


def test_kerr_roth_dims():
    dims = decompose(load_model(MODELS / "kerr_roth_7_5.json")).dims
    assert (dims["h"], dims["e"], dims["p"]) == (2, 1, 1)

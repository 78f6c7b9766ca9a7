"""Parameter sweeps: how the decomposition changes across a family of grasps.

A sweep (JSON, see :class:`Sweep` and the README) names a base model and up to
six parameters to vary — a contact's position along a path or over the
object's surface, joints' stiffness, friction coefficients, a load component —
sampled on a grid (every combination) or at random, and the outputs to record
at every point: the dimensions ``t q h e p``, the properties of Definition 1,
the load share ``t_p``, quality indices (σ_min(G), isotropy, Ferrari–Canny ε)
and the §6 optimum (feasibility, cost, least friction margin).

This module is pure numpy (+ pydantic): :func:`plan` validates a sweep against
its base model and lists its points; :func:`evaluate` computes the rows of a
range of points, building the matrices of the whole range at once and
decomposing them with the batched path of :mod:`grasp_explorer.engine.batch` (the
§6 optimum and Ferrari–Canny need one system per point and take the
one-at-a-time path); :func:`apply_point` turns a row back into a model (to
load that grasp).  Running the points on a Dask cluster is
:mod:`grasp_explorer.sweeps`' job.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal, NamedTuple, Optional, Sequence, Union, get_args

import numpy as np
from pydantic import Field, model_validator

from .batch import batch_matrices, decompose_batch
from .contacts import has_friction
from .decomposition import decompose
from .errors import ModelError, PhysicsError, error_text
from .model import MAX_MAGNITUDE, MIN_POSITIVE, Finite, Name, Vec3, _Strict
from .robot import FLOATING_JOINTS
from .system import System, load_model

#: Most points one sweep may have (rows of its table).
MAX_POINTS = 1_000_000
OutputName = Literal["dims", "properties", "t_p", "quality", "optimal"]
#: The outputs a sweep may record, in table order.
OUTPUTS: tuple[str, ...] = get_args(OutputName)
WrenchComponent = Literal["fx", "fy", "fz", "mx", "my", "mz"]
#: The components of a load (a planar model's: :data:`PLANAR_COMPONENTS`).
WRENCH_COMPONENTS: tuple[str, ...] = get_args(WrenchComponent)
PLANAR_COMPONENTS = ("fx", "fy", "mz")
#: The parameter kinds that place a contact (its position and normal columns).
CONTACT_KINDS = ("contact_path", "contact_surface")


def _exactly_one(obj, first: str, second: str):
    """A validator's check: exactly one of the fields ``first`` and ``second`` of ``obj`` is given."""
    if (getattr(obj, first) is None) == (getattr(obj, second) is None):
        raise ValueError(f"give exactly one of '{first}' and '{second}'")
    return obj


class Range(_Strict):
    """Evenly spaced (grid) or uniformly drawn (random) values in [min, max]; ``log``: in log space."""

    min: Finite
    max: Finite
    scale: Literal["linear", "log"] = "linear"

    @model_validator(mode="after")
    def _ordered(self):
        if self.max < self.min:
            raise ValueError("max must be >= min")
        if self.scale == "log" and self.min <= 0:
            raise ValueError("a log range needs min > 0")
        return self


class _Valued(_Strict):
    """A scalar parameter: either explicit ``values`` or a ``range``."""

    values: Optional[Annotated[list[Finite], Field(min_length=1, max_length=10_000)]] = None
    range: Optional[Range] = None

    @model_validator(mode="after")
    def _one_of(self):
        return _exactly_one(self, "values", "range")


class ContactPath(_Strict):
    """Contact ``contact`` moved along the polyline ``points`` (by arc length); its normal stays,
    or is ``normal`` if given."""

    kind: Literal["contact_path"]
    contact: Name
    points: Annotated[list[Vec3], Field(min_length=2, max_length=1000)]
    normal: Optional[Vec3] = None


class ContactSurface(_Strict):
    """Contact ``contact`` placed over the object's surface (box, sphere, cylinder or convex hull),
    with the inward surface normal."""

    kind: Literal["contact_surface"]
    contact: Name


class JointStiffness(_Valued):
    """The stiffness k_p of ``joints`` (all set to the same value)."""

    kind: Literal["joint_stiffness"]
    joints: Annotated[list[Name], Field(min_length=1, max_length=200)]


class RobotJoint(_Valued):
    """A robot model's URDF joint value (rad, or m for a prismatic joint) in ``robot.configuration``:
    the robot is reposed and its contacts move with their links (:func:`~.robot.repose`), the object
    stays.  Every point is a new posed system, so such a sweep takes the one-at-a-time path."""

    kind: Literal["robot_joint"]
    joint: Name


class Friction(_Valued):
    """The friction coefficient of ``contacts`` (default: every contact with friction)."""

    kind: Literal["friction"]
    contacts: Optional[Annotated[list[Name], Field(min_length=1, max_length=1000)]] = None


class LoadComponent(_Valued):
    """One component of the external wrench (planar models: fx, fy, mz)."""

    kind: Literal["load"]
    component: WrenchComponent


Parameter = Annotated[Union[ContactPath, ContactSurface, JointStiffness, Friction, LoadComponent, RobotJoint],
                      Field(discriminator="kind")]


class Sampling(_Strict):
    """``grid``: ``points`` settings per parameter and every combination; ``random``: ``samples``
    points, each parameter drawn independently (seeded)."""

    method: Literal["grid", "random"] = "grid"
    points: Annotated[int, Field(ge=1, le=100_000)] = 10
    samples: Annotated[int, Field(ge=1, le=MAX_POINTS)] = 100
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0


class OptimizeSettings(_Strict):
    """How the "optimal" output is computed (see :func:`grasp_explorer.engine.optimize.optimize`)."""

    objective: Literal["torque", "min_squeeze", "max_margin"] = "torque"
    cone: Literal["pyramid", "exact"] = "pyramid"
    facets: Annotated[int, Field(ge=3, le=64)] = 8
    f_min: Annotated[float, Field(ge=0, le=1e12, allow_inf_nan=False)] = 0.0


class Base(_Strict):
    """The base model: a preset id or a model (version 1)."""

    preset: Optional[Name] = None
    model: Optional[dict[str, Any]] = None

    @model_validator(mode="after")
    def _one_of(self):
        return _exactly_one(self, "preset", "model")


class Sweep(_Strict):
    version: Literal[1] = 1
    name: Name = "sweep"
    base: Base
    parameters: Annotated[list[Parameter], Field(min_length=1, max_length=6)]
    sampling: Sampling = Field(default_factory=Sampling)
    outputs: Annotated[list[OutputName], Field(min_length=1)] = Field(
        default_factory=lambda: ["dims", "properties", "t_p"])
    optimize: OptimizeSettings = Field(default_factory=OptimizeSettings)


def parse_sweep(source: Union[dict, Sweep]) -> Sweep:
    """Validate a sweep file's content; :class:`ModelError` lists every problem with its field.

    A sweep is a family of Bicchi systems (§3) that differ in a few parameters.

    >>> parse_sweep({"base": {"preset": "bicchi_7_1_simple_gripper"},
    ...              "parameters": [{"kind": "load", "component": "fy", "values": [0.0, 1.0]}]}).outputs
    ['dims', 'properties', 't_p']
    """
    if isinstance(source, Sweep):
        return source
    from pydantic import ValidationError

    try:
        return Sweep.model_validate(source)
    except ValidationError as exc:
        raise ModelError.from_pydantic(exc) from None


# ------------------------------------------------------------------------------------ surfaces
def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (1 + math.sqrt(5)) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def _split(n: int, weights: np.ndarray) -> np.ndarray:
    """``n`` points shared out in proportion to ``weights`` (largest remainders)."""
    raw = n * weights / weights.sum()
    out = np.floor(raw).astype(int)
    # Largest remainders first; remainders equal to 1e-9 (equal weights) go to the first, not to rounding.
    order = np.lexsort((np.arange(len(raw)), -np.round(raw - out, 9)))
    out[order[: n - out.sum()]] += 1
    return out


def _grid01(m: int) -> np.ndarray:
    """``m`` points spread over the unit square (a near-square grid, cell centres)."""
    cols = max(1, int(math.ceil(math.sqrt(m))))
    rows = int(math.ceil(m / cols))
    u, v = np.meshgrid((np.arange(cols) + 0.5) / cols, (np.arange(rows) + 0.5) / rows)
    return np.stack([u.ravel(), v.ravel()], 1)[:m]


class SurfaceSamples(NamedTuple):
    """Points on an object's surface (``(n, 3)``) and the unit inward normals there."""

    points: np.ndarray
    normals: np.ndarray


def surface_samples(obj: dict, n: int, planar: bool, rng: Optional[np.random.Generator]) -> SurfaceSamples:
    """``n`` points on the object's surface and the inward normals there (the contact normals
    ``n_i`` of Bicchi eq. 4, 9): evenly spread (``rng`` None) or drawn uniformly by area.  A
    planar model's object is cut by z = 0 (its outline in the plane).

    >>> pts, nrm = surface_samples({"shape": {"type": "sphere", "radius": 2.0}}, 4, False, None)
    >>> pts.shape, [round(float(np.linalg.norm(p)), 6) for p in pts], [round(float(x @ y), 6) for x, y in zip(pts, nrm)]
    ((4, 3), [2.0, 2.0, 2.0, 2.0], [-2.0, -2.0, -2.0, -2.0])
    """
    return SurfaceSamples(*_surface_samples(obj, n, planar, rng))


def _surface_samples(obj: dict, n: int, planar: bool, rng: Optional[np.random.Generator]):
    shape = (obj or {}).get("shape")
    if not shape:
        raise ModelError.single(("object", "shape"), "a surface sweep needs the object's shape")
    c = np.asarray(obj.get("center", [0.0, 0.0, 0.0]), float)
    kind = shape["type"]
    if planar:
        if kind in ("sphere", "cylinder"):
            if kind == "cylinder" and np.linalg.norm(np.cross(shape.get("axis", [0, 0, 1]), [0, 0, 1])) > 1e-9:
                raise ModelError.single(("object", "shape", "axis"), "a planar model's cylinder stands along z")
            ang = rng.uniform(0, 2 * math.pi, n) if rng is not None else 2 * math.pi * (np.arange(n) + 0.5) / n
            out = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], 1)
            return c + shape["radius"] * out, -out
        if kind == "box":
            a, b = 0.5 * shape["size"][0], 0.5 * shape["size"][1]
            s = rng.uniform(0, 1, n) if rng is not None else (np.arange(n) + 0.5) / n
            per = 4 * (a + b)
            pts, nrm = [], []
            for x in s * per:  # walk the perimeter counter-clockwise from (a, -b)
                if x < 2 * b:
                    pts.append([a, -b + x]), nrm.append([-1, 0])
                elif x < 2 * b + 2 * a:
                    pts.append([a - (x - 2 * b), b]), nrm.append([0, -1])
                elif x < 4 * b + 2 * a:
                    pts.append([-a, b - (x - 2 * b - 2 * a)]), nrm.append([1, 0])
                else:
                    pts.append([-a + (x - 4 * b - 2 * a), -b]), nrm.append([0, 1])
            pts, nrm = np.array(pts, float), np.array(nrm, float)
            return c + np.hstack([pts, np.zeros((n, 1))]), np.hstack([nrm, np.zeros((n, 1))])
        raise ModelError.single(("object", "shape", "type"), f"surface sweeps of planar models support sphere, "
                                                             f"cylinder and box objects, not {kind}")
    if kind == "sphere":
        d = rng.normal(size=(n, 3)) if rng is not None else _fibonacci_sphere(n)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return c + shape["radius"] * d, -d
    if kind == "box":
        half = 0.5 * np.asarray(shape["size"], float)
        faces = [(ax, sgn) for ax in range(3) for sgn in (1.0, -1.0)]
        areas = np.array([4 * half[(ax + 1) % 3] * half[(ax + 2) % 3] for ax, _ in faces])
        counts = rng.multinomial(n, areas / areas.sum()) if rng is not None else _split(n, areas)
        pts, nrm = [], []
        for (ax, sgn), m in zip(faces, counts):
            if m == 0:
                continue
            uv = rng.uniform(0, 1, (m, 2)) if rng is not None else _grid01(m)
            p = np.zeros((m, 3))
            p[:, ax] = sgn * half[ax]
            p[:, (ax + 1) % 3] = (2 * uv[:, 0] - 1) * half[(ax + 1) % 3]
            p[:, (ax + 2) % 3] = (2 * uv[:, 1] - 1) * half[(ax + 2) % 3]
            nn = np.zeros((m, 3))
            nn[:, ax] = -sgn
            pts.append(p), nrm.append(nn)
        return c + np.vstack(pts), np.vstack(nrm)
    if kind == "cylinder":
        r, hgt = float(shape["radius"]), float(shape["height"])
        axis = np.asarray(shape.get("axis", [0, 0, 1]), float)
        axis /= np.linalg.norm(axis)
        e1 = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        areas = np.array([2 * math.pi * r * hgt, math.pi * r * r, math.pi * r * r])
        counts = rng.multinomial(n, areas / areas.sum()) if rng is not None else _split(n, areas)
        pts, nrm = [], []
        if counts[0]:
            uv = rng.uniform(0, 1, (counts[0], 2)) if rng is not None else _grid01(counts[0])
            ang, z = 2 * math.pi * uv[:, 0], (uv[:, 1] - 0.5) * hgt
            radial = np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2)
            pts.append(r * radial + np.outer(z, axis)), nrm.append(-radial)
        for cap, sgn in ((1, 1.0), (2, -1.0)):
            m = counts[cap]
            if not m:
                continue
            if rng is not None:
                rad, ang = r * np.sqrt(rng.uniform(0, 1, m)), rng.uniform(0, 2 * math.pi, m)
            else:  # a sunflower: even over the disk
                k = np.arange(m) + 0.5
                rad, ang = r * np.sqrt(k / m), math.pi * (1 + math.sqrt(5)) * k
            p = np.outer(rad * np.cos(ang), e1) + np.outer(rad * np.sin(ang), e2) + sgn * 0.5 * hgt * axis
            pts.append(p), nrm.append(np.tile(-sgn * axis, (m, 1)))
        return c + np.vstack(pts), np.vstack(nrm)
    if kind == "convex_hull":
        from scipy.spatial import ConvexHull, QhullError

        pts = np.asarray(shape["points"], float)
        if np.linalg.matrix_rank(pts - pts.mean(0), tol=1e-9 * max(float(np.abs(pts).max()), 1e-300)) < 3:
            raise ModelError.single(("object", "shape", "points"), "the convex hull is flat (its points are "
                                                                    "coplanar): it has no surface to sweep over")
        try:
            hull = ConvexHull(pts)
        except QhullError as exc:
            raise ModelError.single(("object", "shape", "points"), f"no convex hull: {str(exc).splitlines()[0]}") from None
        tri = hull.points[hull.simplices]
        areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        gen = rng if rng is not None else np.random.default_rng(0)  # stratified by area, seeded
        counts = _split(n, areas) if rng is None else gen.multinomial(n, areas / areas.sum())
        face = np.repeat(np.arange(len(tri)), counts)
        a, b = gen.uniform(0, 1, (2, n))
        flip = a + b > 1
        a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
        t = tri[face]
        pts = t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])
        return pts, -hull.equations[face, :3]  # qhull's outward unit normals
    raise ModelError.single(("object", "shape", "type"), f"surface sweeps support box, sphere, cylinder and "
                                                         f"convex_hull objects, not {kind}")


# ------------------------------------------------------------------------------------ planning
@dataclass
class Plan:
    """A validated sweep and its points: ``columns`` (name -> array over points) of the settings."""

    sweep: Sweep
    base_model: dict
    system: System
    columns: dict[str, np.ndarray]
    n_points: int

    def settings(self, start: int = 0, stop: Optional[int] = None) -> dict[str, np.ndarray]:
        return {k: v[start:stop] for k, v in self.columns.items()}


def _values(p: _Valued, n: int, rng: Optional[np.random.Generator]) -> np.ndarray:
    if p.values is not None:
        v = np.asarray(p.values, float)
        return v if rng is None else rng.choice(v, size=n)
    lo, hi = p.range.min, p.range.max
    if p.range.scale == "log":
        lo, hi = math.log(lo), math.log(hi)
    x = rng.uniform(lo, hi, n) if rng is not None else np.linspace(lo, hi, n)
    return np.exp(x) if p.range.scale == "log" else x


def _path_points(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points at arc-length fractions ``s`` along a polyline."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] == 0:
        return np.repeat(points[:1], len(s), axis=0)
    return np.stack([np.interp(s * cum[-1], cum, points[:, k]) for k in range(3)], 1)


def _parameter_columns(k: int, p, model: dict, system: System, n: int, rng) -> dict[str, np.ndarray]:
    """The settings of parameter ``k`` (``n`` of them) as named columns."""
    names = {c["name"] for c in model.get("contacts") or []}
    loc = ("parameters", k)
    if p.kind in CONTACT_KINDS:
        if p.contact not in names:
            raise ModelError.single(loc + ("contact",), f"no contact named {p.contact!r}")
        c = next(c for c in model["contacts"] if c["name"] == p.contact)
        if p.kind == "contact_path":
            pts = np.asarray(p.points, float)
            s = rng.uniform(0, 1, n) if rng is not None else (np.linspace(0, 1, n) if n > 1 else np.zeros(1))
            pos = _path_points(pts, s)
            nrm = np.asarray(p.normal if p.normal is not None else c["normal"], float)
            if not np.linalg.norm(nrm) > 0:
                raise ModelError.single(loc + ("normal",), "must not be zero")
            nrm = np.tile(nrm / np.linalg.norm(nrm), (n, 1))
            cols = {path_column(p.contact): s}
        else:
            pos, nrm = surface_samples(model.get("object"), n, bool(model.get("planar")), rng)
            cols = {}
        if model.get("planar") and (np.any(np.abs(pos[:, 2]) > 0) or np.any(np.abs(nrm[:, 2]) > 1e-12)):
            raise ModelError.single(loc, "a planar model's contacts stay in z = 0 with in-plane normals")
        names_ = contact_columns(p.contact)
        cols.update({name: pos[:, j] for j, name in enumerate(names_.position)})
        cols.update({name: nrm[:, j] for j, name in enumerate(names_.normal)})
        return cols
    if p.kind == "joint_stiffness":
        known = _servoed_joints(model)
        for name in p.joints:
            if name not in known:
                raise ModelError.single(loc + ("joints",), f"no joint named {name!r}"
                                        + (f" (actuated joints: {', '.join(known[:20])})" if model.get("robot") else ""))
        v = _values(p, n, rng)
        if np.any(v < MIN_POSITIVE) or np.any(v > MAX_MAGNITUDE):
            raise ModelError.single(loc, f"joint stiffnesses must be positive, between {MIN_POSITIVE:g} and {MAX_MAGNITUDE:g} "
                                         "(as in a model)")
        return {value_column(p): v}
    if p.kind == "robot_joint":
        if model.get("robot") is None:
            raise ModelError.single(loc + ("joint",), "a robot_joint parameter needs a model with a robot")
        from .robot import robot_tree

        tree = robot_tree(_parse_model(model))
        free = [j.name for j in tree.moving_joints if j.mimic is None]
        if p.joint not in free:
            raise ModelError.single(loc + ("joint",), f"no moving URDF joint named {p.joint!r} (moving joints: "
                                                      f"{', '.join(free[:40])}{', …' if len(free) > 40 else ''})")
        v = _values(p, n, rng)
        if np.any(np.abs(v) > MAX_MAGNITUDE):
            raise ModelError.single(loc, f"joint values must be at most {MAX_MAGNITUDE:g} in size")
        return {value_column(p): v}
    if p.kind == "friction":
        for name in p.contacts or []:
            if name not in names:
                raise ModelError.single(loc + ("contacts",), f"no contact named {name!r}")
        v = _values(p, n, rng)
        if np.any(v < 0) or np.any(v > MAX_MAGNITUDE):
            raise ModelError.single(loc, f"friction coefficients must be >= 0 (and at most {MAX_MAGNITUDE:g})")
        return {value_column(p): v}
    comps = load_components(bool(model.get("planar")))
    if p.component not in comps:
        raise ModelError.single(loc + ("component",), f"a {'planar ' if model.get('planar') else ''}model's "
                                                      f"load has components {', '.join(comps)}")
    return {value_column(p): _values(p, n, rng)}


def _distinct_columns(per: list[dict]) -> None:
    """Two parameters must not set the same thing (the second would silently override the first)."""
    seen: dict[str, int] = {}
    for k, cols in enumerate(per):
        for name in cols:
            if name in seen:
                raise ModelError.single(("parameters", k), f"sets {name!r}, as parameter {seen[name]} does: "
                                                           "give each quantity one parameter")
            seen[name] = k


def _parse_model(model: dict):
    from .system import _parse

    return _parse(model)


def _servoed_joints(model: dict) -> list[str]:
    """The names of a model's joints with a servo (J's columns): its listed joints but the mimic ones, or
    a robot model's actuated URDF joints (a floating base's six take robot.base.stiffness, not these)."""
    if model.get("robot") is None:
        return [j["name"] for j in model.get("joints", []) if not j.get("mimic")]
    try:
        return [n for n in load_model(model).joint_names if n not in FLOATING_JOINTS]
    except (ModelError, PhysicsError):
        return []


def plan(sweep: Union[dict, Sweep], base_model: dict) -> Plan:
    """Validate ``sweep`` against its (resolved) ``base_model`` and list its points (each a Bicchi system,
    §3, that must decompose, eq. 31).

    >>> from grasp_explorer.presets import read_preset
    >>> p = plan({"base": {"preset": "bicchi_7_1_simple_gripper"}, "sampling": {"points": 3},
    ...           "parameters": [{"kind": "joint_stiffness", "joints": ["j1"], "range": {"min": 1, "max": 3}}]},
    ...          read_preset("bicchi_7_1_simple_gripper"))
    >>> p.n_points, p.columns["stiffness.j1"].tolist()
    (3, [1.0, 2.0, 3.0])
    """
    sweep = parse_sweep(sweep)
    system = load_model(base_model)
    if system.geometry is None:
        raise ModelError.single(("base",), "a sweep varies the geometry: its base must be a model with contacts")
    decompose(system)  # the base itself must decompose
    samp = sweep.sampling
    touched = [p.contact for p in sweep.parameters if p.kind in CONTACT_KINDS]
    if len(set(touched)) != len(touched):
        raise ModelError.single(("parameters",), "a contact can be placed by one parameter only")
    joints_seen: set[str] = set()
    friction_seen: set[str] = set()
    all_friction = {c["name"] for c in base_model.get("contacts") or [] if has_friction(c.get("model"))}
    for k, p in enumerate(sweep.parameters):
        if p.kind == "joint_stiffness":
            if joints_seen & set(p.joints):
                raise ModelError.single(("parameters", k, "joints"), "a joint's stiffness can be set by one parameter only")
            joints_seen |= set(p.joints)
        elif p.kind == "friction":
            mine = set(p.contacts) if p.contacts else all_friction
            if friction_seen & mine:
                raise ModelError.single(("parameters", k, "contacts"), "a contact's friction can be set by one "
                                                                        "parameter only")
            friction_seen |= mine
    if samp.method == "grid":
        per = []
        for k, p in enumerate(sweep.parameters):
            n = len(p.values) if getattr(p, "values", None) is not None else samp.points
            per.append(_parameter_columns(k, p, base_model, system, n, None))
        _distinct_columns(per)
        sizes = [len(next(iter(c.values()))) for c in per]
        total = math.prod(sizes)
        if total > MAX_POINTS:
            raise ModelError.single(("sampling",), f"{total} grid points, more than the {MAX_POINTS} a sweep may have")
        idx = np.array(list(itertools.product(*[range(s) for s in sizes])), dtype=int).reshape(total, len(sizes))
        columns = {name: col[idx[:, k]] for k, cols in enumerate(per) for name, col in cols.items()}
    else:
        rng = np.random.default_rng(samp.seed)
        total = samp.samples
        per = [_parameter_columns(k, p, base_model, system, total, rng) for k, p in enumerate(sweep.parameters)]
        _distinct_columns(per)
        columns = {name: col for cols in per for name, col in cols.items()}
    return Plan(sweep=sweep, base_model=base_model, system=system, columns=columns, n_points=total)


# ---------------------------------------------------------------------------------- evaluation
def apply_point(base_model: dict, sweep: Union[dict, Sweep], row: dict) -> dict:
    """The model at one point: ``base_model`` with the parameter columns of ``row`` applied (the
    Bicchi system, §3, of that point).

    >>> from grasp_explorer.presets import read_preset
    >>> sw = {"base": {"preset": "x"}, "parameters": [{"kind": "load", "component": "fy", "values": [2.0]}]}
    >>> apply_point(read_preset("bicchi_7_1_simple_gripper"), sw, {"load.fy": 2.0})["load"]["wrench"][:2]
    [0.0, 2.0]
    """
    sweep = parse_sweep(sweep)
    m = copy.deepcopy(base_model)
    pose = {p.joint: float(row[value_column(p)]) for p in sweep.parameters if p.kind == "robot_joint"}
    if pose:  # first the robot's pose (contacts carried with their links), then the other settings
        from .robot import repose

        m = repose(_parse_model(m), pose).model_dump(exclude_none=True)
    by_name = {c["name"]: c for c in m.get("contacts") or []}
    for p in sweep.parameters:
        if p.kind == "robot_joint":
            continue
        if p.kind in CONTACT_KINDS:
            c = by_name[p.contact]
            names = contact_columns(p.contact)
            c["position"] = [float(row[name]) for name in names.position]
            c["normal"] = [float(row[name]) for name in names.normal]
            continue
        v = float(row[value_column(p)])
        if p.kind == "joint_stiffness" and m.get("robot") is not None:  # a robot's joints: overrides
            m["robot"].setdefault("stiffness", {}).setdefault("joints", {}).update({name: v for name in p.joints})
        elif p.kind == "joint_stiffness":
            for j in m["joints"]:
                if j["name"] in p.joints:
                    j["stiffness"] = v
        elif p.kind == "friction":
            for c in m["contacts"]:
                if (p.contacts is None and has_friction(c.get("model"))) or (p.contacts and c["name"] in p.contacts):
                    c["friction"] = v
        else:
            comps = load_components(bool(m.get("planar")))
            w = list((m.get("load") or {}).get("wrench") or [0.0] * len(comps))
            w[comps.index(p.component)] = v
            m["load"] = {"wrench": w}
    return m


def output_columns(plan_: Plan) -> list[str]:
    """The names of a sweep's output columns, in table order (after ``point`` and the settings): the
    dimensions of Bicchi eq. (2), (25), (27), the properties of Definition 1 (Prattichizzo & Bicchi
    1996), ``t_p`` (Proposition 1), quality indices and the §6 optimum.

    >>> from grasp_explorer.presets import read_preset
    >>> p = plan({"base": {"preset": "x"}, "outputs": ["dims"],
    ...           "parameters": [{"kind": "load", "component": "fy", "values": [1.0]}]},
    ...          read_preset("bicchi_7_1_simple_gripper"))
    >>> output_columns(p)
    ['t', 'q', 'h', 'e', 'p', 'error']
    """
    outs = plan_.sweep.outputs
    cols: list[str] = []
    if "dims" in outs:
        cols += ["t", "q", "h", "e", "p"]
    if "properties" in outs:
        cols += ["defective", "indeterminate", "redundant", "graspable", "hyperstatic"]
    if "t_p" in outs:
        cols += t_p_columns(plan_.system.layout)
    if "quality" in outs:
        cols += ["sigma_min_G", "isotropy_G", "ferrari_canny_epsilon"]
    if "optimal" in outs:
        cols += ["feasible", "cost", "friction_margin"]
    return cols + ["error"]


def _batch_inputs(plan_: Plan, settings: dict[str, np.ndarray], B: int):
    """Positions, normals, joint stiffnesses and wrenches of ``B`` points for batch_matrices."""
    sys_, geo = plan_.system, plan_.system.geometry
    names = sys_.contact_names
    positions = normals = stiffness = wrench = None
    for p in plan_.sweep.parameters:
        if p.kind in CONTACT_KINDS:
            if positions is None:
                positions = np.repeat(geo.contact_positions[None], B, axis=0)
                normals = np.repeat(geo.contact_normals[None], B, axis=0)
            i = names.index(p.contact)
            cols = contact_columns(p.contact)
            positions[:, i] = np.stack([settings[name] for name in cols.position], 1)
            nrm = np.stack([settings[name] for name in cols.normal], 1)
            normals[:, i] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
        elif p.kind == "joint_stiffness":
            if stiffness is None:
                stiffness = np.repeat(np.array([j.stiffness for j in sys_.model.joints if j.mimic is None], float)[None],
                                      B, axis=0)
            for name in p.joints:
                stiffness[:, sys_.joint_names.index(name)] = settings[value_column(p)]
        elif p.kind == "load":
            if wrench is None:
                wrench = np.repeat(sys_.wrench[None], B, axis=0)
            comps = load_components(bool(sys_.model.planar))
            wrench[:, comps.index(p.component)] = settings[value_column(p)]
    return positions, normals, stiffness, wrench


def _batch_rows(plan_: Plan, settings: dict[str, np.ndarray], B: int, out: list[dict]) -> None:
    outs = plan_.sweep.outputs
    positions, normals, stiffness, wrench = _batch_inputs(plan_, settings, B)
    mats = batch_matrices(plan_.system, positions, normals, stiffness, wrench, batch=B)
    bd = decompose_batch(mats)
    props = bd.properties()
    tp_names = t_p_columns(plan_.system.layout)
    for i in range(B):
        row = out[i]
        if "dims" in outs:
            row.update(t=bd.t, q=bd.q, h=int(bd.h[i]), e=int(bd.e[i]), p=int(bd.p[i]))
        if "properties" in outs:
            row.update({k: bool(v[i]) for k, v in props.items()})
        if "t_p" in outs:
            row.update({name: float(bd.t_p[i, j]) for j, name in enumerate(tp_names)})
        if "quality" in outs:
            s = bd.sigma_G[i]
            row.update(sigma_min_G=float(s[-1]) if s.size else 0.0,
                       isotropy_G=float(s[-1] / s[0]) if s.size and s[0] > 0 else 0.0)


def _one_at_a_time(plan_: Plan, row: dict, settings_row: dict, built=None) -> None:
    """The outputs that need a whole system per point: Ferrari–Canny ε and the §6 optimum
    (``built``: the point's (system, decomposition) if already made)."""
    from .optimize import contact_operators, ferrari_canny, optimize

    outs = plan_.sweep.outputs
    if "quality" not in outs and "optimal" not in outs:
        return
    if built is None:
        system = load_model(apply_point(plan_.base_model, plan_.sweep, settings_row))
        dec = decompose(system)
    else:
        system, dec = built
    if "quality" in outs:
        row["ferrari_canny_epsilon"] = float(ferrari_canny(system, contact_operators(system)).epsilon)
    if "optimal" in outs:
        o = plan_.sweep.optimize
        res = optimize(system, dec, objective=o.objective, cone=o.cone, facets=o.facets, f_min=o.f_min)
        margin = res.quality.get("friction_margin")
        row.update(feasible=bool(res.feasible), cost=float(res.cost),
                   friction_margin=float("nan") if margin is None else float(margin))


def evaluate(plan_: Plan, start: int = 0, stop: Optional[int] = None, batched: bool = True) -> list[dict]:
    """The table rows of points ``start`` to ``stop``: ``point``, the settings, the outputs, ``error``.

    ``batched`` builds and decomposes the whole range at once (:mod:`grasp_explorer.engine.batch`);
    otherwise every point is loaded and decomposed on its own (the reference path).  When a
    batch fails, each of its points is retried on its own through the batched path (so a
    table does not depend on how the points were chunked) and a point that still fails goes
    to the reference path, which names the problem.  A point whose system cannot be
    decomposed gets empty outputs and its message in ``error``.  The outputs are those of
    :func:`output_columns` (Bicchi eq. 2, 25, 27, 31; §6).

    >>> from grasp_explorer.presets import read_preset
    >>> p = plan({"base": {"preset": "x"}, "outputs": ["dims"],
    ...           "parameters": [{"kind": "load", "component": "fy", "values": [1.0, 2.0]}]},
    ...          read_preset("bicchi_7_1_simple_gripper"))
    >>> [(r["load.fy"], r["h"], r["e"], r["p"], r["error"]) for r in evaluate(p)]
    [(1.0, 6, 1, 5, ''), (2.0, 6, 1, 5, '')]
    """
    stop = plan_.n_points if stop is None else min(stop, plan_.n_points)
    settings = plan_.settings(start, stop)
    B = max(stop - start, 0)
    names = output_columns(plan_)
    rows = []
    for i in range(B):
        row: dict[str, Any] = {"point": start + i}
        row.update({k: float(v[i]) for k, v in settings.items()})
        row.update({k: None for k in names})
        row["error"] = ""
        rows.append(row)
    if B == 0:
        return rows
    if any(p.kind == "robot_joint" for p in plan_.sweep.parameters):
        batched = False  # every point is a newly posed robot: no common geometry to batch over
    if batched:
        try:
            _batch_rows(plan_, settings, B, rows)
        except (PhysicsError, ModelError, np.linalg.LinAlgError):
            return [evaluate(plan_, start + i, start + i + 1, batched=B > 1)[0] for i in range(B)]
    for i, row in enumerate(rows):
        srow = {k: v[i] for k, v in settings.items()}
        try:
            built = _scalar_rows(plan_, row, srow) if not batched else None
            _one_at_a_time(plan_, row, srow, built)
        except (PhysicsError, ModelError) as exc:
            for k in names:
                row[k] = None
            row["error"] = error_text(exc)
    return rows


def _scalar_rows(plan_: Plan, row: dict, settings_row: dict):
    """The batched outputs, computed one point at a time (load_model + decompose); returns
    the point's (system, decomposition)."""
    outs = plan_.sweep.outputs
    system = load_model(apply_point(plan_.base_model, plan_.sweep, settings_row))
    dec = decompose(system)
    if "dims" in outs:
        row.update(dec.dims)
    if "properties" in outs:
        row.update(dec.properties)
    if "t_p" in outs:
        row.update({name: float(v) for name, v in zip(t_p_columns(system.layout), dec.t_p)})
    if "quality" in outs:
        s = np.linalg.svd(dec.G, compute_uv=False)
        row.update(sigma_min_G=float(s[-1]) if s.size else 0.0,
                   isotropy_G=float(s[-1] / s[0]) if s.size and s[0] > 0 else 0.0)
    return system, dec


def chunks(n_points: int, size: int) -> list[tuple[int, int]]:
    """``(start, stop)`` ranges of at most ``size`` points covering ``0 .. n_points`` (bookkeeping for
    running a sweep's points in parallel; no equation of the papers).

    >>> chunks(5, 2)
    [(0, 2), (2, 4), (4, 5)]
    """
    size = max(int(size), 1)
    return [(a, min(a + size, n_points)) for a in range(0, n_points, size)]



# ------------------------------------------------------------------------------ column names
# The one home of the names of a sweep table's columns: the settings (``parameter_columns``
# and its parts) and ``t_p``'s (``t_p_columns``); plan, apply_point, evaluate, the table
# (grasp_explorer.sweeps) and the explorer's sweep view all take them from here.
class ContactColumns(NamedTuple):
    """The setting columns of a placed contact ``C``: ``C.x C.y C.z`` and ``C.nx C.ny C.nz``."""

    position: list[str]
    normal: list[str]


def contact_columns(contact: str) -> ContactColumns:
    """The position and normal columns of contact ``contact`` (its ``c_i`` and ``n_i``, Bicchi eq. 4, 9).

    >>> contact_columns("c1")
    ContactColumns(position=['c1.x', 'c1.y', 'c1.z'], normal=['c1.nx', 'c1.ny', 'c1.nz'])
    """
    return ContactColumns([f"{contact}.{a}" for a in "xyz"], [f"{contact}.n{a}" for a in "xyz"])


def path_column(contact: str) -> str:
    """The arc-length column (0 to 1 along the path) of a contact moved along a path (no equation).

    >>> path_column("c1")
    'c1.s'
    """
    return f"{contact}.s"


def value_column(p) -> str:
    """The one setting column of a joint-stiffness (``k_p`` of ``C_q``, Bicchi eq. 11), friction
    (``mu``, §6) or load (``w``, eq. 31) parameter: ``stiffness.j1+j2``, ``friction.c1+c2`` (``friction.all``)
    or ``load.fx``.

    >>> value_column(parse_sweep({"base": {"preset": "x"}, "parameters": [
    ...     {"kind": "joint_stiffness", "joints": ["j1", "j2"], "values": [1.0]}]}).parameters[0])
    'stiffness.j1+j2'
    """
    if p.kind == "load":
        return f"load.{p.component}"
    if p.kind == "robot_joint":
        return f"joint.{p.joint}"
    if p.kind not in ("joint_stiffness", "friction"):
        raise ValueError(f"a {p.kind} parameter sets a contact's columns (see contact_columns)")
    prefix, names = ("stiffness", p.joints) if p.kind == "joint_stiffness" else ("friction", p.contacts)
    return f"{prefix}.{'+'.join(names) if names else 'all'}"


def parameter_columns(p) -> list[str]:
    """The names of the setting columns one sweep parameter fills, in table order:
    :func:`path_column` and :func:`contact_columns` for a placed contact, else :func:`value_column`
    (the quantities of Bicchi eq. 4, 9, 11, 31 and §6 that the parameter varies).

    >>> parameter_columns(parse_sweep({"base": {"preset": "x"}, "parameters": [
    ...     {"kind": "friction", "values": [0.5]}]}).parameters[0])
    ['friction.all']
    """
    if p.kind in CONTACT_KINDS:
        cols = contact_columns(p.contact)
        return ([path_column(p.contact)] if p.kind == "contact_path" else []) + cols.position + cols.normal
    return [value_column(p)]


def setting_columns(sweep: "Sweep") -> list[str]:
    """The names of a sweep's setting columns, in table order (after ``point``; see :func:`parameter_columns`;
    no equation).

    >>> setting_columns(parse_sweep({"base": {"preset": "x"}, "parameters": [
    ...     {"kind": "contact_surface", "contact": "c1"}, {"kind": "load", "component": "fy", "values": [1.0]}]}))
    ['c1.x', 'c1.y', 'c1.z', 'c1.nx', 'c1.ny', 'c1.nz', 'load.fy']
    """
    return [name for p in sweep.parameters for name in parameter_columns(p)]


def scalar_setting_columns(sweep: "Sweep") -> list[str]:
    """Setting columns other than a contact's position and normal (a path's ``s`` included; no equation).

    >>> scalar_setting_columns(parse_sweep({"base": {"preset": "x"}, "parameters": [
    ...     {"kind": "contact_path", "contact": "c1", "points": [[0, 0, 0], [1, 0, 0]]},
    ...     {"kind": "load", "component": "fy", "values": [1.0]}]}))
    ['c1.s', 'load.fy']
    """
    return [path_column(p.contact) if p.kind == "contact_path" else value_column(p)
            for p in sweep.parameters if p.kind != "contact_surface"]


def t_p_columns(layout: Sequence[dict]) -> list[str]:
    """The ``t_p`` output columns, one per entry of ``t`` (the load share ``t_p = -G_K^R w``, Bicchi
    Proposition 1): ``t_p.CONTACT.COMPONENT``.

    >>> t_p_columns([{"contact": "c1", "component": "fn"}])
    ['t_p.c1.fn']
    """
    return [f"t_p.{e['contact']}.{e['component']}" for e in layout]


def table_columns(plan_: Plan) -> list[str]:
    """All the columns of a sweep's table, in order: ``point``, :func:`setting_columns`,
    :func:`output_columns` (which ends with ``error``; no equation).

    >>> from grasp_explorer.presets import read_preset
    >>> p = plan({"base": {"preset": "x"}, "outputs": ["dims"],
    ...           "parameters": [{"kind": "load", "component": "fy", "values": [1.0]}]},
    ...          read_preset("bicchi_7_1_simple_gripper"))
    >>> table_columns(p)
    ['point', 'load.fy', 't', 'q', 'h', 'e', 'p', 'error']
    """
    return ["point"] + setting_columns(plan_.sweep) + output_columns(plan_)


def load_components(planar: bool) -> tuple[str, ...]:
    """The components of the load ``w`` (Bicchi eq. 31): ``fx fy fz mx my mz``, or a planar model's ``fx fy mz``.

    >>> load_components(True)
    ('fx', 'fy', 'mz')
    """
    return PLANAR_COMPONENTS if planar else WRENCH_COMPONENTS


__all__: Sequence[str] = ("Sweep", "parse_sweep", "plan", "Plan", "evaluate", "apply_point", "output_columns",
                          "parameter_columns", "setting_columns", "scalar_setting_columns", "contact_columns",
                          "path_column", "value_column", "t_p_columns", "table_columns", "load_components",
                          "surface_samples", "chunks", "MAX_POINTS", "OUTPUTS")

"""The robots' Jacobians checked by a path that shares no code with the engine's (``engine.urdf``).

:class:`SeparateFK` poses a URDF with yourdfpy's own forward kinematics (its scene graph:
``URDF.load(..., build_scene_graph=True)``, ``update_cfg``, ``get_transform``), the root at the model's
``robot.base`` and the URDF's metres scaled to the model's length unit.  :func:`fd_jacobian` is the
central finite difference of every contact point (force rows) and of its link's orientation (torque
rows), projected on the contact's directions (``engine.contacts.contact_directions``, the rows of H),
with one column per name of ``System.joint_names``: an actuated URDF joint (a mimic joint moves along,
yourdfpy applies ``<mimic>`` itself), or one of the floating base's six virtual joints (the base moved
along or turned about a world axis through the base's position).

Units: a revolute column is per radian; a prismatic column (and a base translation) per model length
unit, the configuration's metres times ``scale`` (``J``'s columns are ``z_j`` of Bicchi eq. 6, a length
per length).

Error bound (:func:`fd_tolerance`): a single joint moves a point rigidly attached to its link on a
circle of radius ``r`` (its distance to the axis), ``|c'''| = r``, so the central difference's
truncation error is at most ``h² r / 6``; the torque rows' difference is ``z sin(h)/h``, off by at most
``h²/6``.  Rounding: each pose is accurate to about ``n eps |c|`` (``n`` joints in the chain, ``|c|``
the largest coordinate), and the difference divides it by ``2h``.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from grasp_explorer.engine.contacts import contact_directions

EPS = float(np.finfo(float).eps)
LENGTH_SCALE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}
FLOATING = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")


def quaternion(wxyz: Sequence[float]) -> np.ndarray:
    """The rotation of a (normalised) quaternion, written out again here (not engine.robot's)."""
    w, x, y, z = np.asarray(wxyz, float) / np.linalg.norm(wxyz)
    return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


def rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rotation about a unit axis (scipy's, not the engine's Rodrigues)."""
    from scipy.spatial.transform import Rotation

    a = np.asarray(axis, float)
    return Rotation.from_rotvec(a / np.linalg.norm(a) * angle).as_matrix()


def base_matrix(robot: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """``(R, p)`` of a model document's ``robot.base`` (defaults: identity at the origin)."""
    base = robot.get("base", {})
    return quaternion(base.get("wxyz", [1.0, 0.0, 0.0, 0.0])), np.asarray(base.get("position", [0.0, 0.0, 0.0]), float)


class SeparateFK:
    """A URDF posed by yourdfpy (a file path, or the text of one), in the model's frame and unit."""

    def __init__(self, urdf: "Path | str", robot: Mapping, length: str = "mm"):
        import yourdfpy

        source = urdf if isinstance(urdf, Path) else io.BytesIO(urdf.encode("utf-8"))
        self.urdf = yourdfpy.URDF.load(source, build_scene_graph=True, load_meshes=False,
                                       build_collision_scene_graph=False, load_collision_meshes=False)
        self.scale = LENGTH_SCALE[length]
        self.R, self.p = base_matrix(robot)
        self.names = list(self.urdf.actuated_joint_names)  # yourdfpy's order; mimic joints excluded
        self.configuration = dict(robot.get("configuration", {}))

    def poses(self, links: Sequence[str], configuration: Mapping[str, float],
              base: Optional[tuple[np.ndarray, np.ndarray]] = None) -> dict[str, np.ndarray]:
        """World pose (4x4, model units) of each of ``links`` at ``configuration`` (absent joints: 0),
        the root at ``base`` (``(R, p)``; default the model's)."""
        R, p = base if base is not None else (self.R, self.p)
        self.urdf.update_cfg(np.array([float(configuration.get(n, 0.0)) for n in self.names]))
        out = {}
        for link in links:
            T = np.array(self.urdf.get_transform(link, self.urdf.base_link), float)
            W = np.eye(4)
            W[:3, :3] = R @ T[:3, :3]
            W[:3, 3] = R @ (T[:3, 3] * self.scale) + p
            out[link] = W
        return out

    def chain(self, link: str) -> int:
        """How many joints lie between the root and ``link`` (yourdfpy's parent links)."""
        parent = {j.child: j for j in self.urdf.robot.joints}
        n = 0
        while link in parent:
            n, link = n + 1, parent[link].parent
        return n

    def longest_chain(self, links: Sequence[str]) -> int:
        return max([self.chain(link) for link in links] + [1])

    def limits(self) -> dict[str, tuple[float, float]]:
        """Each actuated joint's ``(lower, upper)`` (``(-pi, pi)`` for a joint without limits)."""
        out = {}
        for name in self.names:
            j = self.urdf.joint_map[name]
            lim = j.limit
            lo = -np.pi if lim is None or lim.lower is None or j.type == "continuous" else float(lim.lower)
            hi = np.pi if lim is None or lim.upper is None or j.type == "continuous" else float(lim.upper)
            out[name] = (lo, hi)
        return out


def rows(contacts: Sequence[Mapping], motions: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The rows of ``J`` for one column: contact ``i``'s point moves by ``motions[i][0]`` and its link turns
    at ``motions[i][1]``; force rows of all contacts first, then torque rows (Bicchi eq. 9's order)."""
    force, torque = [], []
    for c, (dc, omega) in zip(contacts, motions):
        n = np.asarray(c["normal"], float)
        fdirs, tdirs = contact_directions(c.get("model", "hard_finger"), n / np.linalg.norm(n))
        force.extend(fdirs @ dc)
        torque.extend(tdirs @ omega)
    return np.array(force + torque)


def _vee_of_antisymmetric(W: np.ndarray) -> np.ndarray:
    A = 0.5 * (W - W.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def fd_jacobian(fk: SeparateFK, document: Mapping, columns: Sequence[str], h: float = 1e-5) -> np.ndarray:
    """Central finite difference of the contacts of ``document`` (contacts name URDF links, in the world
    at ``robot.configuration``) along each of ``columns`` (joint names, or :data:`FLOATING`'s)."""
    contacts = document["contacts"]
    links = sorted({c["link"] for c in contacts})
    q0 = dict(document["robot"].get("configuration", {}))
    T0 = fk.poses(links, q0)
    local = [np.linalg.solve(T0[c["link"]], np.append(np.asarray(c["position"], float), 1.0)) for c in contacts]
    out = []
    for name in columns:
        pm = []
        for sign in (1.0, -1.0):
            if name in FLOATING:
                k = FLOATING.index(name)
                axis = np.eye(3)[k % 3]
                if k < 3:  # the base moved along a world axis (model units)
                    base = (fk.R, fk.p + sign * h * axis)
                else:  # the base turned about a world axis through its position
                    base = (rotation(axis, sign * h) @ fk.R, fk.p)
                pm.append(fk.poses(links, q0, base))
            else:
                pm.append(fk.poses(links, {**q0, name: q0.get(name, 0.0) + sign * h}))
        prismatic = name in FLOATING[:3] or (name in fk.urdf.joint_map and fk.urdf.joint_map[name].type == "prismatic")
        per = fk.scale if prismatic and name not in FLOATING else 1.0  # metres of the joint -> model units
        motions = []
        for c, x in zip(contacts, local):
            Tp, Tm = pm[0][c["link"]], pm[1][c["link"]]
            dc = (Tp @ x - Tm @ x)[:3] / (2 * h * per)
            omega = _vee_of_antisymmetric((Tp[:3, :3] - Tm[:3, :3]) / (2 * h * per) @ T0[c["link"]][:3, :3].T)
            motions.append((dc, omega))
        out.append(rows(contacts, motions))
    return np.array(out).T.reshape(-1, len(columns))


def fd_tolerance(document: Mapping, h: float, chain: int) -> float:
    """The bound of the module docstring, times 4 for margin: truncation ``h² r / 6`` with ``r`` at most
    ``2 sqrt(3) |c|_max`` (a contact's distance to an axis through a point of the robot), plus rounding
    ``2 chain eps |c|_max / h`` (two poses, each accurate to about ``chain eps |c|_max``, over ``2h``).
    ``|c|_max`` is the largest coordinate of a contact or of the base (at least 1, the torque rows'
    scale); ``chain`` bounds the joints between the root and a contact."""
    coords = [abs(x) for c in document["contacts"] for x in c["position"]]
    coords += [abs(x) for x in document["robot"].get("base", {}).get("position", [0.0])]
    size = max(coords + [1.0])
    return 4.0 * (h * h * 2.0 * np.sqrt(3.0) * size / 6.0 + 2.0 * chain * EPS * size / h)

"""The items of a tab's model (its links, contacts and joints) and the Build tab's edits of them, as the
:class:`~grasp_explorer.frontend.session.Session`'s methods.

:class:`SessionItems` holds no state and no rule: each method reads the session's model document or
makes one undoable edit by :meth:`Session.revise <grasp_explorer.frontend.session.Session.revise>` of a
function of :mod:`.edits` (a document in, a new one out), where the rules are.  ``False`` and the
session's ``error`` when an edit is refused or the model it gives is invalid (the last valid state stays).
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import numpy as np

from . import edits, robot_picking
from .edits import DEFAULT_FRICTION


class SessionItems:
    """The model's items and their edits (a base of :class:`~grasp_explorer.frontend.session.Session`)."""

    model: dict
    revise: Callable[..., bool]

    def fixed_link_names(self) -> list[str]:
        return list(self.system.geometry.fixed_links)  # type: ignore[attr-defined]

    def link_names(self) -> list[str]:
        """Every link a contact may name: ground and the model's links, or a robot model's URDF links."""
        robot = getattr(self, "robot", None)
        if robot is not None:
            return list(robot.tree.links)
        return edits.link_names(self.model)

    def set_robot_joints(self, values: dict[str, float]) -> bool:
        """Pose a robot model's URDF joints (``values``: joint -> rad or m), its contacts moving with their
        links and the object staying, as one undoable edit (:func:`~.edits.repose_robot`)."""
        return self.revise(edits.repose_robot, values)

    def contact_names(self) -> list[str]:
        return edits.contact_names(self.model)

    def joint_names(self) -> list[str]:
        return edits.joint_names(self.model)

    def item(self, kind: str, name: Optional[str]) -> Optional[dict]:
        """The contact or joint (``kind`` "contacts" or "joints") of that name in the model, or None."""
        return edits.item(self.model, kind, name)

    def base_link(self) -> str:
        """The link new fingers are mounted on (:func:`~.edits.base_link`)."""
        return edits.base_link(self.fixed_link_names())

    def link_points(self, link: str) -> np.ndarray:
        return edits.link_points(self.model, link)

    def nearest_link(self, point) -> str:
        """Where a contact added at ``point`` goes: a robot model's link whose mesh is nearest
        (:func:`~.robot_picking.nearest_link`), else :func:`~.edits.nearest_link` (else the base link)."""
        robot = self.robot
        if robot is not None:
            return robot_picking.nearest_link(robot, point)
        return edits.nearest_link(self.model, point, self.base_link())

    def chained_joint_origin(self, parent: str, segment: float, away_from) -> list[float]:
        """Where a new joint on ``parent`` goes (:func:`~.edits.chained_joint_origin`)."""
        return edits.chained_joint_origin(self.model, parent, segment, away_from)

    in_plane = staticmethod(edits.in_plane)

    # ------------------------------------------------------------------ edits (.edits, one undo step each)
    def add_contact(self, position, normal, link: str, model: str = "hard_finger",
                    name: Optional[str] = None, friction: float = DEFAULT_FRICTION,
                    torsional_friction: Optional[float] = None, compliance: Optional[dict] = None) -> bool:
        return self.revise(edits.add_contact, position, normal, link, model, name, friction, torsional_friction,
                           compliance)

    def update_item(self, kind: str, name: str, /, **fields: Any) -> bool:
        """Change fields of the contact or joint (``kind`` "contacts" or "joints") ``name``, as one edit
        (:func:`~.edits.update_item`: its vectors become lists of floats)."""
        return self.revise(edits.update_item, kind, name, **fields)

    def update_contact(self, contact: str, /, **fields: Any) -> bool:
        """Change fields of contact ``contact`` (``position``, ``normal``, ``model``, ``link``, ``name``, …)."""
        return self.update_item("contacts", contact, **fields)

    def update_joint(self, joint: str, /, **fields: Any) -> bool:
        """Change fields of joint ``joint`` (``origin``, ``axis``, ``parent``, ``name``, …)."""
        return self.update_item("joints", joint, **fields)

    def delete_contact(self, name: str) -> bool:
        return self.revise(edits.delete_item, "contacts", name)

    def add_joint(self, parent: str, child: str, origin, axis, type_: str = "revolute",
                  stiffness: float = 100.0, name: Optional[str] = None) -> bool:
        return self.revise(edits.add_joint, parent, child, origin, axis, type_, stiffness, name)

    def add_chained_joint(self, parent: str, origin, axis, type_: str = "revolute", stiffness: float = 100.0,
                          name: Optional[str] = None, child: Optional[str] = None) -> bool:
        """A joint from ``parent`` to a new link (``child``, default ``link<k>``): see :meth:`add_joint`."""
        return self.revise(edits.add_chained_joint, parent, origin, axis, type_, stiffness, name, child)

    def delete_joint(self, name: str) -> bool:
        """Remove a joint, merging its child link into its parent link (contacts and joints move up)."""
        return self.revise(edits.delete_joint, name)

    def add_link(self, name: str) -> bool:
        return self.revise(edits.add_link, name)

    def delete_link(self, name: str) -> bool:
        return self.revise(edits.delete_item, "links", name)

    def rename_link(self, old: str, new: str) -> bool:
        """Rename a link everywhere (:func:`~.edits.rename_link`)."""
        return self.revise(edits.rename_link, old, new)

    def add_finger(self, point, normal, joints: int, segment: float, base: Optional[str] = None,
                   contact: Optional[dict] = None, stiffness: float = 100.0) -> bool:
        """One edit: a contact at ``point`` on the tip of a new finger mounted on ``base`` (default
        :meth:`base_link`), :func:`~.edits.add_finger`."""
        return self.revise(edits.add_finger, point, normal, joints, segment, base or self.base_link(), contact,
                           stiffness)

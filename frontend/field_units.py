"""The Build tab's fields that carry a unit: their labels in the current model's units
(:class:`~grasp_explorer.frontend.units.Units`), and :func:`relabel`, which sets a field's label."""

from __future__ import annotations

from typing import Any, Callable

from .text import plain_text
from .units import Units

#: The selected contact's fields with a unit: field key -> its label in ``units`` (its friction μ and
#: its normal, a unit vector, are pure numbers).
CONTACT_UNITS: dict[str, Callable[[Units], str]] = {
    "torsional_friction": lambda u: f"Torsional friction ({u.torsional_friction})",
    "compliance_force": lambda u: f"Compliance force ({u.compliance_force})",
    "compliance_torque": lambda u: f"Compliance torque ({u.compliance_torque})",
    "position": lambda u: f"Contact position ({u.length})",
}
#: The selected joint's fields with a unit: field key -> its label in ``units`` for a joint of a type
#: (its axis, a unit vector, is a pure number).
JOINT_UNITS: dict[str, Callable[[Units, str], str]] = {
    "origin": lambda u, _type: f"Joint origin ({u.length})",
    "stiffness": lambda u, joint_type: f"Joint stiffness ({u.stiffness(joint_type)})",
}


def relabel(handle: Any, label: str) -> None:
    """Set a field's label (one line of plain text: unit names come from a model); nothing is sent
    when it is unchanged."""
    label = plain_text(label)
    if handle.label != label:
        handle.label = label

"""The units of every quantity the panels show, derived from the two a model declares (its ``units``:
``length``, default mm, and ``force``, default N; angles are in rad).

Every field, readout and plot axis takes its unit from here, so a model in metres shows metres
everywhere: a torque is force·length, a linear contact compliance length/force, a rotational one
rad/(force·length), a revolute joint's stiffness force·length/rad and a prismatic one's force/length;
Δq is rad for a revolute joint and length for a prismatic one; Δu is length (translations) and rad
(rotations).  Unit names come from a model (any text of up to 64 characters): a place that shows
them escapes them (:mod:`grasp_explorer.frontend.text`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Optional, Sequence

#: The units of a model that does not declare them (the model schema's defaults).
DEFAULT_UNITS = {"length": "mm", "force": "N"}
#: A plane angle.
ANGLE = "rad"


def _compound(unit: str) -> str:
    """``unit`` as a factor of a product or quotient (in parentheses when it is one itself)."""
    return f"({unit})" if any(ch in unit for ch in "·/ ") else unit


@dataclass(frozen=True)
class Units:
    """The units of one model (``length`` and ``force`` as it names them) and those derived from them."""

    length: str = DEFAULT_UNITS["length"]
    force: str = DEFAULT_UNITS["force"]

    @classmethod
    def of(cls, units: Optional[Mapping[str, Any]]) -> "Units":
        """From a model's (or a system's) ``units`` mapping; missing or empty entries take the defaults."""
        units = units if isinstance(units, Mapping) else {}
        pick = {k: str(units.get(k) or "").strip() or v for k, v in DEFAULT_UNITS.items()}
        return cls(**pick)

    @classmethod
    def of_model(cls, model: Optional[Mapping[str, Any]]) -> "Units":
        """From a model dict (its ``units`` field, else the defaults)."""
        return cls.of((model or {}).get("units") if isinstance(model, Mapping) else None)

    @property
    def torque(self) -> str:
        """A moment or a contact torque: force·length (N·mm)."""
        return f"{self.force}·{self.length}"

    @property
    def compliance_force(self) -> str:
        """A linear contact spring's compliance: length/force (mm/N)."""
        return f"{_compound(self.length)}/{_compound(self.force)}"

    @property
    def compliance_torque(self) -> str:
        """A rotational contact spring's compliance: rad/(force·length)."""
        return f"{ANGLE}/({self.torque})"

    @property
    def torsional_friction(self) -> str:
        """A soft finger's torsional friction: the largest torsion per unit normal force, a length."""
        return self.length

    def stiffness(self, joint_type: str = "revolute") -> str:
        """A joint servo's stiffness k_p: force·length/rad (revolute) or force/length (prismatic)."""
        return f"{_compound(self.force)}/{_compound(self.length)}" if joint_type == "prismatic" \
            else f"{self.torque}/{ANGLE}"

    def joint(self, joint_type: str = "revolute") -> str:
        """A joint displacement Δq_i: rad (revolute) or length (prismatic)."""
        return self.length if joint_type == "prismatic" else ANGLE

    def joint_torque(self, joint_type: str = "revolute") -> str:
        """A joint torque τ_i: force·length (revolute) or force (prismatic)."""
        return self.force if joint_type == "prismatic" else self.torque

    def object_motion(self, planar: bool) -> list[tuple[str, str]]:
        """The object's displacement Δu, component by component: (name, unit)."""
        L = self.length
        if planar:
            return [("Δx", L), ("Δy", L), ("Δθz", ANGLE)]
        return [("Δx", L), ("Δy", L), ("Δz", L), ("Δφx", ANGLE), ("Δφy", ANGLE), ("Δφz", ANGLE)]

    def wrench(self, planar: bool) -> list[str]:
        """The unit of each component of a wrench w (fx, fy, [fz,] [mx, my,] mz)."""
        return [self.force, self.force, self.torque] if planar else [self.force] * 3 + [self.torque] * 3

    def cost(self, objective: str, joint_types: Sequence[str] = ()) -> str:
        """The unit of the Optimise tab's cost: V = τᵀτ (torque), Σ f_n² (min_squeeze) or the least margin
        (max_margin, a force: each constraint row is in force units)."""
        if objective == "min_squeeze":
            return f"{_compound(self.force)}²"
        if objective == "max_margin":
            return self.force
        kinds = set(joint_types) or {"revolute"}
        if kinds == {"prismatic"}:
            return f"{_compound(self.force)}²"
        if kinds == {"revolute"}:
            return f"({self.torque})²"
        return f"({self.torque})² and {_compound(self.force)}² (revolute and prismatic joints' terms)"


def joint_types(model: Mapping[str, Any]) -> list[str]:
    """Each joint's type ("revolute" or "prismatic"), in the order of q."""
    return [str(j.get("type", "revolute")) for j in model.get("joints", []) if isinstance(j, Mapping)]


def with_unit(text: str, unit: str) -> str:
    """``text`` followed by its unit in parentheses (``""``: no unit, ``text`` alone)."""
    return f"{text} ({unit})" if unit else text


def values_with_units(values: Iterable[str], units: Sequence[str]) -> str:
    """Numbers (as text) with their units: ``(a, b, c) N`` when they share one, else each run of one
    unit followed by it, ``(a, b, c N; d, e, f N·mm)``; a missing unit is left out.

    >>> values_with_units(["1", "-2"], ["N", "N"]), values_with_units(["1", "2", "0.5"], ["mm", "mm", "rad"])
    ('(1, -2) N', '(1, 2 mm; 0.5 rad)')
    """
    values = list(values)
    units = list(units)[: len(values)] + [""] * (len(values) - len(units))
    if len(set(units)) <= 1:
        unit = units[0] if units else ""
        return f"({', '.join(values)})" + (f" {unit}" if unit else "")
    runs: list[tuple[str, list[str]]] = []
    for v, u in zip(values, units):
        if runs and runs[-1][0] == u:
            runs[-1][1].append(v)
        else:
            runs.append((u, [v]))
    return "(" + "; ".join(f"{', '.join(vs)} {u}".rstrip() for u, vs in runs) + ")"

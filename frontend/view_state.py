"""What a tab shows, as data: the :class:`ViewState` its panels write and its tab reads, and the
:class:`ForceFrame` a redraw hands to the scene and the contact table.

This module imports nothing of the explorer's: the scene (:mod:`grasp_explorer.frontend.scene`), the
session, the panels and the tab all use it, and it uses none of them.

* :class:`Arrows`: which force arrows are drawn (the Explore tab's choices).
* :class:`ViewState`: the arrows, the label groups switched on, the comparison with the optimum and the
  basis the coordinates are shown in; one per tab.
* :class:`ContactRow`: one line of the contact-force table (the friction margin of one contact).
* :class:`ForceFrame`: the forces of one picture: t (eq. 31, or a transient's sample), the load share
  t_p = −G_K^R w (eq. 31's first term), the contact rows of t and the optimum's t to compare with,
  computed once per redraw.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

#: The arrow families, in drawing order, with their panel names.
FAMILIES = (("t_p", "load share t_p"), ("t", "total force t"), ("E", "active basis E"), ("P", "preload basis P"))
#: Label groups the user can switch on and off (Labels folder).
LABEL_GROUPS = (("contacts", "contacts"), ("joints", "joints"), ("fixed", "fixed links"), ("links", "moving links"),
                ("forces", "basis forces E/P"), ("magnitudes", "force magnitudes"))
#: Label groups hidden until the user asks (the joints already name the moving links' places).
LABELS_OFF = ("links", "magnitudes")
#: A friction cone's states (:attr:`ContactRow.state`), with their legend text.
CONE_STATES = (("inside", "inside (pushes)"), ("boundary", "on its surface / no force"), ("outside", "outside (slips)"),
               ("pulling", "pulling"))
#: The bases y and z can be shown in: the engine's (orthonormal) and the paper's printed one.
COORDINATES = ("engine", "paper")


def default_labels() -> dict[str, bool]:
    """Every label group, on or off as a new tab shows it."""
    return {key: key not in LABELS_OFF for key, _ in LABEL_GROUPS}


@dataclass(frozen=True)
class Arrows:
    """Which arrows to draw (the Explore tab's choices)."""

    shown: frozenset[str]  # keys of FAMILIES
    basis: str  # "all", or one basis vector: "E1", "P2", ...
    gain: float
    #: A fixed arrow scale: force units per scene unit of arrow beyond its stub (the scene is 2 units
    #: across), the same for every picture, so that a change of |t| shows as a change of length; None:
    #: each picture scaled to its largest force (at ``gain``).  It scales t, t_p, the optimum and their
    #: torques, not the basis vectors E and P (directions, each drawn to its own size).
    scale: Optional[float] = None


#: The smallest fixed arrow scale (force units per scene unit) a field or a presenter may set.
MIN_ARROW_SCALE = 1e-9

#: What a new tab draws: the total force t, every basis vector, at unit gain.
DEFAULT_ARROWS = Arrows(shown=frozenset({"t"}), basis="all", gain=1.0)


@dataclass
class ViewState:
    """What one tab shows besides the system itself: panels write it, the tab and the scene read it.

    ``arrows``: the arrow families and basis vector drawn (Explore tab); ``labels``: each label group
    on or off (View panel); ``compare_t``: the optimum over ker G drawn beside t (Optimise tab), or
    None; ``coordinates``: the basis y and z are shown in ("engine" or "paper", Explore tab).
    """

    arrows: Arrows = DEFAULT_ARROWS
    labels: dict[str, bool] = field(default_factory=default_labels)
    compare_t: Optional[np.ndarray] = None
    coordinates: str = "engine"

    def label_on(self, group: str) -> bool:
        """Whether the labels of ``group`` are shown."""
        return bool(self.labels.get(group, False))


@dataclass
class ContactRow:
    """One line of the contact-force table."""

    name: str
    model: str
    normal_force: float
    tangential_force: float
    torque: float
    #: Angle (rad) from the force to the friction-cone surface: > 0 inside, < 0 outside;
    #: for a frictionless contact, the normal force itself.
    margin: float
    inside: bool

    @property
    def state(self) -> str:
        """The cone's state, one of :data:`CONE_STATES`' keys (its colour in the scene and the table):
        ``inside`` (pushing, strictly inside its cone), ``boundary`` (on the cone's surface, or no
        force at all: the apex), ``outside`` (pushing but slipping) or ``pulling`` (adhesive)."""
        if self.inside:
            return "boundary" if self.margin <= 0.0 else "inside"
        return "pulling" if self.normal_force < 0.0 else "outside"


@dataclass(frozen=True)
class ForceFrame:
    """The forces one picture shows, computed once per redraw and given to the scene and the table.

    ``t``: the contact forces drawn (eq. 31 for the sliders, or a transient's sample); ``t_p``: the
    load share −G_K^R w (eq. 31's first term, drawn with ``t`` and used for the arrows' scale);
    ``rows``: the contact rows of ``t`` (friction margins, the cones' colours); ``compare_t``: the
    optimum over ker G drawn in thin arrows beside ``t``, or None.
    """

    t: np.ndarray
    t_p: np.ndarray
    rows: Sequence[ContactRow]
    compare_t: Optional[np.ndarray] = None


def basis_choices(e: int, p: int) -> list[str]:
    """The Explore tab's *Basis vector* choices for a system with ``e`` active and ``p`` preload basis
    vectors (Bicchi eq. 25, 27): "all", then E1 … Ee, then P1 … Pp."""
    return ["all"] + [f"E{k + 1}" for k in range(e)] + [f"P{k + 1}" for k in range(p)]

"""What the scene reads of the system it draws: :class:`SceneSource`, a protocol the tab's
:class:`~grasp_explorer.frontend.session.Session` satisfies as it is (the scene imports no session).
"""

from __future__ import annotations

from typing import Any, Optional, Protocol

import numpy as np


class SceneSource(Protocol):
    """The model and its analysis, as the scene draws them at rest.

    ``model``: the model document (``object``, ``contacts``, ``joints``, ``view``, maybe ``robot``); ``system``: the
    engine's system (its ``geometry``, ``layout``, ``units``); ``decomposition``: Bicchi 1993's
    decomposition of it (E, P, G_K^R), or None for a draft; ``planar``: whether the model moves in a plane.
    """

    @property
    def model(self) -> dict: ...

    @property
    def system(self) -> Any: ...

    @property
    def drawn_model(self) -> dict:
        """The model as drawn: ``model``, or a robot model expanded into links and joints (its contacts'
        ``link`` their bodies)."""

    @property
    def robot(self) -> Optional[Any]:
        """A robot model's posed URDF (:class:`~grasp_explorer.engine.robot.PosedRobot`), else None."""

    @property
    def decomposition(self) -> Optional[Any]: ...

    @property
    def planar(self) -> bool: ...

    def spatial(self, v: Any) -> np.ndarray:
        """An object motion or wrench as six spatial components (a planar one padded)."""

    def response(self) -> Any:
        """The response to the sliders: its ``t`` is eq. 31's contact forces."""

    def load_share(self) -> np.ndarray:
        """The particular solution t_p = −G_K^R w (Bicchi 1993 eq. 31's first term)."""

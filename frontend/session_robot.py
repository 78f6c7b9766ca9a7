"""What a session draws of a robot model (README "Robots in the explorer"): the posed URDF, the expanded
model the scene draws and the animations move, and an uploaded robot's meshes.  A mixin of
:class:`~grasp_explorer.frontend.session.Session` (which gives it ``model``, ``system`` and ``_drawn``)."""

from __future__ import annotations

from typing import Any, Callable, Optional

from grasp_explorer.engine import Model
from grasp_explorer.engine.robot import pose_robot


class SessionRobot:
    """The robot of the session's model, and the model as it is drawn."""

    model: dict
    system: Any
    _drawn: Optional[tuple]

    @property
    def robot(self) -> Optional[Any]:
        """A robot model's posed URDF (:class:`~grasp_explorer.engine.robot.PosedRobot`), None otherwise."""
        return self._drawn_pair()[0]

    @property
    def robot_meshes(self) -> Optional[Callable[[str], Any]]:
        """An uploaded robot's meshes by URDF file name, when the model is on the robot uploaded last
        (:func:`~grasp_explorer.frontend.uploads.uploaded_meshes`); None otherwise (a shipped robot's
        meshes are files)."""
        from .uploads import uploaded_meshes

        return uploaded_meshes(self)

    @property
    def drawn_model(self) -> dict:
        """The model as the scene draws and the animations move it: the document itself, or for a robot
        model (one with a ``robot`` section) the expanded version-1 model its URDF stands for (its links
        and joints at the configuration, each contact's ``link`` its body: README "Robots"), built once
        per state.  The document (:attr:`model`) stays what is edited, downloaded and shared."""
        return self._drawn_pair()[1]

    def _drawn_pair(self) -> tuple[Optional[Any], dict]:
        doc, system = self.model, self.system
        cached = self._drawn
        if cached is not None and cached[0] is doc and cached[1] is system:
            return cached[2]
        pair: tuple[Optional[Any], dict] = (None, doc)
        if isinstance(doc, dict) and doc.get("robot") is not None:
            posed = getattr(system, "robot", None)
            if posed is None:  # a draft (no contacts): pose it here (the URDF is parsed once, cached)
                posed = pose_robot(Model.model_validate(doc))
            expanded = posed.expanded.model_dump(exclude_none=True)
            drawn = {k: v for k, v in doc.items() if k != "robot"}
            drawn["links"], drawn["joints"] = expanded.get("links", []), expanded.get("joints", [])
            drawn["contacts"] = [{**c, "link": posed.body.get(c.get("link"), c.get("link"))}
                                 for c in doc.get("contacts") or []]
            pair = (posed, drawn)
        self._drawn = (doc, system, pair)
        return pair

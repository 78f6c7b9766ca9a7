"""The 3-D scene of one tab: the object, contacts, mechanism, force arrows, friction cones, labels, gizmo, camera.

The scene is drawn in display units, :attr:`Scene.k` per model length unit, so that its bounding
box is 2 units across (:attr:`Scene.extent`) whatever the model's length unit; glyphs scale with
:attr:`Scene.scale`.  Arrows are forces on the object at their contact, drawn outside the object: a
push ends at the contact, a pull starts there; either stops just outside the friction cone so that the
direction reads, and every arrow is at least :data:`ARROW_STUB` long (longer means larger).

The rooms: :mod:`.style` (colours and every number of the drawing, :class:`SceneStyle`), :mod:`.nodes`
(the node set and the few viser internals it needs), :mod:`.mechanism` (object, links, joints, fixed
blocks, contacts, posing, the ghost), :mod:`.arrows` (the arrow rule, pure numpy), :mod:`.forces` (the
arrows of a :class:`~grasp_explorer.frontend.view_state.ForceFrame`), :mod:`.labels` (the layout, with the
pure :func:`place_labels`), :mod:`.picture` (the drawing as primitives, for a vector figure),
:mod:`.camera` (views, fit, reset view, the projector), :mod:`.source` (what the scene reads of the session) and :mod:`.stage` (the :class:`Scene` composing them: lights, grid, gizmo).

The scene graph (stable names, so a redraw replaces nodes instead of stacking them):

* ``/world/object`` (its edges as a child) moves with Δu;
* ``/world/links/<link>`` one frame per moving link, posed by the forward kinematics; the link's
  solid body, its joints (``…/joints/<joint>``) and their labels are children, so a pose is one
  transform per link;
* ``/world/contacts/<contact>`` one frame per contact (sphere, friction cone as children),
  posed with its link; a contact's label is ``/world/links/<link>/contact_labels/<contact>`` (or
  ``/world/fixed/<link>/contact_labels/<contact>``): every label's parent is the identity at rest;
* ``/world/fixed/<link>`` boxes where each fixed link holds its contacts and joints;
* ``<label node>/leader`` a line from an element to its label, when the label had to go far;
* ``/world/lights/*`` the key, fill and back lights and the sky and ambient light;
* ``/world/forces/*``, ``/world/torques/*`` arrows whose points are updated in place;
* ``/world/ghost/<link>`` the set-point links (translucent), shown by :meth:`Scene.show_pose`.

:meth:`Scene.draw_static` records every node it makes and removes, after drawing, those of the
previous model that the new one lacks: nothing of a previous preset stays behind.
"""

from __future__ import annotations

from ..view_state import FAMILIES, LABEL_GROUPS, LABELS_OFF, Arrows, ContactRow, ForceFrame, ViewState
from .arrows import ArrowRule, arrow_rule, force_arrow, force_arrows
from .camera import Camera, CameraView, Projector, projector
from .labels import LabelSpot, place_labels
from .mechanism import ContactView
from .picture import Picture, scene_picture
from .source import SceneSource
from .stage import Scene
from .style import (ARROW_KEYS, ARROW_STUB, CHAIN_COLORS, COLORS, CONE_KEYS, FORCE_COLORS, DEFAULT_FOV, FIXED_BOX, FOV, LABEL_MARGIN_PX, LABEL_PX,
                    LABEL_SCALE, LEADER_PX, LIGHTS, LINK_ALONG_COS, LINK_CLEAR, NAMED_VIEWS, PANEL_PX, STYLE,
                    SceneStyle, basis_color, panel_cover)

__all__ = ["ARROW_KEYS", "ARROW_STUB", "CHAIN_COLORS", "COLORS", "CONE_KEYS", "FORCE_COLORS", "DEFAULT_FOV", "FAMILIES", "FIXED_BOX", "FOV", "LABEL_GROUPS",
           "LABEL_MARGIN_PX", "LABEL_PX", "LABEL_SCALE", "LABELS_OFF", "LEADER_PX", "LIGHTS", "LINK_ALONG_COS",
           "LINK_CLEAR", "NAMED_VIEWS", "PANEL_PX", "STYLE", "ArrowRule", "Picture", "Arrows", "Camera", "CameraView",
           "ContactRow", "ContactView", "ForceFrame", "LabelSpot", "Projector", "Scene", "SceneSource",
           "SceneStyle", "ViewState", "arrow_rule", "basis_color", "force_arrow", "force_arrows", "panel_cover",
           "place_labels", "projector", "scene_picture"]

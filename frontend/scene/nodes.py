"""The node set of one tab's scene: nodes added by name, kept when drawn again with the same arguments,
removed when a drawing no longer makes them, posed and updated in place; the only room of the scene
that touches viser's internals (:mod:`grasp_explorer.frontend.page` is the other user in the explorer).

:class:`NodeSet` records every node a drawing makes (:meth:`NodeSet.add`); :meth:`NodeSet.begin` and
:meth:`NodeSet.finish` bracket a drawing, so that nothing of a previous model stays behind.  The
functions below are the few messages viser's client API does not offer: a pose sending only what
changed, arrows' points updated in place, the initial camera of one client, a label's position sent again.
"""

from __future__ import annotations

import hashlib
from typing import Any, Optional

import numpy as np
import viser
from viser import _messages

from ..geometry import quaternion_matrix
from ..page import queue_of


def digest(value: Any) -> bytes:
    """A fingerprint of a node's arguments (arrays by dtype, shape and bytes)."""
    h = hashlib.blake2b(digest_size=16)

    def feed(v: Any) -> None:
        if isinstance(v, np.ndarray):
            h.update(f"a{v.dtype}{v.shape}".encode())
            h.update(np.ascontiguousarray(v).tobytes())
        elif isinstance(v, (tuple, list)):
            h.update(b"(")
            for x in v:
                feed(x)
            h.update(b")")
        elif isinstance(v, dict):
            h.update(b"{")
            for k in sorted(v):
                h.update(str(k).encode())
                feed(v[k])
            h.update(b"}")
        else:
            h.update(repr(v).encode())
    feed(value)
    return h.digest()


def alive(handle: Any) -> bool:
    """Whether ``handle``'s node is still in the scene (not removed)."""
    return handle is not None and not handle._impl.removed


def node_name(handle: Any) -> str:
    """The scene-graph name of ``handle``'s node."""
    return handle._impl.name


def shown(handle: Any) -> bool:
    """Whether ``handle``'s node is in the scene and visible (as last sent)."""
    return alive(handle) and bool(handle._impl.visible)


def hide(handle: Any) -> None:
    """Hide ``handle``'s node if it is shown (nothing is sent otherwise)."""
    if shown(handle):
        handle.visible = False


def registry(client: viser.ClientHandle) -> dict[str, Any]:
    """Every node of the client's scene, by name (viser's own table)."""
    return client.scene._handle_from_node_name


class NodeSet:
    """The nodes of the current drawing, by name, and the fingerprints of their arguments."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self.client = client
        self.nodes: dict[str, Any] = {}  # every node of the current model, by name
        self._keys: dict[str, bytes] = {}  # the fingerprint of each node's arguments (see add)
        self._previous: dict[str, Any] = {}  # while drawing: the nodes of the previous drawing
        self.fresh: set[str] = set()  # the nodes (re)created by the last drawing

    def add(self, kind: str, name: str, *args: Any, **kwargs: Any) -> Any:
        """``client.scene.add_<kind>(name, …)``, recorded as a node of the current model.

        Scene updates are diffs: a node drawn before with the same arguments is kept as it is
        (nothing is sent); only new or changed nodes go to the client."""
        # A label is kept and moved when only its position changed (the layout follows the view).
        movable = kind == "label" and "position" in kwargs
        key = digest((kind, args, {k: v for k, v in kwargs.items() if not (movable and k == "position")}))
        return self._add(kind, name, key, movable, args, kwargs)

    def add_keyed(self, kind: str, name: str, fingerprint: Any, *args: Any, **kwargs: Any) -> Any:
        """:meth:`add` with the caller's own ``fingerprint`` of the arguments (a large mesh that the caller
        knows unchanged is not hashed again)."""
        return self._add(kind, name, digest(("keyed", kind, fingerprint)), False, args, kwargs)

    def _add(self, kind: str, name: str, key: bytes, movable: bool, args: tuple, kwargs: dict) -> Any:
        existing = self.nodes.get(name) or self._previous.get(name)
        if existing is not None and self._keys.get(name) == key and not existing._impl.removed:
            self.nodes[name] = existing
            if movable:
                set_pose(existing, np.asarray(kwargs["position"], float), tuple(existing._impl.wxyz))
            return existing
        handle = getattr(self.client.scene, f"add_{kind}")(name, *args, **kwargs)
        self.nodes[name] = handle
        self._keys[name] = key
        self.fresh.add(name)
        return handle

    def begin(self) -> dict[str, Any]:
        """A new drawing starts: the nodes drawn so far become the previous ones (returned)."""
        old = self.nodes
        self._previous, self.nodes, self.fresh = old, {}, set()
        return old

    def finish(self, old: dict[str, Any], roots: tuple[str, ...]) -> None:
        """The drawing is done: the nodes of ``old`` it did not make again are removed, and so are the
        nodes left under ``roots`` that it did not draw (the empty parents viser creates for a path)."""
        for name, handle in old.items():  # what the new model lacks
            if name not in self.nodes and not handle._impl.removed:
                handle.remove()
        self._previous = {}
        self._keys = {name: key for name, key in self._keys.items() if name in self.nodes}
        live = set(self.nodes)
        ancestors = {n.rsplit("/", i)[0] for n in live for i in range(1, n.count("/"))}
        for name, handle in list(registry(self.client).items()):
            if handle._impl.removed or name in live or name in ancestors or name in roots:
                continue
            if name.startswith(tuple(r + "/" for r in roots)):
                handle.remove()

    def made(self, handles: list[Any]) -> frozenset[str]:
        """The names of ``handles`` that the last drawing (re)created."""
        return frozenset(node_name(h) for h in handles if node_name(h) in self.fresh)


def set_pose(handle: Any, position: Any, wxyz: Any) -> None:
    """Move a node, sending only what changed (cheaper than viser's setters' tolerance checks):
    ``position`` (3) and ``wxyz`` (4) are numpy vectors or sequences of floats."""
    impl = handle._impl
    if impl.removed:
        return
    position = tuple(position.tolist() if isinstance(position, np.ndarray) else map(float, position))
    wxyz = tuple(wxyz.tolist() if isinstance(wxyz, np.ndarray) else map(float, wxyz))
    cur_p, cur_q = impl.position, impl.wxyz
    queue = impl.api._queue_scene_message
    if position != tuple(cur_p.tolist()):
        cur_p[:] = position
        queue(_messages.SetPositionMessage(impl.name, position))
    if wxyz != tuple(cur_q.tolist()):
        cur_q[:] = wxyz
        queue(_messages.SetOrientationMessage(impl.name, wxyz))


def points_shape(handle: Any) -> tuple[int, ...]:
    """The shape of an arrows node's points."""
    return handle._impl.props.points.shape


def update_points(handle: Any, points: np.ndarray, colors: list) -> None:
    """An arrows node's ``points`` (same shape) and ``colors`` set in place, each sent only when it changed."""
    current = handle._impl.props.points
    if not np.array_equal(current, points):  # what viser's setter does, without its per-call type casts
        current[:] = points
        handle._queue_update("points", points)
    if getattr(handle, "_drawn_colors", None) != colors:
        handle.colors = np.asarray(colors, dtype=np.uint8)
        handle._drawn_colors = list(colors)


def resend_position(handle: Any, names: frozenset[str]) -> None:
    """Send the position of ``handle``'s node again if it is one of ``names`` and still in the scene."""
    impl = handle._impl if handle is not None else None
    if impl is not None and impl.name in names and not impl.removed:
        impl.api._queue_scene_message(_messages.SetPositionMessage(impl.name, tuple(float(v) for v in impl.position)))


def world_position(client: viser.ClientHandle, handle: Any) -> np.ndarray:
    """Where ``handle``'s node is in the world: its parents' poses applied, from the root down."""
    table = registry(client)
    chain, name = [], handle._impl.name
    while name:
        h = table.get(name)
        if h is not None and not h._impl.removed:
            chain.append(h._impl)
        name = name.rsplit("/", 1)[0]
    R, p = np.eye(3), np.zeros(3)
    for impl in reversed(chain):  # from the root down
        p = p + R @ np.asarray(impl.position, float)
        R = R @ quaternion_matrix(impl.wxyz)
    return p


def set_initial_camera(client: viser.ClientHandle, position: Any, target: Any, up: Any, fov: float) -> None:
    """Make the camera at ``position`` looking at ``target`` with ``up`` up the pose viser's "Reset View" returns to, for this client only.

    Viser keeps that pose in the client's initial-camera store, set by camera messages flagged
    ``initial`` (what :class:`viser.InitialCameraConfig` sends, but to every client).  A client whose
    store still holds viser's default also moves there as soon as its camera exists, so a tab that
    connects before the model is drawn still gets the fitted view.  Viser's message buffer keeps one
    message per redundancy key, and the key of a camera message ignores ``initial``: the live pose
    sent right after would cull these, so they get keys of their own."""
    queue: Optional[Any] = queue_of(client)
    if queue is None:  # tests' fake clients
        return
    for message in (_messages.SetCameraFovMessage(fov, initial=True),
                    _messages.SetCameraUpDirectionMessage(tuple(map(float, up)), initial=True),
                    _messages.SetCameraLookAtMessage(tuple(map(float, target)), initial=True),
                    _messages.SetCameraPositionMessage(tuple(map(float, position)), initial=True)):
        object.__setattr__(message, "_cached_redundancy_key", type(message).__name__ + "-initial")
        queue(message)


def node_pose(handle: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(position, rotation matrix)`` of ``handle``'s node in its parent's frame, as last sent."""
    impl = handle._impl
    return np.asarray(impl.position, float), quaternion_matrix(impl.wxyz)


def arrow_props(handle: Any) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """An arrows node's ``(points (n, 2, 3), colours (n, 3), shaft radius, head radius, head length)``."""
    props = handle._impl.props
    pts = np.asarray(props.points, float).reshape(-1, 2, 3)
    cols = np.asarray(props.colors, int)
    cols = np.broadcast_to(cols, (len(pts), 3)) if cols.ndim == 1 else cols.reshape(-1, 3)
    return pts, cols, float(props.shaft_radius), float(props.head_radius), float(props.head_length)


"""The scene split into rooms draws what the old single module drew (issue 23): every preset, one after
another, drawn by both on a viser server no client connects to, their nodes (names, kinds, properties,
poses, visibility) and the messages they queued compared at rest, after draw_forces and after show_pose.
Temporary: runs while tests/_old_scene.py (the module before the split) exists."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import viser

import _old_scene
from grasp_explorer.frontend.app import free_port
from grasp_explorer.frontend.scene import Arrows, Scene
from grasp_explorer.frontend.session import Session
from grasp_explorer.frontend.view_state import ViewState
from grasp_explorer.presets import preset_ids


class FakeClient:
    """What a Scene uses of a ``viser.ClientHandle``, on a server's own scene."""

    def __init__(self, server: viser.ViserServer) -> None:
        self._server = server
        self.scene, self.gui = server.scene, server.gui
        self.camera = type("FakeCamera", (), {})()
        self.client_id = 1


def plain(value):
    """A message's or a node's properties as nested tuples and arrays."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__,) + tuple((f.name, plain(getattr(value, f.name)))
                                              for f in dataclasses.fields(value) if not f.name.startswith("_"))
    if isinstance(value, (list, tuple)):
        return tuple(plain(v) for v in value)
    if isinstance(value, dict):
        return tuple((k, plain(value[k])) for k in sorted(value))
    if isinstance(value, np.ndarray):
        return np.asarray(value)
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def same(a, b, where: str) -> None:
    if isinstance(a, tuple) and isinstance(b, tuple):
        assert len(a) == len(b), f"{where}: length {len(a)} != {len(b)}\n{a}\n{b}"
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape and a.dtype == b.dtype, f"{where}: {a.shape}{a.dtype} != {b.shape}{b.dtype}"
        if a.dtype.kind in "fc":
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6, err_msg=where)
        else:
            np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)) and abs(a - b) <= 1e-6 * (1 + abs(a)), \
            f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


class Side:
    """One scene (old or new) on its own server, recording the messages it queues."""

    def __init__(self, new: bool) -> None:
        self.server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
        self.client = FakeClient(self.server)
        self.messages: list = []
        iface = self.server.scene._websock_interface
        original = iface.queue_message

        def record(message):
            self.messages.append(message)
            return original(message)
        iface.queue_message = record
        self.session = Session.from_preset(preset_ids()[0])
        self.view = ViewState()
        self.new = new
        if new:
            self.scene = Scene(self.client, self.session, self.view, lambda fn: fn, lambda event: None)
        else:
            self.scene = _old_scene.Scene(self.client, self.session, lambda fn: fn, lambda event: None)

    def nodes(self) -> dict:
        out = {}
        for name, h in self.client.scene._handle_from_node_name.items():
            impl = h._impl
            if impl.removed:
                continue
            out[name] = (type(h).__name__, plain(impl.props), np.asarray(impl.position, float),
                         np.asarray(impl.wxyz, float), bool(impl.visible))
        return out

    def take(self) -> list:
        msgs, self.messages = self.messages, []
        return [plain(m) for m in msgs]

    def draw_forces(self, t, arrows, where=None, peak=None, compare=None):
        if self.new:
            self.scene.draw_forces(self.session.force_frame(t, compare), arrows, where, peak)
        else:
            self.scene.draw_forces(t, arrows, where, peak, compare)

    def show_pose(self, dq, du, t, arrows, ghost, peak):
        if self.new:
            self.scene.show_pose(dq, du, self.session.force_frame(t), arrows, ghost, peak)
        else:
            self.scene.show_pose(dq, du, t, arrows, ghost, peak)

    def labels(self) -> dict:
        return dict(self.view.labels) if self.new else dict(self.scene.label_on)

    def close(self) -> None:
        self.scene.closed = True
        self.server.stop()


@pytest.fixture(scope="module")
def sides():
    pair = (Side(False), Side(True))
    yield pair
    for side in pair:
        side.close()


def compare(sides, step: str) -> None:
    old, new = sides
    a, b = old.nodes(), new.nodes()
    assert sorted(a) == sorted(b), f"{step}: nodes only old {sorted(set(a) - set(b))}, only new {sorted(set(b) - set(a))}"
    for name in a:
        same(plain(a[name]), plain(b[name]), f"{step} {name}")
    ma, mb = old.take(), new.take()
    assert [m[0] for m in ma] == [m[0] for m in mb], f"{step}: message kinds differ"
    for i, (x, y) in enumerate(zip(ma, mb)):
        same(x, y, f"{step} message {i}")
    assert old.labels() == new.labels(), step


def both(sides, fn) -> None:
    for side in sides:
        fn(side)


@pytest.mark.parametrize("pid", preset_ids())
def test_old_and_new_scene_draw_the_same_nodes(sides, pid):
    both(sides, lambda s: s.session.load_preset(pid))
    both(sides, lambda s: s.scene.draw_static(camera=True))
    compare(sides, f"{pid} at rest")
    s0 = sides[0].session
    if s0.decomposition is None:
        return
    rng = np.random.default_rng(3)
    y = rng.normal(scale=0.5, size=s0.dims["e"])
    for side in sides:
        side.session.y = y.copy()
    t = s0.response().t
    every = Arrows(shown=frozenset({"t", "t_p", "E", "P"}), basis="all", gain=1.3)
    both(sides, lambda s: s.scene.set_labels("magnitudes", True))
    both(sides, lambda s: s.draw_forces(t, every, compare=0.8 * t))
    compare(sides, f"{pid} draw_forces")
    resp = s0.response()
    dq = np.asarray(resp.dq if resp.dq_actual is None else resp.dq_actual, float)
    dq = dq / max(float(np.abs(dq).max(initial=0.0)), 1e-12) * 0.3 if dq.size else dq
    du = np.full(6, 0.01)
    tp = s0.load_share()
    peak = max(float(np.abs(t).max()), float(np.abs(tp).max()), 1e-12)
    for a in (0.3, 0.7):
        both(sides, lambda s: s.show_pose(a * dq, a * du, tp + a * (t - tp), every, 0.5 * dq, peak))
        compare(sides, f"{pid} show_pose {a}")
    both(sides, lambda s: s.show_pose(dq, du, t, every, None, None))
    compare(sides, f"{pid} show_pose without ghost")
    where = {c["name"]: np.full(3, 0.1 * i) for i, c in enumerate(s0.model["contacts"][:2])}
    one = Arrows(shown=frozenset({"t", "E"}), basis="E1", gain=0.7)
    both(sides, lambda s: s.scene.clear_ghost())
    both(sides, lambda s: s.scene.draw_rest())
    both(sides, lambda s: s.draw_forces(t, one, where=where, peak=2 * peak))
    compare(sides, f"{pid} draw_forces where")
    both(sides, lambda s: s.scene.set_labels("links", True))
    both(sides, lambda s: s.scene.set_labels("magnitudes", False))
    both(sides, lambda s: s.scene.set_labels("forces", False))
    compare(sides, f"{pid} set_labels")
    both(sides, lambda s: s.scene.draw_static(camera=False))
    both(sides, lambda s: s.draw_forces(t, one))
    compare(sides, f"{pid} redrawn")
    for view in ("front", "side", "top", "model", "fit"):
        both(sides, lambda s: s.scene.set_camera(s.scene.named_view(view), reset=True))
        compare(sides, f"{pid} view {view}")
        same(plain(dataclasses.astuple(sides[0].scene.named_view(view))),
             plain(dataclasses.astuple(sides[1].scene.named_view(view))), f"{pid} view {view}")
    assert [(sp.group, sp.text) for sp in sides[0].scene.labels] == [(sp.group, sp.text) for sp in sides[1].scene.labels]
    same(plain([p for _, _, p in sides[0].scene.label_points()]), plain([p for _, _, p in sides[1].scene.label_points()]),
         f"{pid} label points")
    both(sides, lambda s: s.scene.set_labels("forces", True))
    both(sides, lambda s: s.scene.set_labels("links", False))


def test_the_old_scene_draws_the_pinned_nodes():
    """The pins of tests/scene_nodes.jsonl (written from the new scene) hold for the old one too."""
    from test_scene_frames import PINS, check_pins, pinned_nodes, read_pins

    def old_scene(client, session):
        scene = _old_scene.Scene(client, session, lambda fn: fn, lambda event: None)
        return scene, scene.draw_forces, scene.show_pose
    check_pins(pinned_nodes(old_scene), read_pins(PINS.read_text(encoding="utf-8").splitlines()))

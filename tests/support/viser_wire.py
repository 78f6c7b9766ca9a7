"""A scripted Viser client: speaks the browser's wire protocol through the explorer's websocket relay.

Used by the load test (``tests/test_classroom_load.py``) and the classroom
benchmark (``bench/bench_classroom.py``; bench scripts put ``tests/`` on
``sys.path``).  No browser is involved, but every byte goes where a browser's
would: ``ws://HOST:PORT/`` of the main HTTP port (``frontend/web.py`` relays it
to Viser's internal loopback port), with the subprotocol
``viser-v<viser.__version__>`` the stock client offers.

The wire format (viser 1.1.1; read from ``viser/infra/_infra.py``,
``viser/infra/_messages.py`` and the client sources
``viser/client/src/WebsocketClientWorker.ts``, ``BinaryMessageDecode.ts``):

* server → client: one binary frame per *window* of messages (several messages
  batched) in a hybrid layout::

      [8 bytes]  size of the msgpack payload once decompressed (little-endian uint64)
      [8 bytes]  size of the zstd-compressed payload (little-endian uint64)
      [N bytes]  zstd(msgpack({"messages": [...], "timestampSec": t, "binaryBufferLengths": [...]}))
      [P bytes]  zero padding to 8-byte alignment, then the raw binary buffers, each 8-byte aligned

  Every numpy array of a message is replaced in the msgpack by a placeholder
  ``{"__binary_index": i, "dtype": "<f4"}`` pointing into the raw section.
  Viser's Python side has the *encoder* only (``_message_producer``); the
  decoder is the client's TypeScript, transcribed in :func:`decode_frame`
  (placeholders become read-only numpy views).  Each message is a dict whose
  ``"type"`` is the message class name (``GuiSliderMessage``, ``GuiUpdateMessage``,
  ``SetPositionMessage``, ...).
* client → server: one binary frame per message, plain msgpack of the message
  dict (``msgpack.encode(message)`` in the worker); the server decodes it with
  :meth:`viser.infra.Message.deserialize`.  :func:`encode_message` builds the
  dict with viser's own message classes and ``as_serializable_dict``.
* a client becomes a *session* only when the server receives its first
  ``ViewerCameraMessage`` (viser calls the connect callbacks then, which build
  the explorer's ``Tab``); the browser sends one as soon as its canvas is up,
  and so does :meth:`WireClient.connect`.
* a GUI input change, and a **button click**, is
  ``GuiUpdateMessage(uuid, {"value": v})``; for a button ``v`` is ``True``
  (``components/Button.tsx``; viser fires ``on_click`` for a button even
  though its value does not change).  The server sends property changes the
  same way (``{"_markdown": "..."}``, ``{"value": 0.5}``, ``{"options": [...]}``)
  and removes elements with ``GuiRemoveMessage``.

:class:`WireClient` keeps a registry of the GUI elements (uuid → :class:`GuiElement`)
and of the scene nodes (name → :class:`SceneNode`) as the browser would, and
the sync helpers tests need: :meth:`~WireClient.set_value` / :meth:`~WireClient.click`
by label, :meth:`~WireClient.wait_for_element`, :meth:`~WireClient.wait_for_markdown`,
:meth:`~WireClient.markdown`, and :meth:`~WireClient.server_id` (the server's
client id: viser stamps it as the ``owner`` of a tab's own scene nodes, ``""``
marking the shared ones).  One reader thread per client decodes frames as they
arrive; :meth:`~WireClient.pause_reading` makes it a tab that stops reading (TCP
flow control then pushes back on the server), :meth:`~WireClient.abort` drops
the connection without a close frame, and ``track = False`` makes it only count
frames (a cheap load generator).
"""

from __future__ import annotations

import re

import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Optional

import msgspec.msgpack
import numpy as np
import viser
import websockets
import zstandard
from viser import _messages as M
from websockets.sync.client import connect as ws_connect
from .waits import wait_s

SUBPROTOCOL = f"viser-v{viser.__version__}"
#: The same limit as viser's server and the explorer's relay.
MAX_FRAME = 50 * 1024 * 1024


# ----------------------------------------------------------------------------- wire format
def decode_frame(frame: bytes, decompressor: Optional[zstandard.ZstdDecompressor] = None) -> list[dict[str, Any]]:
    """The messages of one server → client frame (see the module docstring), binary buffers as numpy views."""
    if len(frame) < 16:
        raise ValueError(f"frame of {len(frame)} bytes: shorter than its header")
    inner_size = int.from_bytes(frame[0:8], "little")
    compressed_size = int.from_bytes(frame[8:16], "little")
    if 16 + compressed_size > len(frame):
        raise ValueError("frame shorter than its compressed payload")
    dctx = decompressor or zstandard.ZstdDecompressor()
    inner = dctx.decompress(frame[16:16 + compressed_size], max_output_size=inner_size)
    data = msgspec.msgpack.decode(inner)
    lengths = data.get("binaryBufferLengths") or ()
    messages = data["messages"]
    if lengths:
        offsets, offset = [], 16 + compressed_size
        for n in lengths:
            offset += (8 - offset % 8) % 8
            offsets.append(offset)
            offset += n
        view = memoryview(frame)
        for message in messages:
            _replace_placeholders(message, view, offsets, lengths)
    return messages


def _replace_placeholders(obj: Any, buf: memoryview, offsets: list[int], lengths: list[int]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            i = obj["__binary_index"]
            try:
                dtype = np.dtype(obj["dtype"])
            except TypeError:  # as the client does: raw bytes for a dtype it does not know
                dtype = np.dtype("|u1")
            return np.frombuffer(buf, dtype=dtype, count=lengths[i] // dtype.itemsize, offset=offsets[i])
        for k, v in obj.items():
            obj[k] = _replace_placeholders(v, buf, offsets, lengths)
    elif isinstance(obj, list):
        for k, v in enumerate(obj):
            obj[k] = _replace_placeholders(v, buf, offsets, lengths)
    return obj


def encode_message(message: M.Message) -> bytes:
    """A client → server frame, as the browser's worker sends it: ``msgpack.encode(message dict)``."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


def camera_message(width: int = 1400, height: int = 900) -> M.ViewerCameraMessage:
    """A plausible first camera report (what the browser sends once its canvas exists)."""
    return M.ViewerCameraMessage(wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 3.0), fov=1.3, near=0.01,
                                 far=1000.0, image_height=height, image_width=width, look_at=(0.0, 0.0, 0.0),
                                 up_direction=(0.0, 0.0, 1.0))


def shown_text(markdown: str) -> str:
    """``markdown`` with its backslash escapes undone (``\\-0\\.5`` reads ``-0.5``): the text a page shows."""
    return re.sub(r"\\([!-/:-@\[-`{-~])", r"\1", markdown)


# ----------------------------------------------------------------------------- registries
@dataclass
class GuiElement:
    """One GUI element as the client knows it."""

    uuid: str
    type: str  # the creating message's class name, e.g. "GuiSliderMessage"
    container_uuid: str
    props: dict[str, Any]
    value: Any = None
    updated: float = field(default_factory=time.monotonic)

    @property
    def label(self) -> Optional[str]:
        return self.props.get("label")

    @property
    def content(self) -> Optional[str]:
        """A markdown element's text (``None`` for other elements)."""
        return self.props.get("_markdown")

    @property
    def kind(self) -> str:
        """``"slider"``, ``"button"``, ``"markdown"``, ``"dropdown"``, ... (the type without Gui/Message)."""
        return self.type.removeprefix("Gui").removesuffix("Message").lower()


@dataclass
class SceneNode:
    """One scene node (the effective variant of its name)."""

    name: str
    type: str
    props: dict[str, Any]
    owner: str = ""
    position: Optional[tuple] = None
    wxyz: Optional[tuple] = None
    updates: int = 0  # how many position/orientation/prop updates it received


class WireError(AssertionError):
    """Something a test waited for did not happen (an AssertionError, so pytest shows it as a failure)."""


# ----------------------------------------------------------------------------- the client
class WireClient:
    """One scripted browser tab on the explorer (see the module docstring).

    Registries are updated by the reader thread under :attr:`cond`; the helpers
    below may be called from any thread.
    """

    def __init__(self, url: str, *, name: str = "", open_timeout: float = 20.0) -> None:
        ws_url = url.replace("http://", "ws://").replace("https://", "wss://")
        base, query = ws_url.split("?", 1) if "?" in ws_url else (ws_url, None)
        ws_url = base.rstrip("/") + "/" + (f"?{query}" if query is not None else "")  # the page's query, passed on
        self.url = ws_url
        self.name = name
        self.cond = threading.Condition()
        self.gui: dict[str, GuiElement] = {}
        self.scene: dict[str, SceneNode] = {}
        self.frames = 0
        self.messages = 0
        self.bytes = 0
        self.message_types: dict[str, int] = {}
        #: Keep the registries up to date (decode every frame).  Set it to False on a client that only
        #: needs to generate load (a bench's animating sessions): frames are then counted, not decoded.
        self.track = True
        self.replay_done = False
        self.closed = False
        self.close_reason: Optional[str] = None
        self.error: Optional[BaseException] = None
        #: Every markdown text this client ever received (for cross-talk checks), oldest first.
        self.markdown_history: list[str] = []
        #: Every ``(label, value)`` the server gave a GUI input (on creation or update), oldest first.
        self.value_history: list[tuple[Optional[str], Any]] = []
        self._listeners: list[Callable[[dict[str, Any]], None]] = []
        self._reading = threading.Event()
        self._reading.set()
        self._send_lock = threading.Lock()
        self._dctx = zstandard.ZstdDecompressor()
        self.ws = ws_connect(ws_url, subprotocols=[SUBPROTOCOL], max_size=MAX_FRAME, compression=None,
                             open_timeout=open_timeout, close_timeout=2)
        self._reader = threading.Thread(target=self._read, name=f"wire-{name or id(self)}", daemon=True)
        self._reader.start()

    # ------------------------------------------------------------------ lifecycle
    @classmethod
    def connect(cls, url: str, *, name: str = "", ready_timeout: Optional[float] = 30.0) -> "WireClient":
        """Open a tab: connect, report a camera (which makes the server build the session) and, unless
        ``ready_timeout`` is None, wait until the panel shows the model's dims."""
        c = cls(url, name=name)
        c.send(camera_message())
        if ready_timeout is not None:
            c.wait_for_markdown("dims: t=", timeout=ready_timeout)
        return c

    def close(self) -> None:
        """Close like a browser tab does: a websocket close frame, then the TCP connection."""
        try:
            self.ws.close()
        except Exception:  # noqa: BLE001 - already gone
            pass
        self._reading.set()  # a paused reader must see the end
        self._reader.join(timeout=5)

    def abort(self) -> None:
        """Drop the TCP connection without a close frame (a crashed tab, a pulled cable)."""
        sock = self.ws.socket
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")  # RST
        except OSError:
            pass
        try:
            sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        sock.close()
        self._reading.set()
        self._reader.join(timeout=5)

    def pause_reading(self) -> None:
        """Stop reading frames (a frozen tab, a sleeping laptop): the websocket library stops reading the
        socket once its small queue is full, so TCP flow control pushes back on the server."""
        self._reading.clear()

    def resume_reading(self) -> None:
        self._reading.set()

    def __enter__(self) -> "WireClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ receiving
    def _read(self) -> None:
        try:
            for frame in self.ws:
                self._reading.wait()
                if isinstance(frame, str):
                    continue
                if not self.track:
                    with self.cond:
                        self.frames += 1
                        self.bytes += len(frame)
                    continue
                messages = decode_frame(frame, self._dctx)
                with self.cond:
                    self.frames += 1
                    self.bytes += len(frame)
                    for m in messages:
                        self._apply(m)
                    self.cond.notify_all()
                for listener in list(self._listeners):
                    for m in messages:
                        listener(m)
        except websockets.ConnectionClosed as exc:
            self.close_reason = f"{exc.rcvd.code if exc.rcvd else 'no close frame'}"
        except OSError as exc:  # our own abort()
            self.close_reason = f"socket: {exc}"
        except BaseException as exc:  # noqa: BLE001 - surfaced through .error
            self.error = exc
        finally:
            with self.cond:
                self.closed = True
                self.cond.notify_all()

    def _apply(self, m: dict[str, Any]) -> None:
        t = m.get("type", "?")
        self.messages += 1
        self.message_types[t] = self.message_types.get(t, 0) + 1
        if t == "GuiUpdateMessage":
            el = self.gui.get(m["uuid"])
            if el is None:
                return
            for k, v in m["updates"].items():
                if k == "value":
                    el.value = v
                    self.value_history.append((el.label, v))
                else:
                    el.props[k] = v
                    if k == "_markdown":
                        self.markdown_history.append(v)
            el.updated = time.monotonic()
        elif t == "GuiRemoveMessage":
            self.gui.pop(m["uuid"], None)
        elif t.startswith("Gui") and "container_uuid" in m and "props" in m:  # a GuiComponentMessage
            el = GuiElement(m["uuid"], t, m["container_uuid"], dict(m["props"]), m.get("value"))
            self.gui[el.uuid] = el
            if el.content is not None:
                self.markdown_history.append(el.content)
            if el.value is not None:
                self.value_history.append((el.label, el.value))
        elif t == "ReplayDoneMessage":
            self.replay_done = True
        elif t == "RemoveSceneNodeMessage":
            self.scene.pop(m["name"], None)
        elif t == "SetPositionMessage":
            node = self.scene.get(m["name"])
            if node is not None:
                node.position, node.updates = tuple(m["position"]), node.updates + 1
        elif t == "SetOrientationMessage":
            node = self.scene.get(m["name"])
            if node is not None:
                node.wxyz, node.updates = tuple(m["wxyz"]), node.updates + 1
        elif t == "SceneNodeUpdateMessage":
            node = self.scene.get(m["name"])
            if node is not None:
                node.props.update(m["updates"])
                node.updates += 1
        elif "name" in m and "props" in m and t.endswith("Message"):  # a SceneNodeMessage (creation)
            self.scene[m["name"]] = SceneNode(m["name"], t, m["props"], m.get("owner", ""))

    def add_listener(self, fn: Callable[[dict[str, Any]], None]) -> None:
        """Call ``fn(message)`` (from the reader thread) for every message received from now on."""
        self._listeners.append(fn)

    # ------------------------------------------------------------------ queries
    def elements(self, kind: Optional[str] = None) -> list[GuiElement]:
        with self.cond:
            return [e for e in self.gui.values() if kind is None or e.kind == kind]

    def find(self, label: str, *, kind: Optional[str] = None, exact: bool = False) -> Optional[GuiElement]:
        """The GUI element whose label is ``label`` (or starts with it unless ``exact``), the newest if several."""
        with self.cond:
            return self._find(label, kind, exact)

    def _find(self, label: str, kind: Optional[str], exact: bool) -> Optional[GuiElement]:
        hits = [e for e in self.gui.values() if e.label is not None and (kind is None or e.kind == kind)
                and (e.label == label if exact else e.label.startswith(label))]
        return hits[-1] if hits else None

    def markdowns(self) -> list[str]:
        with self.cond:
            return [e.content for e in self.gui.values() if e.content is not None]

    def markdown(self, containing: str) -> Optional[str]:
        """The latest content of the markdown element whose text contains ``containing`` (None if none)."""
        with self.cond:
            return self._markdown(containing)

    def _markdown(self, containing: str) -> Optional[str]:
        """The content of a markdown element whose text as shown (Markdown's backslash escapes undone:
        the explorer escapes every number's ``-`` and ``.``) contains ``containing``."""
        for e in self.gui.values():
            if e.content is not None and (containing in e.content or containing in shown_text(e.content)):
                return e.content
        return None

    def server_id(self, timeout: float = 10.0) -> int:
        """The id the server gave this client (the owner of its own scene nodes), once a node has arrived."""
        owner = self.wait(lambda: next((n.owner for n in self.scene.values() if n.owner), None), timeout,
                          "a scene node of this client's own")
        return int(owner)

    def value(self, label: str, *, exact: bool = False) -> Any:
        el = self.find(label, exact=exact)
        if el is None:
            raise WireError(f"{self.name}: no GUI element labelled {label!r}")
        return el.value

    # ------------------------------------------------------------------ waiting
    def wait(self, predicate: Callable[[], Any], timeout: float = 10.0, what: str = "condition") -> Any:
        """Wait (on the registry's condition) until ``predicate()`` — called with the lock held — is truthy."""
        timeout = wait_s(timeout)  # scaled by $GRASP_EXPLORER_TEST_WAIT_FACTOR, as the browser tests' waits
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                result = predicate()
                if result:
                    return result
                if self.error is not None:
                    raise WireError(f"{self.name}: the reader failed: {self.error!r}") from self.error
                left = deadline - time.monotonic()
                if left <= 0 or self.closed:
                    state = f"connection closed ({self.close_reason})" if self.closed else f"{timeout:.1f} s"
                    raise WireError(f"{self.name}: {what} not met ({state}); {self._summary()}")
                self.cond.wait(min(left, 0.5))

    def _summary(self) -> str:
        texts = [e.content.split("\n")[0][:60] for e in self.gui.values() if e.content]
        return (f"{self.frames} frames, {len(self.gui)} GUI elements, {len(self.scene)} scene nodes; "
                f"markdown: {texts[:4]}")

    def wait_for_element(self, label: str, *, kind: Optional[str] = None, exact: bool = False,
                         timeout: float = 10.0) -> GuiElement:
        return self.wait(lambda: self._find(label, kind, exact), timeout, f"element {label!r}")

    def wait_for_markdown(self, containing: str, timeout: float = 10.0) -> str:
        """The content of a markdown element containing ``containing``, once one does."""
        return self.wait(lambda: self._markdown(containing), timeout, f"markdown containing {containing!r}")

    def wait_for_change(self, containing: str, old: Optional[str], timeout: float = 10.0) -> str:
        """The markdown element containing ``containing``, once its content differs from ``old``."""
        def changed():
            now = self._markdown(containing)
            return now if now is not None and now != old else None
        return self.wait(changed, timeout, f"markdown {containing!r} to change")

    # ------------------------------------------------------------------ sending
    def send(self, message: M.Message) -> None:
        with self._send_lock:
            self.ws.send(encode_message(message))

    def set_value(self, label: str, value: Any, *, exact: bool = False, timeout: float = 10.0) -> GuiElement:
        """Set the input labelled ``label`` as the browser does on a change: the local value, then
        ``GuiUpdateMessage(uuid, {"value": value})``."""
        el = self.wait_for_element(label, exact=exact, timeout=timeout)
        if el.kind == "dropdown" and value not in el.props.get("options", ()):
            raise WireError(f"{self.name}: {value!r} is not an option of {el.label!r}: {el.props.get('options')}")
        if isinstance(value, np.ndarray):
            value = value.tolist()
        with self.cond:
            el.value = value
        self.send(M.GuiUpdateMessage(el.uuid, {"value": value}))
        return el

    def click(self, label: str, *, exact: bool = False, timeout: float = 10.0) -> GuiElement:
        """Click the button labelled ``label``: ``GuiUpdateMessage(uuid, {"value": True})``."""
        el = self.wait_for_element(label, kind="button", exact=exact, timeout=timeout)
        if el.props.get("disabled"):
            raise WireError(f"{self.name}: button {el.label!r} is disabled")
        self.send(M.GuiUpdateMessage(el.uuid, {"value": True}))
        return el


def close_all(clients: Iterable[WireClient]) -> None:
    """Close many clients at once (each close waits for the server's close frame)."""
    clients = list(clients)
    threads = [threading.Thread(target=c.close, daemon=True) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)


def rss_kib(pid: int | str = "self") -> int:
    """The resident set size of a process, in KiB (``VmRSS`` of ``/proc/<pid>/status``)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")

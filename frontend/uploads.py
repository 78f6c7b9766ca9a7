"""Uploads: the guard that refuses files larger than the deployment allows before they are buffered
(:class:`UploadGuard`), the reading of an uploaded JSON file (:func:`read_json_upload`), and of an
uploaded robot, a URDF or a ``.zip`` of one with its meshes (:func:`read_model_upload`: a model
document with a ``robot`` section, and the :class:`~grasp_explorer.engine.robot_package.RobotPackage`
whose meshes the session keeps in memory: :func:`load_upload`, :func:`uploaded_meshes`)."""

from __future__ import annotations

import inspect
import json
import threading
from typing import Any, Callable, Optional

import numpy as np
from viser import _messages

from grasp_explorer.engine.errors import MAX_JSON_DEPTH, ModelError, json_depth, nested_json_text
from grasp_explorer.engine.robot_package import MAX_UPLOAD_BYTES, RobotPackage, is_zip, read_robot_package

from .inputs import InputError
from .text import plain_text

#: What the Build tab's upload button offers to choose: a model's JSON, a URDF, a zip of a URDF and meshes.
UPLOAD_ACCEPT = "application/json,.json,.urdf,.zip,application/zip"
#: The file names read as a robot (besides any file that starts as a zip does).
ROBOT_SUFFIXES = (".urdf", ".zip")
#: An uploaded robot's model: lengths in mm (its URDF's metres scaled), forces in N.
ROBOT_UNITS = {"length": "mm", "force": "N"}


def is_robot_file(name: str) -> bool:
    """Whether an upload named ``name`` is a robot (a ``.urdf`` or a ``.zip``), by its name alone."""
    return name.lower().endswith(ROBOT_SUFFIXES)


def read_model_upload(data: bytes, name: str) -> tuple[dict, Optional[RobotPackage]]:
    """The model document an uploaded file ``name`` gives, and the robot it brings (None for a model
    JSON): a ``.urdf`` or ``.zip`` (or bytes that are a zip) is read as a robot (:func:`robot_model`), any
    other file as a model's JSON.  :class:`InputError` naming the file and the element otherwise."""
    if is_robot_file(name) or is_zip(data):
        try:
            package = read_robot_package(data, name)
        except ModelError as exc:
            raise InputError(robot_error_text(exc, name)) from None
        return robot_model(package), package
    model = read_json_upload(data, name)
    if not isinstance(model, dict):
        raise InputError(f"{name}: a model must be a JSON object")
    return model, None


def robot_error_text(exc: ModelError, name: str) -> str:
    """A robot upload's refusal as one line for the panel: each problem's message (they name the zip
    member, the link, the joint or the mesh file), after the file's name."""
    msgs = [e["msg"] for e in exc.errors]
    return "; ".join(m if m.startswith(name) else f"{name}: {m}" for m in msgs)


def robot_model(package: RobotPackage) -> dict:
    """A model document for an uploaded robot, to be completed on the Build tab: its ``robot`` section
    (:meth:`~grasp_explorer.engine.robot_package.RobotPackage.robot_section`), lengths in mm, no contacts
    yet (a draft: drawn, not decomposed) and a sphere to grasp at the middle of the robot's links
    (a sixth of their extent across), to be moved, resized or replaced."""
    from grasp_explorer.engine.robot import LENGTH_SCALE
    from grasp_explorer.engine.urdf import link_transforms

    tree = package.tree
    section = package.robot_section()
    poses = link_transforms(tree, section["configuration"], None, LENGTH_SCALE[ROBOT_UNITS["length"]])
    points = np.array([T[:3, 3] for T in poses.values()], float).reshape(-1, 3)
    low, high = points.min(axis=0), points.max(axis=0)
    radius = max(float(np.max(high - low)) / 6.0, 10.0)
    center = [round(float(v), 3) for v in (low + high) / 2.0]
    note = f" {' '.join(package.warnings)}" if package.warnings else ""
    actuated = len(section["configuration"])
    return {"version": 1, "name": tree.name, "source": f"uploaded: {package.name} ({package.urdf_name})",
            "lesson": (f"**{tree.name}**, uploaded as {package.name}: {len(tree.links)} links, {actuated} actuated "
                       f"joints. Add contacts on the Build tab, and place the object where the robot grasps it.{note}"),
            "units": dict(ROBOT_UNITS), "robot": section, "contacts": [],
            "object": {"shape": {"type": "sphere", "radius": round(radius, 3)}, "center": center}}


def load_upload(session: Any, model: dict, package: Optional[RobotPackage]) -> bool:
    """Load an uploaded ``model`` into ``session`` (an edit, undoable); a robot's ``package`` is kept as the
    session's ``robot_package`` (its meshes in memory) once the model has loaded.  ``False`` as
    :meth:`~grasp_explorer.frontend.session.Session.load_model_dict`."""
    ok = session.load_model_dict(model, origin="upload")
    if ok and package is not None:
        session.robot_package = package
    return ok


def refused_notice(client: Any, text: str) -> Any:
    """Say over the scene (top left, for 30 s) that an upload was refused, and why: the panel's message
    is at the panel's top, out of sight of the *Files* folder at its foot, where viser's own toast has
    just said "File uploaded successfully".  The notification's handle (None without a client that
    shows them), for :func:`clear_notice`."""
    add = getattr(client, "add_notification", None)
    if add is None:
        return None
    return add("Upload refused", plain_text(text, limit=400), with_close_button=True, auto_close_seconds=30.0,
               color="red")


def clear_notice(handle: Any) -> None:
    """Remove a refusal's notification (the next upload is under way), if it is still shown."""
    if handle is not None:
        try:
            handle.remove()
        except Exception:  # noqa: BLE001 - closed by the user already, or the client has gone
            pass


def uploaded_meshes(session: Any) -> Optional[Callable[[str], Any]]:
    """The meshes of the uploaded robot the session's model is on: a function from a URDF mesh file name
    (a :class:`~grasp_explorer.engine.urdf.UrdfVisual`'s ``filename``) to its :class:`trimesh.Trimesh`
    (None for a name it does not hold); None when the model is no uploaded robot (a shipped robot's
    meshes are files: its visuals' ``path``)."""
    package = getattr(session, "robot_package", None)
    robot = (session.model or {}).get("robot") or {}
    if package is None or robot.get("urdf_xml") != package.urdf_xml:
        return None
    return package.mesh


def nested_upload_text(name: str) -> str:
    """The message for an uploaded file ``name`` whose JSON nests deeper than the explorer reads
    (the REST API's message for a body nested too deeply, about the file)."""
    return f"{name}: " + nested_json_text("the file", f"the {MAX_JSON_DEPTH} levels the explorer reads",
                                           "a model or a sweep")


def read_json_upload(data: bytes, name: str) -> Any:
    """The JSON value in the uploaded file ``name`` (its bytes ``data``).  :class:`InputError`, naming the
    file, if it is not UTF-8, not JSON, or nested deeper than
    :data:`~grasp_explorer.engine.errors.MAX_JSON_DEPTH` (the JSON decoder's own recursion limit included)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{name}: not a JSON file (not UTF-8 text)") from None
    try:
        value = json.loads(text)
    except RecursionError:
        raise InputError(nested_upload_text(name)) from None
    except ValueError as exc:  # a syntax error, or an integer of more digits than Python converts
        raise InputError(f"{name}: not a JSON file ({exc})") from None
    if json_depth(value, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
        raise InputError(nested_upload_text(name))
    return value


class UploadGuard:
    """Refuse uploads (model JSON, sweep tables) larger than ``max_bytes`` before their bytes are buffered.

    Viser assembles an upload from a ``FileTransferStartUpload`` message (declaring
    its size) and ``FileTransferPart`` messages, with no size limit of its own.
    The guard wraps Viser's handlers for both on a websocket interface (the
    server's and each client's): a start declaring more than ``max_bytes`` (or
    beyond ``MAX_TRANSFERS`` unfinished ones per tab) is dropped, and a transfer
    whose parts exceed what it declared is discarded.  It uses Viser's
    message-handler registry (``_incoming_handlers``), checked at install time so
    that a Viser version that changed it fails loudly instead of silently unguarded.
    """

    MAX_TRANSFERS = 4

    def __init__(self, max_bytes: int, on_refuse: Callable[[Optional[int], str], None],
                 robot_bytes: int = MAX_UPLOAD_BYTES) -> None:
        self.max_bytes = int(max_bytes)
        #: A robot's file (a ``.urdf`` or a ``.zip`` of one with its meshes) may be larger.
        self.robot_bytes = max(int(robot_bytes), self.max_bytes)
        self.on_refuse = on_refuse

    def limit(self, filename: str) -> int:
        """The most bytes an upload named ``filename`` may have."""
        return self.robot_bytes if is_robot_file(str(filename)) else self.max_bytes

    def install(self, interface: Any, gui: Any, client_id: Optional[int] = None) -> None:
        """Guard ``interface`` (a client's connection with its ``gui``; ``client_id=None``: the server's)."""
        handlers = getattr(interface, "_incoming_handlers", None)
        kinds = (_messages.FileTransferStartUpload, _messages.FileTransferPart)
        if not isinstance(handlers, dict) or any(k not in handlers for k in kinds):
            raise RuntimeError("viser's upload handlers are not where this version of the explorer expects them")
        start_cbs, part_cbs = list(handlers[kinds[0]]), list(handlers[kinds[1]])
        if any(inspect.iscoroutinefunction(cb) for cb in start_cbs + part_cbs):
            raise RuntimeError("viser's upload handlers became coroutines: update UploadGuard")
        states = getattr(gui, "_current_file_upload_states", None)
        if not isinstance(states, dict):
            raise RuntimeError("viser's upload state is not where this version of the explorer expects it")
        transfers: dict[str, list[int]] = {}  # this client's unfinished uploads: uuid -> [bytes so far, declared]
        lock = threading.Lock()

        def start(cid, message) -> None:
            size = int(message.size_bytes)
            limit = self.limit(message.filename)
            with lock:
                busy = len(transfers) >= self.MAX_TRANSFERS
            if size > limit or size < 0 or int(message.part_count) > max(size, 1) or busy:
                if client_id is not None:  # the server's own interface sees every start too: tell once
                    self.on_refuse(cid, f"upload {message.filename!r} refused: {size} bytes, more than the "
                                        f"{limit} bytes an uploaded file may have" if not busy else
                                   "upload refused: too many unfinished uploads from this tab")
                return
            if client_id is not None:
                with lock:
                    transfers[message.transfer_uuid] = [0, size]
            for cb in start_cbs:
                cb(cid, message)

        def part(cid, message) -> None:
            if client_id is None:  # the server's GUI owns no upload button: viser ignores these
                for cb in part_cbs:
                    cb(cid, message)
                return
            with lock:
                entry = transfers.get(message.transfer_uuid)
                if entry is None:
                    return  # refused or finished
                entry[0] += len(message.content)
                over = entry[0] > entry[1]
                if over:
                    transfers.pop(message.transfer_uuid, None)
            if over:
                states.pop(message.transfer_uuid, None)
                self.on_refuse(cid, "upload refused: the file sent more bytes than it declared")
                return
            for cb in part_cbs:
                cb(cid, message)
            if message.transfer_uuid not in states:  # complete (or dropped by viser)
                with lock:
                    transfers.pop(message.transfer_uuid, None)

        handlers[kinds[0]] = [start]
        handlers[kinds[1]] = [part]

"""Uploads: the guard that refuses files larger than the deployment allows before they are buffered
(:class:`UploadGuard`), and the reading of an uploaded JSON file (:func:`read_json_upload`)."""

from __future__ import annotations

import inspect
import json
import threading
from typing import Any, Callable, Optional

from viser import _messages

from grasp_explorer.engine.errors import MAX_JSON_DEPTH, json_depth, nested_json_text

from .inputs import InputError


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

    def __init__(self, max_bytes: int, on_refuse: Callable[[Optional[int], str], None]) -> None:
        self.max_bytes = int(max_bytes)
        self.on_refuse = on_refuse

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
            with lock:
                busy = len(transfers) >= self.MAX_TRANSFERS
            if size > self.max_bytes or size < 0 or int(message.part_count) > max(size, 1) or busy:
                if client_id is not None:  # the server's own interface sees every start too: tell once
                    self.on_refuse(cid, f"upload {message.filename!r} refused: {size} bytes, more than the "
                                        f"{self.max_bytes} bytes an uploaded file may have" if not busy else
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

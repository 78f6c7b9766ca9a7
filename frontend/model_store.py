"""Edited and uploaded models kept in the server's memory under a content hash, so a link can name them.

A link to a preset names the preset (``?preset=…``); a model that is no preset (edited in the
Build tab, or uploaded) is stored here under the SHA-256 of its canonical JSON (keys sorted, no
spaces, UTF-8) and linked as ``?model=<hash>``.  The store is bounded: each model at most
``max_model_bytes`` (the explorer's upload limit), at most ``max_models`` models and
``max_bytes`` bytes in all; past those the least recently used models are dropped.  It lives
in memory only: a restart forgets every model, and a link to a dropped one opens on the default
preset with a message saying so.  Thread-safe (every tab stores and reads here).
"""

from __future__ import annotations

import hashlib
import json
import re
import threading
from collections import OrderedDict
from typing import Optional

#: The defaults of :class:`ModelStore` (``max_model_bytes`` is the explorer's upload limit).
MAX_MODELS = 256
MAX_BYTES = 64 << 20
#: What a model hash looks like (SHA-256, lower-case hex).
HASH_PATTERN = re.compile(r"[0-9a-f]{64}")


class ModelStoreError(ValueError):
    """A model that cannot be stored (too large, or not JSON); the message says why."""


def canonical_json(model: dict) -> bytes:
    """The model as canonical JSON: keys sorted, no spaces, UTF-8, finite numbers only."""
    try:
        return json.dumps(model, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise ModelStoreError(f"the model is not plain JSON ({exc})") from None


def model_hash(model: dict) -> str:
    """SHA-256 (hex) of :func:`canonical_json`: the same model always has the same hash."""
    return hashlib.sha256(canonical_json(model)).hexdigest()


class ModelStore:
    """Models by content hash, least recently used dropped first (see the module docstring)."""

    def __init__(self, max_model_bytes: int = 1 << 20, max_models: int = MAX_MODELS,
                 max_bytes: int = MAX_BYTES) -> None:
        if min(max_model_bytes, max_models, max_bytes) < 1:
            raise ValueError("the model store's limits must be positive")
        self.max_model_bytes = int(max_model_bytes)
        self.max_models = int(max_models)
        self.max_bytes = int(max_bytes)
        self._models: "OrderedDict[str, bytes]" = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        #: Models dropped to stay within the limits, since the start.
        self.evicted = 0

    def put(self, model: dict) -> str:
        """Store ``model`` (or mark it used if stored already) and return its hash; ModelStoreError if
        it is larger than ``max_model_bytes``."""
        data = canonical_json(model)
        if len(data) > self.max_model_bytes:
            raise ModelStoreError(f"the model is {len(data):,} bytes as JSON; links hold models of at most "
                                  f"{self.max_model_bytes:,} bytes (the upload limit)")
        key = hashlib.sha256(data).hexdigest()
        with self._lock:
            if key in self._models:
                self._models.move_to_end(key)
                return key
            self._models[key] = data
            self._bytes += len(data)
            while len(self._models) > self.max_models or self._bytes > self.max_bytes:
                _, old = self._models.popitem(last=False)
                self._bytes -= len(old)
                self.evicted += 1
        return key

    def get(self, key: str) -> Optional[dict]:
        """A fresh copy of the model stored under ``key`` (None: not stored, or dropped), marked used."""
        if not isinstance(key, str) or not HASH_PATTERN.fullmatch(key):
            return None
        with self._lock:
            data = self._models.get(key)
            if data is None:
                return None
            self._models.move_to_end(key)
        return json.loads(data)

    def __contains__(self, key: object) -> bool:
        with self._lock:
            return key in self._models

    def __len__(self) -> int:
        with self._lock:
            return len(self._models)

    @property
    def total_bytes(self) -> int:
        with self._lock:
            return self._bytes

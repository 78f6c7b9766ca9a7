"""Edited and uploaded models kept in the server's memory under a content hash, so a link can name them.

A link to a preset names the preset (``?preset=…``); a model that is no preset (edited in the
Build tab, or uploaded) is stored here under the SHA-256 of its canonical JSON (keys sorted, no
spaces, UTF-8) and linked as ``?model=<hash>``.  The store is bounded: each model at most
``max_model_bytes`` (the explorer's upload limit) and nested at most
:data:`~grasp_explorer.engine.errors.MAX_JSON_DEPTH` levels, at most ``max_models`` models and
``max_bytes`` bytes in all.  It lives in memory only: a restart forgets every model, and a link to
a dropped one opens on the default preset with a message saying so.  Thread-safe (every tab stores
and reads here).

Each tab stores under its own name, its *owner* (:meth:`ModelStore.for_owner`: the tab's id), so
that one tab cannot push everyone's links out:

* every stored model records the owners that stored it, and counts fully for each of them (a model
  two tabs stored is both tabs' model);
* an owner holds at most ``max_owner_models`` models and ``max_owner_bytes`` bytes
  (:data:`MAX_OWNER_MODELS`, :data:`MAX_OWNER_BYTES`: an eighth of the store); past its quota it gives
  up its own least recently used models, never another owner's: it drops its claim, and a model
  is dropped when no owner claims it any more;
* when the store as a whole is past ``max_models`` (or ``max_bytes``), the owner with the most models
  (the most bytes) gives up its least recently used one (ties: the owner whose least recently used
  model is the oldest), until the store fits again;
* the model being stored is never the one given up, and "used" means stored again (by any tab) or
  read for a link: every owner's copy of it counts as used;
* a closed tab's models stay, linkable (others may hold its links), until these rules drop them.
"""

from __future__ import annotations

import hashlib
import json
import re
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Hashable, Optional

from grasp_explorer.engine.errors import MAX_JSON_DEPTH, json_depth, nested_json_text

#: The defaults of :class:`ModelStore` (``max_model_bytes`` is the explorer's upload limit).
MAX_MODELS = 256
MAX_BYTES = 64 << 20
#: The defaults of an owner's (a tab's) quota: an eighth of the store's models and bytes, so that at
#: least eight tabs' links can be kept whatever one tab stores.
MAX_OWNER_MODELS = MAX_MODELS // 8
MAX_OWNER_BYTES = MAX_BYTES // 8
#: What a model hash looks like (SHA-256, lower-case hex).
HASH_PATTERN = re.compile(r"[0-9a-f]{64}")


class ModelStoreError(ValueError):
    """A model that cannot be stored (too large, nested too deeply, or not JSON); the message says why."""


def canonical_json(model: dict) -> bytes:
    """The model as canonical JSON: keys sorted, no spaces, UTF-8, finite numbers only."""
    if json_depth(model, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:  # before json.dumps recurses into it
        raise ModelStoreError(nested_json_text("the model", f"the {MAX_JSON_DEPTH} levels the explorer stores",
                                               "a model"))
    try:
        return json.dumps(model, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise ModelStoreError(f"the model is not plain JSON ({exc})") from None


def model_hash(model: dict) -> str:
    """SHA-256 (hex) of :func:`canonical_json`: the same model always has the same hash."""
    return hashlib.sha256(canonical_json(model)).hexdigest()


@dataclass
class _Stored:
    """A stored model: its canonical JSON and the owners that stored it."""

    data: bytes
    owners: set = field(default_factory=set)


class ModelStore:
    """Models by content hash, with a quota per owner (see the module docstring)."""

    def __init__(self, max_model_bytes: int = 1 << 20, max_models: int = MAX_MODELS, max_bytes: int = MAX_BYTES,
                 max_owner_models: int = MAX_OWNER_MODELS, max_owner_bytes: int = MAX_OWNER_BYTES) -> None:
        """The limits (each positive); an owner's quota is at most the store's limits, and a model at most
        ``max_bytes``."""
        if min(max_model_bytes, max_models, max_bytes, max_owner_models, max_owner_bytes) < 1:
            raise ValueError("the model store's limits must be positive")
        self.max_models = int(max_models)
        self.max_bytes = int(max_bytes)
        self.max_model_bytes = min(int(max_model_bytes), self.max_bytes)
        self.max_owner_models = min(int(max_owner_models), self.max_models)
        self.max_owner_bytes = min(int(max_owner_bytes), self.max_bytes)
        self._models: "OrderedDict[str, _Stored]" = OrderedDict()  # least recently used first
        self._owned: "dict[Hashable, OrderedDict[str, None]]" = {}  # each owner's models, the same order
        self._owner_bytes: dict[Hashable, int] = {}
        self._bytes = 0
        self._lock = threading.Lock()
        #: Models dropped to stay within the limits, since the start.
        self.evicted = 0

    def for_owner(self, owner: Hashable) -> "OwnedModels":
        """This store as ``owner`` (a tab's id) uses it: what it stores counts for that owner."""
        return OwnedModels(self, owner)

    def put(self, model: dict, owner: Hashable = None) -> str:
        """Store ``model`` for ``owner`` (or mark it used, and ``owner``'s too, if it is stored already) and
        return its hash; then the quota of ``owner`` and the store's limits make room, never by dropping
        this model.  ModelStoreError if it is larger than ``max_model_bytes`` or nested too deeply."""
        data = canonical_json(model)
        if len(data) > self.max_model_bytes:
            raise ModelStoreError(f"the model is {len(data):,} bytes as JSON; links hold models of at most "
                                  f"{self.max_model_bytes:,} bytes (the upload limit)")
        key = hashlib.sha256(data).hexdigest()
        with self._lock:
            stored = self._models.get(key)
            if stored is None:
                stored = self._models[key] = _Stored(data)
                self._bytes += len(data)
            if owner not in stored.owners:
                stored.owners.add(owner)
                self._owned.setdefault(owner, OrderedDict())[key] = None
                self._owner_bytes[owner] = self._owner_bytes.get(owner, 0) + len(data)
            self._mark_used(key)
            self._fit_owner(owner, keep=key)
            self._fit_store(keep=key)
        return key

    def get(self, key: str) -> Optional[dict]:
        """A fresh copy of the model stored under ``key`` (None: not stored, or dropped), marked used."""
        if not isinstance(key, str) or not HASH_PATTERN.fullmatch(key):
            return None
        with self._lock:
            stored = self._models.get(key)
            if stored is None:
                return None
            self._mark_used(key)
        return json.loads(stored.data)

    def owners_of(self, key: str) -> frozenset:
        """The owners that stored the model ``key`` (empty: not stored)."""
        with self._lock:
            stored = self._models.get(key)
            return frozenset(stored.owners) if stored is not None else frozenset()

    def owned_by(self, owner: Hashable) -> list[str]:
        """The hashes of ``owner``'s models, least recently used first."""
        with self._lock:
            return list(self._owned.get(owner, ()))

    def owner_bytes(self, owner: Hashable) -> int:
        """The bytes of ``owner``'s models (a shared model counts fully)."""
        with self._lock:
            return self._owner_bytes.get(owner, 0)

    # ------------------------------------------------------------- eviction (under the lock)
    def _mark_used(self, key: str) -> None:
        """``key`` is the most recently used model, in the store and for each of its owners."""
        self._models.move_to_end(key)
        for owner in self._models[key].owners:
            self._owned[owner].move_to_end(key)

    def _give_up(self, owner: Hashable, key: str) -> None:
        """``owner`` drops its claim on ``key``; the model goes when nobody claims it any more."""
        stored = self._models[key]
        stored.owners.discard(owner)
        owned = self._owned[owner]
        del owned[key]
        self._owner_bytes[owner] -= len(stored.data)
        if not owned:
            del self._owned[owner], self._owner_bytes[owner]
        if not stored.owners:
            del self._models[key]
            self._bytes -= len(stored.data)
            self.evicted += 1

    def _oldest_but(self, owner: Hashable, keep: str) -> Optional[str]:
        """``owner``'s least recently used model other than ``keep`` (None: it has no other)."""
        return next((k for k in self._owned.get(owner, ()) if k != keep), None)

    def _fit_owner(self, owner: Hashable, keep: str) -> None:
        """``owner`` gives up its least recently used models until it is within its quota."""
        while (len(self._owned.get(owner, ())) > self.max_owner_models
               or self._owner_bytes.get(owner, 0) > self.max_owner_bytes):
            victim = self._oldest_but(owner, keep)
            if victim is None:
                return
            self._give_up(owner, victim)

    def _fit_store(self, keep: str) -> None:
        """The owner with the most models (bytes, when the bytes are over) gives up its least recently
        used one until the store is within its limits."""
        order: dict[str, int] = {}  # recency (lower: older), taken when the store is over
        while len(self._models) > self.max_models or self._bytes > self.max_bytes:
            order = order or {k: i for i, k in enumerate(self._models)}
            by_count = len(self._models) > self.max_models
            best = None
            for owner, owned in self._owned.items():
                victim = self._oldest_but(owner, keep)
                if victim is None:
                    continue
                rank = (len(owned) if by_count else self._owner_bytes[owner], -order[victim])
                if best is None or rank > best[0]:
                    best = (rank, owner, victim)
            if best is None:
                return  # only the model being stored is left, and it fits by itself
            self._give_up(best[1], best[2])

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


class OwnedModels:
    """A :class:`ModelStore` as one owner (a tab) uses it: :meth:`put` stores for that owner; reading,
    and the limits, are the shared store's."""

    def __init__(self, store: ModelStore, owner: Hashable) -> None:
        self.store = store
        self.owner = owner

    def put(self, model: dict) -> str:
        """:meth:`ModelStore.put` for this owner."""
        return self.store.put(model, owner=self.owner)

    def get(self, key: str) -> Optional[dict]:
        """:meth:`ModelStore.get`."""
        return self.store.get(key)

    def for_owner(self, owner: Hashable) -> "OwnedModels":
        return self.store.for_owner(owner)

    @property
    def max_models(self) -> int:
        return self.store.max_models

    @property
    def max_bytes(self) -> int:
        return self.store.max_bytes

    @property
    def max_model_bytes(self) -> int:
        return self.store.max_model_bytes

    @property
    def max_owner_models(self) -> int:
        return self.store.max_owner_models

    @property
    def max_owner_bytes(self) -> int:
        return self.store.max_owner_bytes

    @property
    def evicted(self) -> int:
        return self.store.evicted

    @property
    def total_bytes(self) -> int:
        return self.store.total_bytes

    def __contains__(self, key: object) -> bool:
        return key in self.store

    def __len__(self) -> int:
        return len(self.store)

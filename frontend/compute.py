"""Where a tab's heavy engine work runs: the explorer's side of the server's compute bounds.

The REST API computes a large system in a worker process, admitted into one of the server's heavy
slots and stopped at its deadline (:mod:`grasp_explorer.api.admission`).  A tab's work on a large
model (loading an upload or a ``?model=`` link, an edit, an undo, the optimiser, an export) goes the
same way: the explorer asks a :class:`Compute` (given by the composition root,
:class:`grasp_explorer.main.BoundedCompute`, which uses the API's slots, pool and deadline) and
never imports the API.  Small work (at most ``in_process_components`` contact-force components, as
the API decides: every preset) stays in the server's process, where it takes milliseconds.

The functions a worker runs are the top-level functions of this module (:func:`decompose_model`,
:func:`optimize_model`): plain arguments in (a model dict, limits, options), picklable results out.
Without a composition root (tests, scripts) :class:`LocalCompute` runs everything here, unbounded.
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Optional, Protocol

from grasp_explorer.engine import Limits, decompose, load_model
from grasp_explorer.engine.contacts import CONTACT_MODELS, component_labels

#: The model limits of the explorer's tabs (the engine's; the upload size bounds a model first).
LIMITS = Limits()
#: Contact-force components of each contact model (to size a model without building it).
_COMPONENTS = {m: len(component_labels([m])) for m in CONTACT_MODELS}


class ComputeRefused(RuntimeError):
    """The server would not, or could not, compute it: every heavy slot taken, past the deadline, the
    worker died, shutting down.  The message says which, and what to ask for instead."""


class ComputeCancelled(ComputeRefused):
    """The tab cancelled the work (its *Cancel* button, or the tab closed); the worker was stopped."""


class Compute(Protocol):
    """Runs a tab's engine work within the server's bounds."""

    #: Seconds a piece of work may take (None: no deadline).
    deadline_seconds: Optional[float]

    def in_process(self, t: int) -> bool:
        """Whether work on a system of ``t`` contact-force components stays in the server's process."""

    def run(self, fn: Callable[..., Any], *args: Any, ask: str, cancelled: Callable[[], bool]) -> Any:
        """``fn(*args)`` (a top-level function, plain arguments) under the bounds, blocking the calling
        thread (never the server's event loop); ``cancelled()`` is polled and, once true, the work is
        stopped (:class:`ComputeCancelled`).  Raises what ``fn`` raised (the engine's ModelError and
        PhysicsError) or :class:`ComputeRefused`; ``ask`` says how to ask for less."""

    def export(self, request: Any, cancelled: Callable[[], bool]) -> Any:
        """The HTML export of ``request`` (an :class:`~grasp_explorer.frontend.export.ExportRequest`),
        made in a worker under the bounds: an :class:`~grasp_explorer.frontend.export.ExportResult`."""


class LocalCompute:
    """Everything in this process, with no deadline (no server composed the explorer); ``export`` is
    the exporter (:func:`grasp_explorer.frontend.export.export_html`, given by the module that builds
    this, which may import it)."""

    deadline_seconds: Optional[float] = None

    def __init__(self, export: Callable[[Any], Any]) -> None:
        self._export = export

    def in_process(self, t: int) -> bool:
        return True

    def run(self, fn: Callable[..., Any], *args: Any, ask: str = "", cancelled: Callable[[], bool] = lambda: False) -> Any:
        if cancelled():
            raise ComputeCancelled("cancelled")
        return fn(*args)

    def export(self, request: Any, cancelled: Callable[[], bool] = lambda: False) -> Any:
        if cancelled():
            raise ComputeCancelled("cancelled")
        return self._export(request)


def model_components(model: Any) -> int:
    """Contact-force components ``t`` of a model dict, read from its list of contacts without building
    it (0 for what is not a model; raw matrices: the columns of G)."""
    if not isinstance(model, dict):
        return 0
    matrices = model.get("matrices")
    if isinstance(matrices, dict):
        g = matrices.get("G")
        return len(g[0]) if isinstance(g, list) and g and isinstance(g[0], list) else 0
    contacts = model.get("contacts")
    if not isinstance(contacts, list):
        return 0
    return sum(_COMPONENTS.get(c.get("model", "hard_finger") if isinstance(c, dict) else None, 6) for c in contacts)


# ------------------------------------------------------------------ what a worker runs
def decompose_model(model: dict, limits: Limits):
    """The decomposition (Bicchi eqs. 25, 27, 31) of a model dict: :func:`grasp_explorer.engine.decompose`
    of :func:`grasp_explorer.engine.load_model` (run in a worker for a large model)."""
    return decompose(load_model(model, limits))


def optimize_model(model: dict, limits: Limits, kwargs: dict, compare: bool):
    """The §6 optimum of y for a model dict, and with ``compare`` the optimum over all of ker G (A):
    ``(result, result_over_A or None)``."""
    from grasp_explorer.engine.optimize import optimize

    dec = decompose(load_model(model, limits))
    res = optimize(dec.system, dec, **kwargs)
    over_a = optimize(dec.system, dec, space="A", **kwargs) if compare else None
    return res, over_a


class Cancel:
    """A tab's cancel flag for the work it waits for (its *Cancel* button sets it, and so does closing
    the tab); thread-safe."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._closed = False

    def set(self) -> None:
        self._event.set()

    def close(self) -> None:
        """The tab is gone: this and every later request is cancelled."""
        self._closed = True
        self._event.set()

    def reset(self) -> None:
        if not self._closed:
            self._event.clear()

    def __call__(self) -> bool:
        return self._event.is_set()


__all__ = ["LIMITS", "Compute", "ComputeRefused", "ComputeCancelled", "LocalCompute", "Cancel", "model_components",
           "decompose_model", "optimize_model"]


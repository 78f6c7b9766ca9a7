"""The engine's docstrings: every example runs, and every public function has one.

Each engine module's doctests run from the repository root (the examples load
presets as ``models/NAME.json``).  The public functions — those the engine exports
(``grasp_explorer.engine.__all__``) and those of the modules below — must show a
``>>>`` example and name the equation (or the paper's section) they implement.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import grasp_explorer.engine as engine

ROOT = Path(__file__).resolve().parents[1]

#: Every module of the engine (and the package, whose docstring shows the top-level names).
MODULES = ["grasp_explorer", "grasp_explorer.engine"] + sorted(
    f"grasp_explorer.engine.{m.name}" for m in pkgutil.iter_modules(engine.__path__))

#: Modules all of whose public functions are the engine's API.
API_MODULES = ["contacts", "linalg", "batch", "sweep", "dynamics", "optimize"]

#: How a docstring names what it implements: an equation, a numbered statement or a section.
EQUATION = re.compile(r"eq\. ?\(?\d|Proposition \d|Lemma \d|Theorem \d|Definition \d|§\d|no equation")


def _module(name: str):
    # importlib, not attribute access: grasp_explorer.engine.optimize is also a function's name.
    return importlib.import_module(name)


def _public_functions() -> dict[str, object]:
    out = {}
    for name in engine.__all__:
        obj = getattr(engine, name)
        if inspect.isfunction(obj):
            out[f"{obj.__module__}.{name}"] = obj
    for short in API_MODULES:
        mod = _module(f"grasp_explorer.engine.{short}")
        for name, obj in vars(mod).items():
            if inspect.isfunction(obj) and not name.startswith("_") and obj.__module__ == mod.__name__:
                out[f"{mod.__name__}.{name}"] = obj
    return out


PUBLIC = _public_functions()


def test_the_modules_are_found():
    assert "grasp_explorer.engine.decomposition" in MODULES and len(MODULES) >= 12
    assert "grasp_explorer.engine.decomposition.decompose" in PUBLIC
    assert "grasp_explorer.engine.linalg.equilibrate_columns" in PUBLIC


@pytest.mark.parametrize("name", MODULES)
def test_doctests_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    module = _module(name)
    result = doctest.testmod(module, report=False, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} fail (see the output)"


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_public_function_has_an_example(name):
    doc = inspect.getdoc(PUBLIC[name]) or ""
    assert ">>>" in doc, f"{name} has no >>> example in its docstring"


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_public_function_names_its_equation(name):
    doc = inspect.getdoc(PUBLIC[name]) or ""
    assert EQUATION.search(doc), f"{name}'s docstring names no equation (e.g. 'Bicchi eq. (25)')"

"""One import package, ``grasp_explorer``, and dependencies that point one way.

* The wheel holds ``grasp_explorer`` and nothing else at top level; installed in a
  fresh venv outside the repository it imports, serves ``/api/health``, and
  ``import server`` / ``import frontend`` fail there.
* The test run itself never imports a second copy of the package through the
  repository root (``server.engine`` next to ``grasp_explorer.engine``); ``conftest.py``
  checks that again when the session ends.
* Every module's imports, parsed with :mod:`ast`: the graph is acyclic, the engine
  imports nothing of the API, the frontend or the composition root, and the API and
  the frontend import nothing of each other; the scene (``frontend/scene/``) imports neither the
  session nor the panels nor the tab; the explorer's panels import neither the tab nor each other
  (only their shared ``base`` and ``playback``).
* ``import grasp_explorer`` leaves the process alone: no numpy, no environment change.
"""

from __future__ import annotations

import ast
import importlib
import json
import os
import subprocess
import sys
import time
import tomllib
import urllib.request
import zipfile
from pathlib import Path

import pytest

import grasp_explorer

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
#: The folders the package is mapped over: package name -> folder (pyproject's package-dir).
PACKAGE_DIR: dict[str, str] = PYPROJECT["tool"]["setuptools"]["package-dir"]


# --- the module map ----------------------------------------------------------------------------


def module_files() -> dict[str, Path]:
    """Every module of the package -> its file, from the package-dir mapping (deepest mapping wins)."""
    out: dict[str, Path] = {}
    for package, folder in sorted(PACKAGE_DIR.items(), key=lambda kv: kv[0].count(".")):
        base = ROOT / folder
        for path in sorted(base.rglob("*.py")):
            rel = path.relative_to(base).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([package, *parts])] = path
    return out


MODULES = module_files()


def is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def imports_of(name: str) -> set[str]:
    """The package's modules that module ``name`` imports anywhere in its file (lazy imports too)."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    here = name if is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()

    def add(target: str) -> None:
        while target and target not in MODULES:  # a name inside a module: the module itself
            target = target.rpartition(".")[0]
        if target and target != name:
            found.add(target)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "grasp_explorer":
                    add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[: len(base) - (node.level - 1)]
                pkg = ".".join(base + ([node.module] if node.module else []))
            else:
                pkg = node.module or ""
            if pkg.split(".")[0] != "grasp_explorer":
                continue
            for alias in node.names:
                sub = f"{pkg}.{alias.name}"
                add(sub if sub in MODULES else pkg)
    return found


GRAPH = {name: imports_of(name) for name in MODULES}


def in_layer(name: str, layer: str) -> bool:
    return name == layer or name.startswith(layer + ".")


# --- the import graph ---------------------------------------------------------------------------


def test_the_module_map_covers_the_folders_and_pyproject_lists_every_package():
    assert PACKAGE_DIR == {"grasp_explorer": "server", "grasp_explorer.frontend": "frontend",
                           "grasp_explorer.models": "models"}
    packages = {name for name in MODULES if is_package(name)}
    assert set(PYPROJECT["tool"]["setuptools"]["packages"]) == packages
    assert {"grasp_explorer.engine", "grasp_explorer.api", "grasp_explorer.frontend",
            "grasp_explorer.main", "grasp_explorer.cli"} <= set(MODULES)
    assert "*.json" in PYPROJECT["tool"]["setuptools"]["package-data"]["grasp_explorer.models"]
    assert PYPROJECT["project"]["scripts"] == {"grasp-explorer": "grasp_explorer.cli:main"}


def test_the_import_parser_sees_relative_absolute_and_lazy_imports():
    """The parser must be able to find edges, or the checks below prove nothing."""
    assert "grasp_explorer.api" in GRAPH["grasp_explorer.main"]
    assert "grasp_explorer.frontend.web" in GRAPH["grasp_explorer.main"]  # imported inside build_app
    assert "grasp_explorer.engine.system" in GRAPH["grasp_explorer.engine.decomposition"]
    assert any(in_layer(m, "grasp_explorer.engine") for m in GRAPH["grasp_explorer.frontend.session"])


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """A cycle of ``graph`` as a list of nodes (empty if it is acyclic)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) == []


def test_the_import_graph_is_acyclic():
    assert find_cycle(GRAPH) == []


UPPER = ("grasp_explorer.api", "grasp_explorer.frontend", "grasp_explorer.main", "grasp_explorer.cli")


@pytest.mark.parametrize("layer, forbidden", [
    ("grasp_explorer.engine", UPPER + ("grasp_explorer.sweeps", "grasp_explorer.presets", "grasp_explorer.report")),
    ("grasp_explorer.api", ("grasp_explorer.frontend", "grasp_explorer.main", "grasp_explorer.cli")),
    ("grasp_explorer.frontend", ("grasp_explorer.api", "grasp_explorer.main", "grasp_explorer.cli")),
    # The scene draws what it is given (a SceneSource, a ViewState, a ForceFrame): no session, panel or tab.
    ("grasp_explorer.frontend.scene", ("grasp_explorer.frontend.session", "grasp_explorer.frontend.panels",
                                       "grasp_explorer.frontend.tab")),
])
def test_dependencies_point_down(layer, forbidden):
    bad = sorted((name, target) for name, targets in GRAPH.items() if in_layer(name, layer)
                 for target in targets if any(in_layer(target, f) for f in forbidden))
    assert not bad, f"{layer} imports what sits above it: {bad}"


PANELS = "grasp_explorer.frontend.panels"
#: What the panels share (their TabContext, the playback controls): the one part of the package a panel imports.
PANEL_PARTS = (f"{PANELS}.base", f"{PANELS}.playback")


def panel_imports_out_of_bounds(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """The imports of ``graph`` by which a panel (a module of the panels' package) reaches the tab or
    another panel (the shared parts of PANEL_PARTS and the package itself excepted)."""
    return sorted((name, target) for name, targets in graph.items() if in_layer(name, PANELS)
                  for target in targets
                  if target == "grasp_explorer.frontend.tab"
                  or (in_layer(target, PANELS) and target not in PANEL_PARTS + (PANELS,)))


def test_panels_import_neither_the_tab_nor_each_other():
    """A panel reaches its tab through TabContext and its ViewState only (panels/base.py)."""
    assert {f"{PANELS}.explore", f"{PANELS}.teach", *PANEL_PARTS} <= set(MODULES)
    assert panel_imports_out_of_bounds(GRAPH) == []


def test_the_panel_rule_can_fail():
    fake = {f"{PANELS}.teach": {"grasp_explorer.frontend.tab", f"{PANELS}.base"},
            f"{PANELS}.view": {f"{PANELS}.explore", f"{PANELS}.playback"}}
    assert panel_imports_out_of_bounds(fake) == [(f"{PANELS}.teach", "grasp_explorer.frontend.tab"),
                                                 (f"{PANELS}.view", f"{PANELS}.explore")]


def test_the_engine_imports_no_web_framework():
    web = {"fastapi", "starlette", "uvicorn", "viser", "websockets", "httpx"}
    for name, path in MODULES.items():
        if not in_layer(name, "grasp_explorer.engine"):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        tops = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        tops |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
                 and not n.level}
        assert not tops & web, (name, tops & web)


# --- one copy, one set of names, no side effects -------------------------------------------------


def second_copies() -> list[str]:
    """Modules loaded from the package's folders under another name than ``grasp_explorer…``."""
    folders = [(ROOT / f).resolve() for f in PACKAGE_DIR.values()]
    out = []
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if not file or name.split(".")[0] == "grasp_explorer":
            continue
        path = Path(file).resolve()
        if any(path.is_relative_to(f) for f in folders):
            out.append(f"{name} ({path})")
    return sorted(out + [n for n in ("server", "frontend", "models") if n in sys.modules])


def test_every_module_imports_and_no_second_copy_is_loaded():
    for name in MODULES:
        importlib.import_module(name)
        assert Path(sys.modules[name].__file__).resolve() == MODULES[name].resolve(), name
    assert second_copies() == []


def test_the_second_copy_check_can_fail(monkeypatch):
    fake = type(sys)("server.engine")
    fake.__file__ = str(ROOT / "server" / "engine" / "__init__.py")
    monkeypatch.setitem(sys.modules, "server.engine", fake)
    assert second_copies() == [f"server.engine ({(ROOT / 'server' / 'engine' / '__init__.py').resolve()})"]


def test_the_top_level_names_are_the_engines_public_api():
    import grasp_explorer.engine as engine

    assert sorted(grasp_explorer.__all__) == sorted(engine.__all__)
    for name in ("load_model", "decompose", "command", "respond", "optimize", "dynamic_model", "stability",
                 "rigid_body_motions", "reproducible", "step_response", "dynamics_analysis"):
        value = getattr(grasp_explorer, name)
        assert callable(value) and value is getattr(engine, name), name
        assert value.__module__.startswith("grasp_explorer.engine."), name
    helpers = {"canonical_basis", "coupling_split", "principal_angles", "null_space", "svd_rank"}
    assert not helpers & set(grasp_explorer.__all__)
    with pytest.raises(AttributeError):
        grasp_explorer.canonical_basis  # noqa: B018


def run_isolated(code: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", "-c", code], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=env)


def test_importing_the_package_leaves_the_process_alone(tmp_path):
    code = ("import os, sys; before = dict(os.environ); import grasp_explorer; "
            "print(dict(os.environ) == before, 'numpy' in sys.modules); "
            "from grasp_explorer import decompose; print('numpy' in sys.modules, 'OPENBLAS_NUM_THREADS' in os.environ)")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = run_isolated(code, tmp_path, env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "False", "True", "False"], out.stdout


@pytest.mark.slow
def test_the_command_chooses_single_threaded_blas(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    code = "import os, grasp_explorer.cli; print(os.environ.get('OPENBLAS_NUM_THREADS'))"
    out = run_isolated(code, tmp_path, env)
    assert out.returncode == 0 and out.stdout.strip() == "1", (out.stdout, out.stderr)
    out = run_isolated(code, tmp_path, {**env, "OPENBLAS_NUM_THREADS": "2"})  # the user's choice stands
    assert out.stdout.strip() == "2", out.stdout


# --- the wheel -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the sources (so no build/ folder is left in the repository)."""
    import shutil

    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md", *PACKAGE_DIR.values()):
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, src / name)
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(out), str(src)], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:  # no setuptools in this venv: let pip fetch the build backend
        proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
                              capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    (path,) = out.glob("grasp_explorer-*.whl")
    return path


@pytest.mark.slow
def test_the_wheel_has_one_top_level_package(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
        top_level = [n for n in names if n.endswith(".dist-info/top_level.txt")]
        declared = z.read(top_level[0]).decode().split() if top_level else sorted(tops)
    assert tops == {"grasp_explorer"}, tops
    assert declared == ["grasp_explorer"], declared
    for required in ("grasp_explorer/engine/decomposition.py", "grasp_explorer/api/app.py",
                     "grasp_explorer/frontend/session.py", "grasp_explorer/models/bicchi_7_1_simple_gripper.json",
                     "grasp_explorer/main.py", "grasp_explorer/cli.py"):
        assert required in names, required
    assert sum(n.startswith("grasp_explorer/models/") and n.endswith(".json") for n in names) == \
        len(list((ROOT / "models").glob("*.json")))
    robots = {p.relative_to(ROOT / "models").as_posix() for p in (ROOT / "models" / "robots").rglob("*") if p.is_file()}
    shipped = {n[len("grasp_explorer/models/"):] for n in names if n.startswith("grasp_explorer/models/robots/")}
    assert robots and shipped == robots, sorted(robots ^ shipped)  # every URDF, mesh, README and licence


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_the_wheel_installed_outside_the_repository_imports_and_serves(wheel, tmp_path):
    """A fresh venv (the test venv's site-packages lent for the dependencies only, through a .pth)."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    deps = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    (site / "zz_test_dependencies.pth").write_text("\n".join(deps) + "\n", encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
                           str(wheel)], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:  # an older pip without --python: unpack the wheel by hand
        with zipfile.ZipFile(wheel) as z:
            z.extractall(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GRASP_EXPLORER_MODELS")}

    def run(code: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(python), "-c", code], cwd=work, capture_output=True, text=True, timeout=120,
                              env=env)

    out = run("import grasp_explorer, grasp_explorer.presets as p; print(grasp_explorer.__file__); "
              "print(p.models_dir()); print(len(p.preset_ids()))")
    assert out.returncode == 0, out.stderr
    module, models, count = out.stdout.split()
    assert Path(module).is_relative_to(site) and Path(models).is_relative_to(site), out.stdout
    assert int(count) == len(list((ROOT / "models").glob("*.json")))
    out = run("from grasp_explorer import load_model; s = load_model('allegro_power_cylinder'); "
              "print(s.dims.q, len(s.robot.tree.visuals), all(v.path.is_file() for v in s.robot.tree.visuals if v.path))")
    assert out.returncode == 0 and out.stdout.split() == ["16", "21", "True"], (out.stdout, out.stderr)
    for name in ("server", "frontend"):
        out = run(f"import {name}")
        assert out.returncode != 0 and "ModuleNotFoundError" in out.stderr, (name, out.stdout, out.stderr)

    port = free_port()
    exe = venv / "bin" / "grasp-explorer"
    argv = [str(exe)] if exe.exists() else [str(python), "-m", "grasp_explorer.cli"]
    log = tmp_path / "serve.log"
    with open(log, "wb") as sink:
        proc = subprocess.Popen([*argv, "serve", "--port", str(port)], cwd=work, env=env, stdout=sink,
                                stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while True:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2) as r:
                    health = json.loads(r.read())
                break
            except OSError:
                time.sleep(0.25)
        assert health["status"] == "ok" and health["presets"] == len(list((ROOT / "models").glob("*.json")))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


# --- reproducible installs ---------------------------------------------------------------------

LOCK = ROOT / "constraints.txt"


def locked_versions(text: str) -> dict[str, str]:
    """``name -> version`` of a pip constraints file of exact pins (names normalised as PEP 503 does)."""
    import re

    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version and not any(c in version for c in "<>=!~*, "), f"not an exact pin: {line!r}"
            out[re.sub(r"[-_.]+", "-", name).lower()] = version
    return out


def test_the_lock_pins_every_dependency_exactly():
    """constraints.txt pins, exactly, every distribution that pyproject.toml requires (with the test
    extra), pip and setuptools included; `make test` installs it (and so .ci/run)."""
    import re

    locked = locked_versions(LOCK.read_text())
    wanted = PYPROJECT["project"]["dependencies"] + PYPROJECT["project"]["optional-dependencies"]["test"]
    names = {re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", r).group()).lower() for r in wanted}
    assert names | {"pip", "setuptools"} <= set(locked), sorted(names - set(locked))
    makefile = (ROOT / "Makefile").read_text()
    assert "LOCK := constraints.txt" in makefile and makefile.count("-c $(LOCK)") == 2


def test_the_installed_versions_are_the_locked_ones():
    """Under `make test` (which sets GRASP_EXPLORER_LOCK) every locked distribution is installed at its
    locked version: the run tests what the lock promises."""
    from importlib import metadata

    lock = os.environ.get("GRASP_EXPLORER_LOCK")
    if not lock:
        pytest.skip("not run by `make test` (GRASP_EXPLORER_LOCK unset): this environment is not the locked one")
    locked = locked_versions((ROOT / lock).read_text())
    wrong = {}
    for name, version in locked.items():
        try:
            got = metadata.version(name)
        except metadata.PackageNotFoundError:
            got = None
        if got != version:
            wrong[name] = (version, got)
    assert not wrong, f"installed versions differ from {lock} (locked, installed): {wrong}"

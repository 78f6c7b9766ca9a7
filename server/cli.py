"""Command line: ``grasp-explorer serve | analyze | command | models | robot | sweep | export-html | figure``.

``grasp-explorer`` with no arguments analyses the default preset.
"""

from __future__ import annotations

import os

# The engine factorises many small dense matrices, where BLAS threads only add wake-up latency
# (and stalls when numpy's and scipy's pools oversubscribe the cores): the command runs BLAS
# single-threaded unless the user chose otherwise.  This must happen before numpy is imported,
# which is why it is here, at the entry point, and not in the library (see the README).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Optional, Sequence  # noqa: E402

from .engine import ModelError, PhysicsError, command, decompose, load_model, respond
from .engine.errors import error_text  # noqa: E402
from .engine.paper_basis import engine_coordinates  # noqa: E402
from .guard import (BODY_TIMEOUT, HEADER_TIMEOUT, IDLE_TIMEOUT, KEEP_ALIVE_TIMEOUT,  # noqa: E402
                    MIN_CONNECTIONS_PER_ADDRESS, MIN_WEBSOCKETS_PER_ADDRESS, PER_ADDRESS_SHARE, WS_IDLE_TIMEOUT)
from .presets import DEFAULT_MODEL, preset_ids, preset_path  # noqa: E402
from .report import decomposition_report, response_report


def _resolve(model: Optional[str]) -> Path:
    """A file path, or the id of a preset in ``models/``."""
    if model is None:
        return preset_path(DEFAULT_MODEL)
    path = Path(model)
    if path.suffix == ".json" or path.exists():
        return path
    try:
        return preset_path(model)
    except KeyError:
        raise ModelError.single((), f"no model file {model!r} and no preset of that id "
                                    f"(presets: {', '.join(preset_ids())})") from None


def _numbers(text: Optional[str]) -> Optional[list[float]]:
    if text is None:
        return None
    parts = [p for p in text.replace(",", " ").split() if p]
    try:
        return [float(p) for p in parts]
    except ValueError:
        raise ModelError.single((), f"not a list of numbers: {text!r}") from None


def _state_arguments(p: argparse.ArgumentParser, y_default: str) -> None:
    """The state a written scene shows (export-html's and figure's): the model, y, z, the wrench, their
    basis and the arrows drawn."""
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", help="a preset id (see 'grasp-explorer models')")
    src.add_argument("--model", help="a model JSON file")
    p.add_argument("--y", help=f"active internal forces y, e.g. '1,0.5,0' {y_default}")
    p.add_argument("--z", help="preload coordinates z (default zeros)")
    p.add_argument("--wrench", help="external wrench (default: the model's load)")
    p.add_argument("--basis", choices=("engine", "paper"), default="engine",
                   help="the basis of --y and --z: the engine's E and P, or the model's paper_basis (as printed)")
    p.add_argument("--arrows", default="t", help="arrow families drawn, from t, t_p, E, P (default 't')")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="grasp-explorer", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd")
    a = sub.add_parser("analyze", help="decompose a model and print the report")
    a.add_argument("model", nargs="?", help=f"a model JSON file or a preset id (default {DEFAULT_MODEL})")
    a.add_argument("--json", action="store_true", help="print the Decomposition JSON instead")
    a.add_argument("--extras", action="store_true", help="with --json: add rank decisions and null spaces")
    a.add_argument("--rtol", type=float, default=None, help="relative tolerance of rank decisions")
    c = sub.add_parser("command", help="realise an active internal force y (or apply a set-point change dq)")
    c.add_argument("model", nargs="?", help="a model JSON file or a preset id")
    c.add_argument("--y", help="coordinates in E, e.g. '0.01' or '-0.3,0'")
    c.add_argument("--z", help="preload coordinates in P")
    c.add_argument("--wrench", help="external wrench (default: the model's load)")
    c.add_argument("--dq", help="joint set-point change (forward map, eq. 22-23) instead of --y")
    c.add_argument("--basis", choices=("engine", "paper"), default="engine",
                   help="the basis of --y and --z: the engine's E and P, or the model's paper_basis (as printed)")
    c.add_argument("--json", action="store_true", help="print the Response JSON")
    sub.add_parser("models", help="list the presets")
    r = sub.add_parser("robot", help="read a URDF (or a .zip of a URDF with its meshes) and print its tree, its "
                                     "actuated joints and its links")
    r.add_argument("urdf", help="a .urdf file, a .zip of one with its meshes, or a shipped robot's path relative to "
                                "models/ (see GET /api/robots)")
    r.add_argument("--folder", default=None, help="for a .urdf: the robot's folder, its meshes looked for (and read) "
                                                  "inside it only (default: none, the meshes are not read)")
    r.add_argument("--json", action="store_true", help="print the summary (as POST /api/robots/inspect) as JSON")
    x = sub.add_parser("export-html", help="write a model's scene and its Δq/Δu animation (and transient) as ONE "
                                           "self-contained .html file that plays offline")
    _state_arguments(x, "(default zeros: nothing moves)")
    x.add_argument("--transient", action="store_true",
                   help="also record the closed loop's step response to the set-point step of y (Dynamics tab)")
    x.add_argument("--labels", default=None,
                   help="the label groups shown, from contacts, joints, fixed, links, forces, magnitudes, or "
                        "'none' (default: all but links and magnitudes)")
    x.add_argument("--view", choices=("fit", "front", "side", "top", "model"), default=None,
                   help="the camera: one of the View panel's views (default: fit, as the explorer opens a model)")
    x.add_argument("--dark", action="store_true", help="Viser's dark page")
    x.add_argument("-o", "--out", required=True, help="the .html file to write")
    f = sub.add_parser("figure", help="write a model's scene as a vector figure (SVG or PDF) for a paper, as the "
                                      "Share tab saves it")
    _state_arguments(f, "(default zeros)")
    f.add_argument("--labels", default=None, help="the label groups shown (as export-html's)")
    f.add_argument("--view", choices=("fit", "front", "side", "top", "model"), default=None,
                   help="the direction of view (default: fit); the figure is framed on what is drawn")
    f.add_argument("--size", default="1000x640", help="WIDTHxHEIGHT in px (default 1000x640; 1 px = 0.75 pt)")
    f.add_argument("--text", choices=("paper", "slide"), default="paper",
                   help="text for a paper (7 pt at a 3.5 in column; default) or a slide")
    f.add_argument("--format", choices=("svg", "pdf"), default=None, help="default: from the --out suffix")
    f.add_argument("--dark", action="store_true", help="a dark background")
    f.add_argument("-o", "--out", required=True, help="the .svg or .pdf file to write")
    w = sub.add_parser("sweep", help="run a parameter sweep (a sweep JSON file) on Dask and write its table")
    w.add_argument("sweep", help="the sweep file (JSON; see the README)")
    w.add_argument("--out", required=True, help="results table: .parquet (pyarrow) or .csv")
    # No proxy variable (http_proxy, all_proxy, ...) applies to Dask: its tcp:// comms are plain sockets
    # (distributed/comm/tcp.py connects with tornado's TCPClient, which never reads them, nor do its
    # inproc:// and ws:// comms), so the local cluster on loopback and a --scheduler elsewhere are
    # reached directly.  A scheduler behind a proxy needs a tunnel (ssh -L 8786:HOST:8786).
    w.add_argument("--scheduler", default=None, help="an existing Dask scheduler, e.g. tcp://HOST:8786 "
                                                      "(default: a local cluster; reached directly, never "
                                                      "through http_proxy/all_proxy)")
    w.add_argument("--workers", type=_positive, default=2, help="local cluster worker processes (default 2)")
    w.add_argument("--chunk-size", type=_positive, default=None, help="points per task (default: automatic)")
    w.add_argument("--serial", action="store_true", help="no cluster: evaluate the points in this process")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    v = sub.add_parser("serve", help="serve the REST API (under /api, docs at /docs)", formatter_class=_ServeHelp)
    v.add_argument("--host", default="127.0.0.1",
                   help="interface to listen on (default 127.0.0.1; 0.0.0.0 opens it to the network)")
    v.add_argument("--port", type=int, default=8000)
    v.add_argument("--max-body-bytes", type=int, default=1 << 20, help="larger request bodies get 413")
    v.add_argument("--max-contacts", type=int, default=200, help="larger models get 422")
    v.add_argument("--max-joints", type=int, default=200, help="larger models get 422")
    v.add_argument("--max-sessions", type=_positive, default=64,
                   help="explorer tabs served at once; more get a 'server full' page (default 64)")
    v.add_argument("--max-upload-bytes", type=_positive, default=1 << 20,
                   help="larger model uploads in the explorer are refused (default 1 MiB)")
    v.add_argument("--viser-port", type=int, default=None,
                   help="also serve Viser's own page and websocket on this port of --host (default: a "
                        "private loopback port reached only through --port)")
    v.add_argument("--cors-origin", action="append", default=[], metavar="ORIGIN",
                   help="allow cross-origin API requests from ORIGIN (repeatable; default: none, CORS off)")
    g = v.add_argument_group("who may connect (see the README, 'In front of a class')")
    g.add_argument("--token", default=None,
                   help="the access token every request but /api/health must carry (default: $GRASP_EXPLORER_TOKEN; "
                        "none on loopback, a random one printed at start when --host reaches beyond loopback)")
    g.add_argument("--presenter-token", default=None,
                   help="what a tab must give to present in the Teach tab (default: $GRASP_EXPLORER_PRESENTER_TOKEN; "
                        "presenting is open on loopback, and needs a random token printed at start beyond it)")
    g.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="also answer requests whose Host is NAME (repeatable; *.domain: its subdomains; '*': any). "
                        "Served without it: loopback names, and the --host address (0.0.0.0: this machine's names)")
    g.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                   help="let pages of ORIGIN (scheme://host[:port]) open the explorer's websocket (repeatable; "
                        "'*': any). Default: only the server's own pages")
    c = v.add_argument_group("connection limits")
    c.add_argument("--idle-timeout", type=_seconds, default=IDLE_TIMEOUT, metavar="S",
                   help="close a new connection that has not sent its first request head within S seconds, "
                        f"--header-timeout if shorter (default {IDLE_TIMEOUT:g})")
    c.add_argument("--ws-idle-timeout", type=_seconds, default=WS_IDLE_TIMEOUT, metavar="S",
                   help="close an explorer websocket that has not sent its first message (Viser's camera report) "
                        f"within S seconds, and free its place (default {WS_IDLE_TIMEOUT:g})")
    c.add_argument("--header-timeout", type=_seconds, default=HEADER_TIMEOUT, metavar="S",
                   help="close connections that take longer to send a request's headers (a connection's "
                        f"first request: --idle-timeout if shorter; default {HEADER_TIMEOUT:g})")
    c.add_argument("--body-timeout", type=_seconds, default=BODY_TIMEOUT, metavar="S",
                   help=f"close connections that take longer to send a request's body (default {BODY_TIMEOUT:g})")
    c.add_argument("--keep-alive-timeout", type=_seconds, default=KEEP_ALIVE_TIMEOUT, metavar="S",
                   help=f"close idle kept-alive connections after S seconds (default {KEEP_ALIVE_TIMEOUT:g})")
    c.add_argument("--max-header-bytes", type=_positive, default=16 << 10, metavar="N",
                   help="larger request heads get 431 (default 16 KiB)")
    c.add_argument("--max-connections", type=_positive, default=None, metavar="N",
                   help="connections served at once, HTTP and websocket; past it requests but GET /api/health get "
                        "503 (default: the explorer's websocket limit, --max-sessions plus an eighth, + 128)")
    c.add_argument("--per-address-share", type=_share, default=None, metavar="F",
                   help="the share of --max-connections and of the explorer's websockets one client address may "
                        f"hold, at least {MIN_CONNECTIONS_PER_ADDRESS} and {MIN_WEBSOCKETS_PER_ADDRESS} (default: "
                        f"{PER_ADDRESS_SHARE:g} when --host reaches beyond loopback, no per-address cap on "
                        "loopback; 1: none, e.g. behind a reverse proxy, where every client has the proxy's address)")
    a = v.add_argument_group("compute limits of the API")
    a.add_argument("--deadline", type=_seconds, default=None, metavar="S",
                   help="stop engine work on a large system after S seconds: 504 (default {api:deadline_seconds})")
    a.add_argument("--max-heavy", type=_positive, default=None, metavar="N",
                   help="large requests computed at once; more get 429 (default {api:max_heavy})")
    a.add_argument("--workers", type=_positive, default=None, metavar="N",
                   help="worker processes for large requests (default {api:worker_processes})")
    a.add_argument("--max-response-bytes", type=_positive, default=None, metavar="N",
                   help="larger responses get 422 (default {api:max_response_bytes})")
    return p


def _share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError("must be a number in (0, 1], e.g. 0.25")
    return value


def _seconds(text: str) -> float:
    value = float(text)
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError("must be a positive number of seconds")
    return value


class _ServeHelp(argparse.HelpFormatter):
    """``{api:NAME}`` in a help text: the default of ApiSettings' field NAME (looked up only when the
    help is shown, so that other commands do not import the web framework)."""

    def _expand_help(self, action):
        text = super()._expand_help(action)
        if "{api:" in text:
            from .api import ApiSettings

            fields = ApiSettings.__dataclass_fields__
            for name, field in fields.items():
                text = text.replace("{api:%s}" % name, f"{field.default:g}" if isinstance(field.default, float)
                                    else str(field.default))
        return text


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be a positive integer")
    return value


def _read_json(path: Path, field: str) -> Any:
    """The JSON document in the file ``path``, or a :class:`ModelError` naming ``field``."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ModelError.single((field,), f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ModelError.single((field,), f"{str(path)!r} is not valid JSON: {exc.msg} at line {exc.lineno} "
                                f"column {exc.colno}") from None
    except UnicodeError as exc:
        raise ModelError.single((field,), f"{str(path)!r} is not JSON: {exc}") from None


def _robot(args) -> int:
    """``robot``: a URDF's tree, actuated joints and links (:mod:`grasp_explorer.engine.robot_package`)."""
    from .engine.robot import urdf_file
    from .engine.robot_package import MAX_UPLOAD_BYTES, read_robot_package, read_robot_folder
    from .report import robot_report

    path = Path(args.urdf)
    folder = Path(args.folder) if args.folder is not None else None
    if not path.exists() and not path.is_absolute() and path.parts[:1] == ("robots",):
        path, folder = urdf_file(args.urdf)  # a shipped robot (a ModelError naming robot.urdf if it is none)
    try:
        size = path.stat().st_size
        if size > MAX_UPLOAD_BYTES:
            raise ModelError.single(("urdf",), f"{str(path)!r} is {size:,} bytes (a robot file may have "
                                               f"{MAX_UPLOAD_BYTES:,})")
        data = path.read_bytes()
    except OSError as exc:
        raise ModelError.single(("urdf",), f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    if folder is not None:
        package = read_robot_folder(data, path, folder)
    else:
        package = read_robot_package(data, path.name)
    if args.json:
        print(json.dumps({"summary": package.summary, "warnings": package.warnings}, indent=1))
    else:
        print(robot_report(package.summary, package.warnings))
    return 0


def _sweep(args) -> int:
    from .sweeps import run_sweep

    spec = _read_json(Path(args.sweep), "sweep")
    if not isinstance(spec, dict):
        raise ModelError.single(("sweep",), "a sweep must be a JSON object")
    table = run_sweep(spec, scheduler=args.scheduler, workers=args.workers, chunk_size=args.chunk_size,
                      serial=args.serial, progress=not args.no_progress)
    out = table.write(args.out)
    errors = sum(1 for r in table.rows if r.get("error"))
    print(f"{len(table.rows)} points, {len(table.columns)} columns -> {out}"
          + (f" ({errors} points could not be decomposed: see the error column)" if errors else ""))
    return 0


def _export_html(args) -> int:
    """``export-html``: the explorer's export (grasp_explorer.frontend.export), written to ``--out``."""
    from .frontend.export import export_html
    from .main import use_exporter

    req = _request_of(args)
    exporter = use_exporter()
    try:
        result = export_html(req)
    finally:
        exporter.stop()
    out = Path(args.out)
    try:
        out.write_text(result.html, encoding="utf-8")
    except OSError as exc:
        raise ModelError.single(("out",), f"cannot write {str(out)!r}: {exc.strerror or exc}") from None
    print(f"{out}: {result.size} bytes, {result.frames} frames in a {result.duration:.1f} s loop "
          f"(exported in {result.seconds:.2f} s); open it in any browser, no server needed")
    if args.y is None and not args.transient:
        print("note: y = 0, so the Δq/Δu animation does not move: give --y", file=sys.stderr)
    return 0


def _request_of(args):
    """The ExportRequest of export-html's or figure's options."""
    from .frontend.export import ExportRequest, TransientSpec, arrows_of, labels_of
    from .presets import read_preset

    if args.preset is not None:
        if args.preset not in preset_ids():
            raise ModelError.single(("preset",), f"no preset {args.preset!r} (presets: {', '.join(preset_ids())})")
        model = read_preset(args.preset)
    else:
        model = _read_json(Path(args.model), "model")
    arrows = arrows_of([a for a in args.arrows.replace(",", " ").split() if a])
    labels = None if args.labels is None else labels_of(
        [g for g in args.labels.replace(",", " ").split() if g and g != "none"])
    return ExportRequest(model=model, preset=args.preset, y=_numbers(args.y), z=_numbers(args.z),
                         wrench=_numbers(args.wrench), basis=args.basis, arrows=arrows, labels=labels, view=args.view,
                         transient=TransientSpec() if getattr(args, "transient", False) else None, dark=args.dark)


def _figure(args) -> int:
    """``figure``: the Share tab's vector figure (grasp_explorer.frontend.figure_file), written to ``--out``."""
    from .frontend.figure_file import FILE_FORMATS, figure_file
    from .main import use_exporter

    out = Path(args.out)
    fmt = args.format or out.suffix.lower().lstrip(".")
    if fmt not in FILE_FORMATS:
        raise ModelError.single(("format",), f"give --format svg or pdf, or an --out ending in .svg or .pdf "
                                             f"(not {out.name!r})")
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise ModelError.single(("size",), f"must be WIDTHxHEIGHT in pixels, e.g. 1000x640, not {args.size!r}") from None
    req = _request_of(args)
    exporter = use_exporter()
    try:
        data = figure_file(req, fmt, (w, h), args.text)
    finally:
        exporter.stop()
    try:
        out.write_bytes(data)
    except OSError as exc:
        raise ModelError.single(("out",), f"cannot write {str(out)!r}: {exc.strerror or exc}") from None
    print(f"{out}: {fmt.upper()}, {w}x{h} px ({w * 0.75:g}x{h * 0.75:g} pt), {len(data)} bytes")
    return 0


def serve_options(args):
    """The :class:`~grasp_explorer.main.ServeOptions` of ``serve``'s parsed flags (ValueError: a bad token)."""
    from .guard import check_token_option
    from .main import ServeOptions

    token = check_token_option(args.token if args.token is not None else os.environ.get("GRASP_EXPLORER_TOKEN"))
    presenter = check_token_option(args.presenter_token if args.presenter_token is not None
                                   else os.environ.get("GRASP_EXPLORER_PRESENTER_TOKEN"), "--presenter-token")
    return ServeOptions(host=args.host, port=args.port, max_body_bytes=args.max_body_bytes,
                        max_contacts=args.max_contacts, max_joints=args.max_joints,
                        cors_origins=tuple(args.cors_origin), viser_port=args.viser_port,
                        max_sessions=args.max_sessions, max_upload_bytes=args.max_upload_bytes,
                        allow_hosts=tuple(args.allow_host), allow_origins=tuple(args.allow_origin), token=token,
                        presenter_token=presenter,
                        header_timeout=args.header_timeout, body_timeout=args.body_timeout,
                        idle_timeout=args.idle_timeout, ws_idle_timeout=args.ws_idle_timeout,
                        per_address_share=args.per_address_share,
                        keep_alive_timeout=args.keep_alive_timeout, max_header_bytes=args.max_header_bytes,
                        max_connections=args.max_connections, deadline_seconds=args.deadline,
                        max_heavy=args.max_heavy, worker_processes=args.workers,
                        max_response_bytes=args.max_response_bytes)


def _serve(args) -> int:
    from .main import serve

    try:
        options = serve_options(args)
        options.api_settings()  # the API's own checks of its limits, before anything starts
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    serve(options)
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.cmd == "sweep":
            return _sweep(args)
        if args.cmd == "serve":
            return _serve(args)
        if args.cmd == "export-html":
            return _export_html(args)
        if args.cmd == "figure":
            return _figure(args)
        if args.cmd == "robot":
            return _robot(args)
        if args.cmd == "models":
            for pid in preset_ids():
                dec = decompose(load_model(preset_path(pid)))
                d = dec.dims
                print(f"{pid:<36} t={d['t']:<3} q={d['q']:<3} h={d['h']:<3} e={d['e']:<3} p={d['p']:<3} {dec.system.name}")
            return 0
        if args.cmd in (None, "analyze"):
            model = getattr(args, "model", None)
            system = load_model(_resolve(model))
            kwargs = {} if getattr(args, "rtol", None) is None else {"rtol": args.rtol}
            dec = decompose(system, **kwargs)
            if getattr(args, "json", False):
                print(json.dumps(dec.to_dict(extras=args.extras), indent=1))
            else:
                print(decomposition_report(dec))
            return 0
        if args.cmd == "command":
            system = load_model(_resolve(args.model))
            dec = decompose(system)
            if args.dq is not None:
                resp = respond(system, _numbers(args.dq), wrench=_numbers(args.wrench), decomposition=dec)
            else:
                y = _numbers(args.y) if args.y is not None else [0.0] * dec.dims["e"]
                # Coordinates in the printed E (and P) with --basis paper; an error names 'basis'.
                y, z = engine_coordinates(dec, args.basis, y, _numbers(args.z))
                resp = command(system, dec, y, z=z, wrench=_numbers(args.wrench))
            print(json.dumps(resp.to_dict(), indent=1) if args.json else response_report(dec, resp))
            return 0
    except ModelError as exc:
        for line in exc.lines():
            print(f"error: {line}", file=sys.stderr)
        return 2
    except PhysicsError as exc:
        print(f"error: {error_text(exc)}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""Bringing a robot in: an uploaded URDF, or a ``.zip`` of a URDF with its meshes, checked and read into
memory (:func:`read_robot_package` -> :class:`RobotPackage`).

What is refused, each a :class:`~.errors.ModelError` at ``("robot", ...)`` naming the element:

* an upload over :data:`MAX_UPLOAD_BYTES` (the ``.zip`` or ``.urdf`` as sent);
* a zip that is not one, or whose members leave its folder (an absolute path, a ``..`` component, a
  drive letter, a backslash path), are symbolic links or are listed twice;
* a zip over :data:`MAX_MEMBERS` files, :data:`MAX_UNCOMPRESSED_BYTES` unpacked in all, a member over
  :data:`MAX_MEMBER_BYTES`, or a member that expands more than :data:`MAX_RATIO` times (a zip bomb).
  The declared sizes are checked first and the bytes actually unpacked are counted too (a zip may lie
  about its sizes);
* no ``.urdf`` in it, or several at the shallowest depth (the message lists them);
* what :func:`~.urdf.parse_urdf` refuses (malformed XML, a DTD or entity, an unknown link or joint, a
  cycle, a mesh the URDF names that is not in the zip: the link and the file are named);
* a mesh file trimesh cannot read, or over :data:`MAX_MESH_BYTES` or :data:`MAX_MESH_TRIANGLES`, or
  meshes over :data:`MAX_TOTAL_TRIANGLES` together (the file is named).

The zip is unpacked into a :class:`tempfile.TemporaryDirectory`, removed when reading ends, whether
it succeeded or not; nothing is written anywhere else.  What is returned holds everything in memory:
the URDF text, its :class:`~.urdf.RobotTree` (parsed as an inline ``urdf_xml`` is, with no folder),
each mesh as a :class:`trimesh.Trimesh` by the file name the URDF gives it, the summary
(:func:`~.robot.robot_summary`) and a ``robot`` section for a model.

A bare ``.urdf`` has no meshes: its mesh references are not resolved (a warning names them); its
primitives (boxes, spheres, cylinders) are drawn as they are.
"""

from __future__ import annotations

import io
import os
import stat
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Optional

from .errors import ModelError
from .urdf import MAX_URDF_BYTES, MESH_SUFFIXES, RobotTree, parse_cached, parse_urdf

#: The largest upload (a ``.zip`` or a ``.urdf``, as sent), in bytes: the Allegro hand zipped is about
#: 0.25 MB and the Gepetto human about 1.2 MB.
MAX_UPLOAD_BYTES = 16 << 20
#: The most files (and folders) a zip may list.
MAX_MEMBERS = 500
#: The most bytes a zip may unpack to in all, and one member.
MAX_UNCOMPRESSED_BYTES = 64 << 20
MAX_MEMBER_BYTES = 16 << 20
#: A member larger than :data:`RATIO_FLOOR` bytes may expand at most this many times (a zip bomb
#: expands a thousandfold or more; meshes and URDFs compress from 2 to 20 times).
MAX_RATIO = 100
RATIO_FLOOR = 1 << 20
#: One mesh file at most (bytes, and triangles once read), and all of a robot's meshes together: the
#: Allegro hand has 27,258 triangles, the human 108,686.
MAX_MESH_BYTES = 16 << 20
MAX_MESH_TRIANGLES = 300_000
MAX_TOTAL_TRIANGLES = 1_000_000
#: A model's servo stiffness for the robot section a package proposes: N·mm per radian (N per mm for
#: prismatic joints) in a model in mm and N, 1 N·m/rad (the Allegro presets' value).
DEFAULT_STIFFNESS = 1000.0
#: Bytes read at a time when unpacking (the count of what is unpacked is checked after each).
_CHUNK = 1 << 16


def _problem(loc: tuple, msg: str) -> ModelError:
    return ModelError.single(("robot", *loc), msg)


@dataclass
class RobotPackage:
    """A robot read from an upload, in memory: the file ``name`` it came as, the URDF's member path in
    the zip (``urdf_name``) and text (``urdf_xml``), its ``tree``, its ``meshes`` (trimesh objects by
    the file name the URDF gives them: ``<mesh filename=...>``), the ``summary``, a ``robot`` section
    for a model (:meth:`robot_section`) and ``warnings``."""

    name: str
    urdf_name: str
    urdf_xml: str
    tree: RobotTree
    meshes: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def mesh(self, filename: str) -> Optional[Any]:
        """The mesh (a :class:`trimesh.Trimesh`) the URDF names ``filename`` (as in its ``<mesh
        filename=...>``: a :class:`~.urdf.UrdfVisual`'s ``filename``), or None when it has none."""
        return self.meshes.get(filename)

    @property
    def triangles(self) -> int:
        return sum(len(m.faces) for m in self.meshes.values())

    @property
    def summary(self) -> dict[str, Any]:
        """:func:`~.robot.robot_summary` of the tree, with the meshes read (file name, triangles)."""
        from .robot import robot_summary

        return {**robot_summary(self.tree), "urdf_name": self.urdf_name,
                "meshes": [{"filename": k, "triangles": len(m.faces)} for k, m in self.meshes.items()],
                "triangles": self.triangles}

    def robot_section(self) -> dict[str, Any]:
        """A model's ``robot`` section for this robot: ``urdf_xml`` its text, every actuated joint at 0
        clipped to its limits, the servo stiffness :data:`DEFAULT_STIFFNESS`."""
        return {"urdf_xml": self.urdf_xml, "configuration": start_configuration(self.tree),
                "stiffness": {"default": DEFAULT_STIFFNESS}}


def start_configuration(tree: RobotTree) -> dict[str, float]:
    """Every moving joint that is no mimic joint at 0, clipped to its limits (a joint whose range does
    not hold 0, as the Allegro thumb's ``joint_12.0``, starts at its nearer limit)."""
    out = {}
    for j in tree.moving_joints:
        if j.mimic is not None:
            continue
        v = 0.0
        if j.lower is not None:
            v = max(v, j.lower)
        if j.upper is not None:
            v = min(v, j.upper)
        out[j.name] = float(v)
    return out


def is_zip(data: bytes) -> bool:
    """Whether ``data`` starts as a zip file does (a local file header, or an empty archive's end)."""
    return data[:4] in (b"PK\x03\x04", b"PK\x05\x06")


def read_robot_package(data: bytes, name: str = "robot", workdir: Optional[str] = None) -> RobotPackage:
    """The robot in the upload ``data`` (a zip, recognised by its first bytes, or a URDF's text) sent as
    the file ``name``; a zip is unpacked in a temporary folder (in ``workdir``, default the system's),
    removed before this returns or raises.  :class:`ModelError` at ``("robot", ...)`` naming the
    element for every refusal listed in the module's docstring."""
    data = bytes(data)
    if len(data) > MAX_UPLOAD_BYTES:
        raise _problem(("upload",), f"{name}: {len(data):,} bytes, more than the {MAX_UPLOAD_BYTES:,} bytes "
                                    "a robot upload may have")
    if is_zip(data):
        return _read_zip(data, name, workdir)
    if len(data) > MAX_URDF_BYTES:
        raise _problem(("urdf",), f"{name}: the URDF is {len(data):,} bytes (at most {MAX_URDF_BYTES:,})")
    text = _text(data, name, ("urdf",))
    parse_urdf(data, None, None, check_meshes=False)  # every check but the meshes: errors name the element
    tree = parse_cached(text)
    named = sorted({v.filename for v in tree.visuals if v.kind == "mesh" and v.filename})
    warnings = []
    if named:
        shown = ", ".join(named[:3]) + (", …" if len(named) > 3 else "")
        warnings.append(f"{name}: the URDF names {len(named)} mesh file{'s' if len(named) > 1 else ''} ({shown}) "
                        "that a bare URDF does not carry: upload a .zip of the URDF with its meshes to see them")
    return RobotPackage(name, name, text, tree, {}, warnings)


def read_robot_folder(data: bytes, path: Path, folder: Path) -> RobotPackage:
    """The robot of the URDF file ``path`` (its bytes ``data``) whose meshes lie in the folder ``folder``
    (looked for and read inside it only, as a zip's are): what ``grasp-explorer robot --folder`` reads."""
    path, folder = Path(path), Path(folder)
    if len(data) > MAX_URDF_BYTES:
        raise _problem(("urdf",), f"{path.name}: the URDF is {len(data):,} bytes (at most {MAX_URDF_BYTES:,})")
    if not folder.is_dir():
        raise _problem(("folder",), f"{str(folder)!r} is not a folder")
    text = _text(data, path.name, ("urdf",))
    located = parse_urdf(data, folder, path.parent)
    return RobotPackage(path.name, path.name, text, parse_cached(text), _read_meshes(located, folder), [])


def _text(data: bytes, name: str, loc: tuple) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise _problem(loc, f"{name}: not a URDF (not UTF-8 text)") from None


# ----------------------------------------------------------------- the zip
def member_problem(info: zipfile.ZipInfo) -> Optional[str]:
    """Why the zip member ``info`` may not be unpacked (None when it may): its path leaves the folder
    (absolute, ``..``, a drive letter, backslashes), or it is a symbolic link."""
    raw = info.filename
    if "\x00" in raw:
        return "a NUL character in its name"
    if raw.startswith(("/", "\\")):
        return "an absolute path (it would leave the zip's folder)"
    if len(raw) > 1 and raw[0].isalpha() and raw[1] == ":":
        return "a drive letter (it would leave the zip's folder)"
    if "\\" in raw:
        return "a backslash in its path (write paths with '/')"
    if any(part == ".." for part in raw.split("/")):
        return "a '..' in its path (it would leave the zip's folder)"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "a symbolic link (only files and folders are unpacked)"
    return None


def _check_members(zf: zipfile.ZipFile, name: str) -> list[zipfile.ZipInfo]:
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise _problem(("zip",), f"{name}: {len(infos):,} files, more than the {MAX_MEMBERS} a robot zip may hold")
    seen: set[str] = set()
    total = 0
    for info in infos:
        loc = ("zip", info.filename)
        why = member_problem(info)
        if why is not None:
            raise _problem(loc, f"{name}: member {info.filename!r} is refused: {why}")
        key = info.filename.rstrip("/")
        if key in seen:
            raise _problem(loc, f"{name}: member {info.filename!r} is listed twice")
        seen.add(key)
        if info.is_dir():
            continue
        if info.flag_bits & 0x1:
            raise _problem(loc, f"{name}: member {info.filename!r} is encrypted")
        if info.file_size > MAX_MEMBER_BYTES:
            raise _problem(loc, f"{name}: member {info.filename!r} unpacks to {info.file_size:,} bytes (at most "
                                f"{MAX_MEMBER_BYTES:,})")
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise _problem(loc, f"{name}: member {info.filename!r} expands {info.file_size / max(info.compress_size, 1):,.0f} "
                                f"times (at most {MAX_RATIO}: a zip bomb?)")
        total += info.file_size
    if total > MAX_UNCOMPRESSED_BYTES:
        raise _problem(("zip",), f"{name}: unpacks to {total:,} bytes, more than the {MAX_UNCOMPRESSED_BYTES:,} a "
                                 "robot zip may")
    return infos


def _unpack(zf: zipfile.ZipFile, infos: list[zipfile.ZipInfo], root: Path, name: str) -> list[str]:
    """Unpack the checked members into ``root`` (counting the bytes really unpacked); the files' paths."""
    base = Path(os.path.realpath(root))
    files, total = [], 0
    for info in infos:
        target = Path(os.path.realpath(base / PurePosixPath(info.filename)))
        if target != base and base not in target.parents:  # (checked above: never taken)
            raise _problem(("zip", info.filename), f"{name}: member {info.filename!r} leaves the zip's folder")
        if info.is_dir():
            _folders(base, target)
            continue
        _folders(base, target.parent)
        written = 0
        try:
            with zf.open(info) as src, open(target, "xb") as dst:
                while chunk := src.read(_CHUNK):
                    written += len(chunk)
                    total += len(chunk)
                    if written > min(info.file_size, MAX_MEMBER_BYTES) or total > MAX_UNCOMPRESSED_BYTES:
                        raise _problem(("zip", info.filename), f"{name}: member {info.filename!r} unpacks to more "
                                                               "bytes than the zip declares")
                    dst.write(chunk)
        except FileExistsError:
            raise _problem(("zip", info.filename), f"{name}: member {info.filename!r} is listed twice") from None
        except (zipfile.BadZipFile, EOFError, NotImplementedError, RuntimeError, ValueError, OSError) as exc:
            if isinstance(exc, ModelError):
                raise
            raise _problem(("zip", info.filename), f"{name}: member {info.filename!r} cannot be unpacked "
                                                   f"({type(exc).__name__}: {exc})") from None
        files.append(info.filename)
    return files


def _folders(base: Path, folder: Path) -> None:
    """Make ``folder`` and the folders between it and ``base`` (which must exist: a folder removed from
    under a reader stopped midway is never made again)."""
    for part in reversed([folder, *folder.parents]):
        if part == base or base not in part.parents:
            continue
        part.mkdir(exist_ok=True)


def find_urdf(files: list[str], name: str) -> str:
    """The URDF among the zip's ``files``: the only ``.urdf``, or the only one at the shallowest depth
    (a ModelError listing them otherwise)."""
    urdfs = sorted(f for f in files if f.lower().endswith(".urdf"))
    if not urdfs:
        raise _problem(("zip",), f"{name}: no .urdf file in the zip (it holds "
                                 f"{', '.join(files[:5]) or 'nothing'}{', …' if len(files) > 5 else ''})")
    depth = min(f.count("/") for f in urdfs)
    top = [f for f in urdfs if f.count("/") == depth]
    if len(top) > 1:
        raise _problem(("zip",), f"{name}: {len(top)} URDF files at the same depth ({', '.join(top[:8])}"
                                 f"{', …' if len(top) > 8 else ''}): zip one robot at a time")
    return top[0]


def robot_folder(root: Path, files: list[str]) -> Path:
    """The robot's folder in the unpacked zip (its meshes are looked for in it, never outside): the one
    folder every file is in when there is one (a zipped ``my_hand_description/``), else the zip's own."""
    tops = {f.split("/", 1)[0] for f in files}
    if len(tops) == 1 and all("/" in f for f in files):
        return root / tops.pop()
    return root


def _read_zip(data: bytes, name: str, workdir: Optional[str]) -> RobotPackage:
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError) as exc:
        raise _problem(("zip",), f"{name}: not a zip file that can be read ({exc})") from None
    with zf, tempfile.TemporaryDirectory(prefix="grasp-explorer-robot-", dir=workdir) as tmp:
        root = Path(tmp)
        infos = _check_members(zf, name)
        files = _unpack(zf, infos, root, name)
        urdf_name = find_urdf(files, name)
        urdf_path = Path(os.path.realpath(root / urdf_name))
        folder = robot_folder(root, files)
        raw = urdf_path.read_bytes()
        if len(raw) > MAX_URDF_BYTES:
            raise _problem(("zip", urdf_name), f"{name}: {urdf_name} is {len(raw):,} bytes (at most {MAX_URDF_BYTES:,})")
        text = _text(raw, urdf_name, ("zip", urdf_name))
        located = parse_urdf(raw, folder, urdf_path.parent)  # a missing mesh: the link and the file named
        meshes = _read_meshes(located, root)
        tree = parse_cached(text)
    return RobotPackage(name, urdf_name, text, tree, meshes, [])


# ----------------------------------------------------------------- the meshes
def _read_meshes(tree: RobotTree, root: Path) -> dict[str, Any]:
    """Each mesh the URDF names, read with trimesh (its file name as the URDF gives it -> the mesh)."""
    out: dict[str, Any] = {}
    total = 0
    for v in tree.visuals:
        if v.kind != "mesh" or v.filename in out or v.path is None:
            continue
        loc = ("meshes", v.filename)
        rel = Path(v.path).relative_to(os.path.realpath(root)).as_posix()
        size = Path(v.path).stat().st_size
        if size > MAX_MESH_BYTES:
            raise _problem(loc, f"link '{v.link}': mesh {rel} is {size:,} bytes (at most {MAX_MESH_BYTES:,})")
        mesh = load_mesh(Path(v.path), rel, v.link, v.filename)
        n = len(mesh.faces)
        if n > MAX_MESH_TRIANGLES:
            raise _problem(loc, f"link '{v.link}': mesh {rel} has {n:,} triangles (at most {MAX_MESH_TRIANGLES:,})")
        total += n
        if total > MAX_TOTAL_TRIANGLES:
            raise _problem(loc, f"link '{v.link}': the meshes have more than {MAX_TOTAL_TRIANGLES:,} triangles "
                                f"together (reached at {rel})")
        out[v.filename] = mesh
    return out


def _stl_triangles(path: Path) -> Optional[int]:
    """The triangle count a binary STL declares (None for an ASCII STL or another format)."""
    with open(path, "rb") as f:
        head = f.read(84)
    if len(head) < 84:
        return None
    n = int.from_bytes(head[80:84], "little")
    return n if path.stat().st_size == 84 + 50 * n else None


def load_mesh(path: Path, rel: str, link: str, filename: Optional[str] = None) -> Any:
    """One mesh file read with trimesh as a single :class:`trimesh.Trimesh` (a scene's geometries
    concatenated); ModelError at ``("robot", "meshes", filename)`` (the name the URDF gives it) naming
    the link and the file ``rel`` if it cannot be read, has no triangles or declares more than
    :data:`MAX_MESH_TRIANGLES` (a binary STL's count is read before the file)."""
    import trimesh

    loc = ("meshes", filename or rel)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise _problem(loc, f"link '{link}': mesh {rel} is not a mesh file ({', '.join(MESH_SUFFIXES)})")
    if suffix == ".stl":
        declared = _stl_triangles(path)
        if declared is not None and declared > MAX_MESH_TRIANGLES:
            raise _problem(loc, f"link '{link}': mesh {rel} has {declared:,} triangles (at most {MAX_MESH_TRIANGLES:,})")
    if suffix == ".dae":
        head = path.read_bytes().lower()
        if b"<!doctype" in head or b"<!entity" in head:
            raise _problem(loc, f"link '{link}': mesh {rel} has a DTD or entities (<!DOCTYPE, <!ENTITY): refused")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises what its loaders raise: ValueError, KeyError, struct.error, ...
        raise _problem(loc, f"link '{link}': mesh {rel} cannot be read ({type(exc).__name__}: "
                            f"{str(exc)[:200]})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise _problem(loc, f"link '{link}': mesh {rel} has no triangles")
    return loaded

"""Robot uploads made in memory for the tests: small URDFs, their meshes, and zips good and bad
(tests/test_robot_intake.py, tests/test_api_robots.py)."""

from __future__ import annotations

import io
import stat
import zipfile
from pathlib import Path

import trimesh

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "models" / "robots"

#: A two-link arm: a revolute joint whose range excludes 0 (it starts at its lower limit), a prismatic
#: one, and a fixed tip; its links drawn by one mesh each (``meshes/...`` relative to the URDF).
ARM = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"><visual><geometry><mesh filename="{base}"/></geometry></visual></link>
  <link name="upper"><visual><geometry><mesh filename="{upper}"/></geometry></visual></link>
  <link name="lower"><visual><geometry><box size="0.01 0.01 0.1"/></geometry></visual></link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="0.2" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-0.05" upper="0.05" effort="1" velocity="1"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="lower"/><child link="tip"/><origin xyz="0 0 0.1"/></joint>
</robot>
"""
BASE_MESH = "package://arm_description/meshes/base.stl"
UPPER_MESH = "../meshes/upper.stl"


def arm_urdf(base: str = BASE_MESH, upper: str = UPPER_MESH) -> str:
    return ARM.format(base=base, upper=upper)


def stl(extent: float = 0.02, subdivisions: int = 0) -> bytes:
    """A binary STL: a box (``subdivisions`` > 0: an icosphere, 20·4^n triangles)."""
    mesh = trimesh.creation.icosphere(subdivisions) if subdivisions else trimesh.creation.box([extent] * 3)
    return mesh.export(file_type="stl")


def make_zip(members: dict[str, bytes], symlinks: dict[str, str] = None, compression=zipfile.ZIP_DEFLATED) -> bytes:
    """A zip of ``members`` (name -> bytes), written as given (any name, '..' and absolute ones too), and
    ``symlinks`` (name -> target) as symbolic-link members."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression) as zf:
        for name, data in members.items():
            info = zipfile.ZipInfo(name)
            info.compress_type = compression
            zf.writestr(info, data)
        for name, target in (symlinks or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return buf.getvalue()


def arm_zip(**replace: bytes) -> bytes:
    """The arm zipped as a ROS package folder: ``arm_description/{urdf,meshes}/...``; ``replace`` swaps
    or adds members by name."""
    members = {"arm_description/urdf/arm.urdf": arm_urdf().encode(),
               "arm_description/meshes/base.stl": stl(0.05),
               "arm_description/meshes/upper.stl": stl(0.02),
               "arm_description/README.md": b"an arm\n"}
    members.update(replace)
    return make_zip(members)


def shipped_zip(folder: str) -> bytes:
    """A shipped robot's folder (models/robots/<folder>) zipped as a user would zip it."""
    members = {p.relative_to(ROBOTS).as_posix(): p.read_bytes() for p in sorted((ROBOTS / folder).rglob("*"))
               if p.is_file()}
    return make_zip(members)


def stl_triangles(data: bytes) -> int:
    """The triangle count a binary STL declares."""
    return int.from_bytes(data[80:84], "little")

"""The robots (README "Robots"): ``GET /api/robots``, ``POST /api/robots/pose`` and ``POST /api/robots/inspect``.

* ``GET /api/robots`` lists the robots shipped in ``models/robots`` (read once, then from memory);
* ``POST /api/robots/pose`` poses a model's robot: its links' world frames, its contacts in the world and
  the actuated joints in the order of J's columns (in the server for a small model, in a worker
  otherwise, as the analyses);
* ``POST /api/robots/inspect`` reads an uploaded URDF, or a ``.zip`` of a URDF with its meshes, sent as
  the raw body (at most ``ApiSettings.max_robot_upload_bytes``: a 413 beyond, before it is read): its
  tree and a model's ``robot`` section, or a 422 naming the element
  (:mod:`grasp_explorer.engine.robot_package`).  Always in a worker process, under the deadline: a
  zip is unpacked into a temporary folder that the server makes and removes afterwards, whatever
  happened to the worker.
"""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import tempfile
from typing import Any, Optional

import orjson
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from ...engine import Model, ModelError
from ...engine.robot import robot_pose_report, shipped_robots
from ...engine.robot_package import read_robot_package
from ..admission import bounds_of, model_size, run_bounded
from ..errors import ERROR_RESPONSES
from ..openapi import robot_preset_examples
from ..responses import BOUNDED_RESPONSES, document_json, responses
from ..schemas import RobotInspectOut, RobotPoseOut, RobotPoseRequest, ShippedRobotOut

router = APIRouter(prefix="/api", tags=["robots"])

#: The route whose body is a robot's file (its own, larger, body size limit).
ROBOT_UPLOAD_PATH = "/api/robots/inspect"
#: What to ask for less of when an upload takes longer than the deadline.
ASK_SMALLER_ROBOT = "fewer or smaller meshes (binary STL reads fastest), or the URDF alone"
#: The media types an upload may be sent as (the body's first bytes say whether it is a zip).
UPLOAD_TYPES = ("application/zip", "application/x-zip-compressed", "application/xml", "text/xml", "text/plain",
                "application/octet-stream")
#: When a temporary folder could not be removed at once, it is removed again this many seconds later.
RETRY_REMOVE_S = 2.0
_NAME = re.compile(r"^[^\x00-\x1f/\\]{1,128}$")


@router.get("/robots", response_model=list[ShippedRobotOut])
async def list_robots(request: Request) -> Response:
    """The robots shipped in ``models/robots``: each URDF's path (what a model's ``robot.urdf`` names), its
    licence file, links, joints (type, axis, limits, mimic) and the joints actuated by default."""
    cached = getattr(request.app.state, "robots", None)
    if cached is None:  # read once (in the thread pool: it parses the URDFs), then sent as it is
        cached = request.app.state.robots = orjson.dumps(await run_in_threadpool(shipped_robots))
    return Response(cached, media_type="application/json")


def pose_json(model: Model, max_bytes: int) -> bytes:
    """The pose report of a model's robot (a top-level function: it may run in a worker)."""
    try:
        report = robot_pose_report(model)
    except ModelError as err:
        raise err.prefixed(("model",)) from None
    return document_json(report, max_bytes=max_bytes, loc=("model",), what="the pose of this robot",
                         ask="a robot of fewer links")


@router.post("/robots/pose", response_class=Response, responses=responses(RobotPoseOut),
             openapi_extra=robot_preset_examples())
async def post_pose(body: RobotPoseRequest, request: Request) -> Response:
    """A model's robot posed at its configuration: each URDF link's world frame (``position``, ``wxyz``,
    its ``body``), each contact's ``name``, ``link``, world ``position`` and unit ``normal``, and
    ``joints``: the actuated URDF joints in the order of J's columns (a floating base's six first)."""
    t, _ = model_size(body.model)
    data = await run_bounded(request, t, pose_json, body.model, bounds_of(request).settings.max_response_bytes,
                             ask="a model of fewer contacts")
    return Response(data, media_type="application/json")


def inspect_document(data: bytes, name: str, workdir: str) -> dict[str, Any]:
    """What ``POST /api/robots/inspect`` answers for the upload ``data`` (a top-level function: it runs in a
    worker), unpacked under ``workdir``."""
    package = read_robot_package(data, name, workdir=workdir)
    return {"summary": package.summary, "robot": package.robot_section(), "warnings": package.warnings}


_UPLOAD_BODY = {"requestBody": {"required": True, "description": "The URDF's text, or a .zip of a URDF with its meshes",
                                "content": {"application/zip": {"schema": {"type": "string", "format": "binary"}},
                                            "application/xml": {"schema": {"type": "string"}}}}}


@router.post("/robots/inspect", response_class=Response, openapi_extra=_UPLOAD_BODY,
             responses={**responses(RobotInspectOut), 413: ERROR_RESPONSES[413]})
async def post_inspect(request: Request, name: Optional[str] = Query(
        default=None, max_length=128, description="The file's name, for the messages (default: robot.urdf or robot.zip)")
        ) -> Response:
    """Read an uploaded robot: a URDF (``application/xml``) or a ``.zip`` of a URDF with its meshes
    (``application/zip``) as the body.  Answers its tree (links, joints, limits, the meshes read) and a
    model's ``robot`` section (``urdf_xml``, every actuated joint at 0 clipped to its limits, a default
    stiffness); or a 422 naming the element: the zip member, the link, the joint, the mesh file.  The
    limits are in the README ("Bringing a robot in")."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind and kind not in UPLOAD_TYPES:
        raise ModelError.single(("robot", "upload"), f"send the URDF's text (application/xml) or the zip's bytes "
                                                     f"(application/zip) as the body, not {kind[:60]}")
    data = await request.body()
    if not data:
        raise ModelError.single(("robot", "upload"), "the body is empty: send a URDF or a .zip of one")
    if name is not None and not _NAME.match(name):
        raise ModelError.single(("robot", "name"), "a file name without '/', '\\' or control characters")
    from ...engine.robot_package import is_zip

    name = name or ("robot.zip" if is_zip(data) else "robot.urdf")
    workdir = tempfile.mkdtemp(prefix="grasp-explorer-inspect-")
    try:
        doc = await bounds_of(request).run(request, inspect_document, data, name, workdir, ask=ASK_SMALLER_ROBOT)
    finally:  # (a worker stopped at the deadline may still be dying: try again a little later)
        shutil.rmtree(workdir, ignore_errors=True)
        if os.path.exists(workdir):
            asyncio.get_running_loop().call_later(RETRY_REMOVE_S, shutil.rmtree, workdir, True)
    return Response(document_json(doc, max_bytes=bounds_of(request).settings.max_response_bytes, loc=("robot",),
                                  what="the summary of this robot", ask="a robot of fewer links"),
                    media_type="application/json")

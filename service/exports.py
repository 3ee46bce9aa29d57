"""Exports of a stored design for ROS 2 / MoveIt 2: ``/designs/{id}/moveit.zip`` and
``/designs/{id}/trajectories``.

They are built from what the store holds (the spec, ``robot.urdf``, ``robot.srdf``,
``paths.json``) by an :class:`Exporter` that ``create_app(exporter=...)`` was given
(``modsynth serve`` passes :class:`worker.exports.DesignExports`; the service does not
import the engine).  Without one these routes answer 404 saying so.
"""
from __future__ import annotations

from typing import Annotated, Literal, Optional, Protocol

from fastapi import APIRouter, Depends, Response

from modsynth.service.artifacts import attachment, download_doc, not_ready
from modsynth.service.deps import StoreDep, design_or_404
from modsynth.service.records import Design
from modsynth.service.store import Store
from modsynth.service.views import engine_part

exports = APIRouter(tags=["artifacts"])


class Exporter(Protocol):
    """Builds exports of a stored design (see :class:`worker.exports.DesignExports`)."""

    def moveit_zip(self, spec: dict, urdf: str, srdf: str, timestamp: Optional[float],
                   paths_json: Optional[str] = None) -> bytes: ...

    def trajectories(self, paths_json: str, fmt: str) -> str: ...


ExporterDep = Annotated[Exporter, Depends(engine_part("exporter", "this server builds no exports: it was created "
                                                                 "without an exporter (`modsynth serve` provides one)"))]


def _artifacts(store: Store, d: Design, *names: str) -> list[str]:
    texts = [store.get_artifact(d.id, n) for n in names]
    missing = [n for n, t in zip(names, texts) if t is None]
    if missing:
        raise not_ready(d, missing[0])
    return texts  # type: ignore[return-value]


@exports.get("/designs/{design_id}/moveit.zip", operation_id="getMoveitPackage",
             summary="Download the MoveIt 2 config package", response_class=Response,
               responses=download_doc("application/zip"))
def get_moveit(design_id: str, store: StoreDep, exporter: ExporterDep) -> Response:
    """A MoveIt 2 configuration package of the arm (the Setup Assistant's layout; files
    under ``<robot>_moveit_config/``): URDF with ``<ros2_control>``, SRDF, kinematics
    (KDL), joint limits, OMPL, controllers, the obstacles as a ``.scene``, launch files, and the
    design's planned and followed segments as ``config/trajectories.json``."""
    d = design_or_404(store, design_id, with_spec=True)  # the obstacles go into the .scene
    urdf, srdf = _artifacts(store, d, "robot.urdf", "robot.srdf")
    paths = store.get_artifact(d.id, "paths.json")  # its planned and followed segments, when planned
    return attachment(d, "moveit.zip", exporter.moveit_zip(d.spec, urdf, srdf, d.job.finished_at, paths),
                       "application/zip")


@exports.get("/designs/{design_id}/trajectories", operation_id="getTrajectories",
             summary="Download the trajectories (JSON or CSV)", response_class=Response,
               responses=download_doc("application/json", "text/csv"))
def get_trajectories(design_id: str, store: StoreDep, exporter: ExporterDep,
                     format: Literal["json", "csv"] = "json") -> Response:
    """Every planned segment as a ``trajectory_msgs/JointTrajectory``-shaped document
    (``trajectories.json``: joint_names; points with positions, velocities,
    accelerations, time_from_start {sec, nanosec}) or as ``trajectories.csv``."""
    d = design_or_404(store, design_id)
    (paths,) = _artifacts(store, d, "paths.json")
    media = "text/csv" if format == "csv" else "application/json"
    return attachment(d, f"trajectories.{format}", exporter.trajectories(paths, format), media)

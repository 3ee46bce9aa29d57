"""Response models of the HTTP API and their construction from store objects."""
from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field

from modsynth.service.jobs import Job, JobStatus
from modsynth.service.records import Design, DesignSummary, Plan, spec_summary

PLOT_NAMES = ("joints", "torques", "clearance", "search", "candidates", "path_deviation")  # the plots of engine.export.plots (tests/test_viewer.py)


class Links(BaseModel):
    design: str
    job: str
    cancel: str
    urdf: str
    srdf: str
    bom: str
    bom_csv: str
    paths: str
    spec: str
    result: str
    artifacts_zip: str = Field(description="every file `modsynth design --out` writes, in one ZIP")
    moveit_zip: str = Field(description="the MoveIt 2 config package")
    trajectories: str = Field(description="the paths as JointTrajectory documents (JSON)")
    trajectories_csv: str
    plans: str = Field(description="POST new targets here to re-plan the arm (a planning job)")
    mappings: str = Field(description="POST a catalog here to re-map the design (a mapping job)")
    viewer: str = Field(description="the 3D viewer page (HTML)")
    plots: dict[str, str] = Field(description="PNG plots by name: joints, torques, clearance, search")


class Accepted(BaseModel):
    id: str = Field(description="the design id")
    job_id: str
    status: JobStatus
    links: Links
    revision_of: Optional[str] = Field(default=None, description="a mapping's revision: the design it re-maps")


class JobView(BaseModel):
    id: str
    design_id: str
    kind: Literal["design", "planning", "mapping"] = Field(
        description="design: the pipeline on a spec; mapping: re-map a design to another catalog (design_id is "
                    "the new revision); planning: re-plan a design's arm for new targets (see plan_id)")
    plan_id: Optional[str] = Field(default=None, description="the plan a planning job computes")
    status: JobStatus
    stage: Optional[str] = Field(description="design: search or planning; mapping: modules, urdf or "
                                             "planning; planning: ik or planning; never goes back, and a "
                                             "succeeded job ends at its kind's last stage")
    progress: float = Field(ge=0, le=1, description="overall, over the kind's stages; never goes back within "
                                                     "an attempt, 1.0 once done")
    message: Optional[str] = Field(default=None, description="the latest progress message (as the CLI prints "
                                                             "it, e.g. 'dof 3: start 5/64'); the outcome once done")
    eta_s: Optional[float] = Field(default=None, description="estimated seconds left at the mean rate of "
                                                             "progress so far; null until 1 % is done")
    attempts: int
    max_attempts: int
    error: Optional[str]
    cancel_requested: bool
    created_at: datetime
    started_at: Optional[datetime]
    finished_at: Optional[datetime]


class SpecSummary(BaseModel):
    name: Optional[str]
    n_task_locations: int
    n_obstacles: int
    dof_candidates: list[int]
    payload_kg: float
    seed: int


class DesignView(BaseModel):
    id: str
    name: Optional[str]
    created_at: datetime
    status: JobStatus
    job: JobView
    spec: SpecSummary
    result: Optional["ResultDoc"] = Field(description="the result.json document once the job is done")
    artifacts: list[str]
    links: Links
    revision_of: Optional[str] = Field(default=None, description="the design this revision re-maps (a mapping)")


class DesignItem(BaseModel):
    id: str
    name: Optional[str]
    created_at: datetime
    status: JobStatus
    links: Links


class DesignPage(BaseModel):
    items: list[DesignItem]
    total: int
    limit: int
    offset: int
    next: Optional[str] = Field(description="the next page, or null on the last page")


class PlanLinks(BaseModel):
    plan: str
    job: str
    cancel: str
    paths: str
    design: str


class PlanAccepted(BaseModel):
    id: str = Field(description="the plan id")
    job_id: str
    design_id: str
    status: JobStatus
    links: PlanLinks


class PlanView(BaseModel):
    id: str
    design_id: str
    created_at: datetime
    status: JobStatus
    job: JobView
    n_task_locations: int
    obstacles: Literal["design", "request"] = Field(description="whose obstacles are planned among")
    result: Optional[dict[str, Any]] = Field(
        description="once done: status, reason, targets (per TSL: reachable, reason, joint_values), "
                    "unreachable (indices), planning (segments with reasons and dense checks)")
    links: PlanLinks


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    """Every check of ``GET /readyz`` passed (each maps to ``"ok"``)."""

    status: Literal["ready"]
    checks: dict[str, str] = Field(description="database, database_file, workers, disk -> ok")


# ---- the documents a design produces (result.json, bom.json, paths.json) -----------
# Typed for the OpenAPI contract; each allows further fields, so that a stage may add one.


class _Doc(BaseModel):
    model_config = ConfigDict(extra="allow")


class DHRow(_Doc):
    a: float = Field(description="[m]")
    alpha: float = Field(description="[rad]")
    d: float = Field(description="[m]")


class TslError(_Doc):
    position: float = Field(description="[m]")
    orientation: Optional[float] = Field(default=None, description="rotation geodesic [rad]; null for a "
                                                                  "position-only TSL")


class SearchStep(_Doc):
    dof: int
    feasible: bool
    objective: Optional[float] = None
    seconds: float
    starts: Optional[int] = None
    reason: Optional[str] = None


class AsBuilt(_Doc):
    dh: list[DHRow]
    joint_values: Optional[list[list[float]]] = Field(default=None, description="[rad] per TSL, per joint")
    objective: Optional[float] = None
    tsl_errors: Optional[list[TslError]] = None
    min_obstacle_clearance: Optional[float] = None
    min_self_clearance: Optional[float] = None
    feasible: bool
    violations: list[str] = []
    twists: list[dict[str, Any]] = Field(default=[], description="per twist: method (slot|port|none), angle "
                                                                 "[rad], slot_index or hole_index, ...")
    attempts: list[dict[str, Any]] = []


class Combination(_Doc):
    variants: str = Field(examples=["LL"])
    feasible: bool
    peak_torque_ratio: float
    mass_kg: float
    torques_nm: list[list[float]] = Field(description="[N m] per TSL, per joint")
    energy_j: Optional[float] = None


class Modules(_Doc):
    units: list[str] = Field(examples=[["L3", "L4"]])
    exported: Optional[str] = None
    combinations: list[Combination]
    selected: Optional[str] = Field(default=None, description="null when no sequence is within the nominal torques")
    reason: Optional[str] = None


class PlannedSegment(_Doc):
    from_: int = Field(alias="from")
    to: int
    ok: bool
    reason: Optional[str] = None
    duration_s: Optional[float] = None
    wrapped_joints: list[str] = Field(default=[], description="continuous joints whose path ends whole turns "
                                                              "away from the TSL value")


class Planning(_Doc):
    ok: bool
    planner: Optional[str] = None
    segments: list[PlannedSegment]
    joint_values: Optional[list[list[float]]] = Field(default=None, description="[rad] the paths' TSL values")


class ResultDoc(_Doc):
    """``result.json``: the design, or why there is none."""

    model_config = ConfigDict(extra="allow", json_schema_extra={"examples": [{
        "status": "succeeded", "reason": "smallest feasible DoF among [2, 3, 4, 5, 6, 7, 8] is 2", "dof": 2,
        "dh": [{"a": 0.267, "alpha": -1.4649, "d": 0.2168}, {"a": 0.2994, "alpha": 1.1759, "d": 0.3074}],
        "joint_values": [[-1.2172, -2.1434], [-1.6641, -2.9652], [0.7953, -1.0054]], "objective": 0.0034,
        "tsl_errors": [{"position": 0.0026, "orientation": None}, {"position": 0.0021, "orientation": None},
                       {"position": 0.0008, "orientation": None}],
        "min_obstacle_clearance": 0.006, "min_self_clearance": 0.2194,
        "search": [{"dof": 5, "feasible": True, "objective": 0.0, "seconds": 0.67, "starts": 1, "reason": None},
                   {"dof": 2, "feasible": True, "objective": 0.0034, "seconds": 1.2, "starts": 3, "reason": None}],
        "seconds": 3.3}]})

    status: str = Field(description="succeeded or infeasible", examples=["succeeded"])
    reason: Optional[str] = None
    dof: Optional[int] = Field(default=None, description="the number of joints; null when no DoF was feasible")
    dh: Optional[list[DHRow]] = Field(default=None, description="standard (distal) DH, one row per joint")
    joint_values: Optional[list[list[float]]] = Field(default=None, description="[rad] per TSL, per joint")
    objective: Optional[float] = None
    tsl_errors: Optional[list[TslError]] = None
    min_obstacle_clearance: Optional[float] = Field(default=None, description="[m], negative = penetration")
    min_self_clearance: Optional[float] = Field(default=None, description="[m]")
    search: Optional[list[SearchStep]] = Field(default=None, description="the binary search over the DoF, "
                                                                         "in the order tried")
    seconds: Optional[float] = Field(default=None, description="wall time of the synthesis [s]")
    as_built: Optional[AsBuilt] = None
    modules: Optional[Modules] = None
    planning: Optional[Planning] = None
    buildable_search: Optional[list[dict[str, Any]]] = None


class BomPart(_Doc):
    part: str = Field(examples=["KA-58 actuator"])
    kind: str = Field(examples=["actuator"])
    variant: Optional[str] = Field(default=None, examples=["L"])
    length_m: Optional[float] = Field(default=None, description="[m], to the mm; null for parts without a length")
    quantity: int
    unit_mass_kg: float = Field(description="[kg], to the gram")
    total_mass_kg: float = Field(description="[kg], to the gram")
    mass_assumed: bool = Field(description="the mass is an assumption of the catalog (the paper gives none); "
                                           "yes/no in bom.csv")
    used_at: list[str] = Field(examples=[["joint 1", "joint 2"]])


class BomDoc(_Doc):
    """``bom.json``: the parts, the assembly notes per joint, and the catalog's assumptions."""

    model_config = ConfigDict(extra="allow", json_schema_extra={"examples": [{
        "units": ["L3", "L4"], "variants": "LL",
        "parts": [{"part": "KA-58 actuator", "kind": "actuator", "variant": "L", "length_m": None, "quantity": 2,
                   "unit_mass_kg": 0.357, "total_mass_kg": 0.714, "mass_assumed": False,
                   "used_at": ["joint 1", "joint 2"]},
                  {"part": "L parallel link module 0.475 m", "kind": "parallel_link", "variant": "L",
                   "length_m": 0.475, "quantity": 1, "unit_mass_kg": 0.32, "total_mass_kg": 0.32,
                   "mass_assumed": True, "used_at": ["joint 1"]}],
        "total_mass_kg": 2.074,
        "assembly": [{"joint": 1, "unit": "L3", "actuator": "KA-58", "input_port": "Ip1",
                      "mounting": "base plate through Ip1", "twist": None,
                      "output_links": ["parallel link 0.475 m", "perpendicular link 0.200 m"]}],
        "assumed_values": ["casings.L.input_mass_kg", "links.parallel.kg_per_m.L"]}]})

    units: list[str] = Field(examples=[["L3", "L4"]])
    variants: str = Field(examples=["LL"])
    parts: list[BomPart]
    total_mass_kg: float = Field(description="[kg], to the gram")
    assembly: list[dict[str, Any]] = Field(description="per joint: unit, actuator, input_port, mounting, twist, "
                                                       "output_links; then the tool flange")
    assumed_values: list[str]


class PathPoint(_Doc):
    t: float = Field(description="time from the segment's start [s]")
    q: list[float] = Field(description="joint values [rad], in joint_names order")


class PathSegment(_Doc):
    """One timed motion between consecutive TSLs.  The first point is the ``from`` TSL's
    joint values (the SRDF state ``tsl_<from>``, within the URDF's limits).  Points are
    not wrapped into [-pi, pi]: a continuous joint's path is continuous, so a segment that
    had to turn a joint past +-pi ends whole turns (2 pi) away from the ``to`` TSL's value,
    and lists that joint in ``wrapped_joints``; a revolute joint stays within its limits."""

    from_: int = Field(alias="from")
    to: int
    joint_names: list[str]
    points: list[PathPoint] = Field(description="empty when the segment failed")
    planner: str
    planning_seconds: float
    length_rad: Optional[float] = None
    duration_s: Optional[float] = None
    wrapped_joints: list[str] = []
    reason: Optional[str] = Field(default=None, description="why the segment failed (absent when planned)")


class PathsDoc(_Doc):
    """``paths.json``: a timed joint-space path per pair of consecutive TSLs."""

    model_config = ConfigDict(extra="allow", json_schema_extra={"examples": [{"segments": [{
        "from": 0, "to": 1, "joint_names": ["joint_1", "joint_2"],
        "points": [{"t": 0.0, "q": [-1.6493, -3.0302]}, {"t": 4.7, "q": [-1.3828, 2.2591]}],
        "planner": "RRTConnect", "planning_seconds": 0.4034, "length_rad": 5.959, "duration_s": 4.7,
        "wrapped_joints": []}]}]})

    segments: list[PathSegment]


def timestamp(t: Optional[float]) -> Optional[datetime]:
    return None if t is None else datetime.fromtimestamp(t, timezone.utc)


def links(design_id: str, job_id: str) -> Links:
    base = f"/designs/{design_id}"
    return Links(design=base, job=f"/jobs/{job_id}", cancel=f"/jobs/{job_id}/cancel",
                 urdf=f"{base}/urdf", srdf=f"{base}/srdf", bom=f"{base}/bom?format=json",
                 bom_csv=f"{base}/bom?format=csv", paths=f"{base}/paths",
                 spec=f"{base}/spec", result=f"{base}/result", artifacts_zip=f"{base}/artifacts.zip",
                 moveit_zip=f"{base}/moveit.zip", trajectories=f"{base}/trajectories?format=json",
                 trajectories_csv=f"{base}/trajectories?format=csv", plans=f"{base}/plans",
                 mappings=f"{base}/mappings",
                 viewer=f"{base}/viewer", plots={n: f"{base}/plots/{n}.png" for n in PLOT_NAMES})


def plan_links(plan_id: str, job_id: str, design_id: str) -> PlanLinks:
    return PlanLinks(plan=f"/plans/{plan_id}", job=f"/jobs/{job_id}", cancel=f"/jobs/{job_id}/cancel",
                     paths=f"/plans/{plan_id}/paths", design=f"/designs/{design_id}")


def plan_view(p: Plan) -> PlanView:
    return PlanView(id=p.id, design_id=p.design_id, created_at=timestamp(p.created_at), status=p.job.status,
                    job=job_view(p.job, p.id), n_task_locations=len(p.request["task_locations"]),
                    obstacles="design" if p.request.get("obstacles") is None else "request", result=p.result,
                    links=plan_links(p.id, p.job.id, p.design_id))


def job_view(j: Job, plan_id: Optional[str] = None) -> JobView:
    return JobView(id=j.id, design_id=j.design_id, kind=j.kind, plan_id=plan_id, status=j.status, stage=j.stage,
                   progress=min(max(j.progress, 0.0), 1.0), message=j.message, eta_s=j.eta_s,
                   attempts=j.attempts,
                   max_attempts=j.max_attempts, error=j.error, cancel_requested=j.cancel_requested,
                   created_at=timestamp(j.created_at), started_at=timestamp(j.started_at),
                   finished_at=timestamp(j.finished_at))


def design_item(d: DesignSummary) -> DesignItem:
    return DesignItem(id=d.id, name=d.name, created_at=timestamp(d.created_at), status=d.status,
                      links=links(d.id, d.job_id))


def design_view(d: Design) -> DesignView:
    """The design as ``GET /designs/{id}`` shows it; reads the spec only for an old row."""
    summary = SpecSummary(**(d.summary or spec_summary(d.spec)))  # a design stored before the summary: from the spec
    return DesignView(id=d.id, name=d.name, created_at=timestamp(d.created_at), status=d.job.status,
                      job=job_view(d.job), spec=summary, result=d.result,
                      artifacts=list(d.artifacts), links=links(d.id, d.job.id), revision_of=d.revision_of)

"""Planned and followed segments as ``trajectory_msgs/msg/JointTrajectory``-shaped documents and a CSV.

Input is the text of ``paths.json`` (a design's or a plan's): per segment ``joint_names``
and points ``{t [s], q [rad], qd [rad/s], qdd [rad/s^2]}``, from the timing stage for a
planned move (:mod:`engine.motion.timing`, TOPP-RA samples within the velocity and
acceleration limits) or from the follow of a process path (``kind`` "follow",
:mod:`engine.motion.follow_stage`: every pose of the path in order, timed along the tool's arc).

``trajectories.json``::

    {"segments": [{"from": 0, "to": 1, "ok": true, "kind": "plan",
                   "joint_trajectory": {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "world"},
                                        "joint_names": [...],
                                        "points": [{"positions": [...], "velocities": [...],
                                                    "accelerations": [...], "effort": [],
                                                    "time_from_start": {"sec": 1, "nanosec": 250000000}}]}}]}

The field names are the ROS 2 message's (``ros2 interface show
trajectory_msgs/msg/JointTrajectory``); ``time_from_start`` is a
``builtin_interfaces/Duration``.  A failed segment is kept, with ``ok: false``, its
``reason`` and no points (a followed path that was followed but misses its timing or
torques keeps its points).  ``kind`` says what a segment is: "plan", a planned free move
between two rows, or "follow", a followed process path; a followed one also has ``path``
(its index in the spec's ``paths``), ``wrench`` (6,) [N, N m] (the process wrench held
along it), ``path_pose`` (per point, the path parameter: the pose index, fractional
between poses) and ``torques_nm`` (per point, (n,) [N m]: gravity + inertia - J^T w, as
paths.json has them; not in ``effort``, which the JointTrajectoryController refuses).
``from`` and ``to`` are rows of the task (its TSLs and path samples in visiting order,
result.json's ``task_sequence``).  A move into a returning TSL (spec ``returns_to``,
CoBRA ``returnTo``) has ``returns_to``: the TSL whose joint values its last point is.
``trajectories.csv``: one row per point of every segment, columns ``segment, from, to,
time_from_start`` [s], then ``<joint>.position``, ``<joint>.velocity`` and
``<joint>.acceleration`` per joint (the joints of a design's segments are the same).
Positions are copied from ``paths.json`` exactly (``repr`` floats in the CSV).
"""
from __future__ import annotations

import csv
import io
import json
from typing import Any


def duration_msg(t: float) -> dict[str, int]:
    """``builtin_interfaces/Duration`` of t >= 0 [s]: whole seconds and nanoseconds < 1e9."""
    ns = round(float(t) * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _points(seg: dict[str, Any]) -> list[dict[str, Any]]:
    n = len(seg["joint_names"])
    out = []
    for p in seg.get("points", []):
        q = [float(v) for v in p["q"]]
        qd = [float(v) for v in p["qd"]] if "qd" in p else [0.0] * n
        qdd = [float(v) for v in p["qdd"]] if "qdd" in p else [0.0] * n
        out.append({"positions": q, "velocities": qd, "accelerations": qdd, "effort": [],
                    "time_from_start": duration_msg(p["t"])})
    return out


def trajectories(paths_json: str, frame_id: str = "world") -> dict[str, Any]:
    """The ``trajectories.json`` document of a ``paths.json`` text (see the module doc)."""
    segs = json.loads(paths_json)["segments"]
    out = []
    for s in segs:
        ok = "reason" not in s and bool(s.get("points"))
        doc: dict[str, Any] = {"from": s["from"], "to": s["to"], "ok": ok, "kind": s.get("kind", "plan")}
        if doc["kind"] == "follow":  # a followed process path (module doc)
            pts = s.get("points") or []
            doc.update(path=s["path"], wrench=[float(v) for v in s.get("wrench") or [0.0] * 6],
                       path_pose=[float(p["pose"]) for p in pts if "pose" in p])
            if s.get("torques_nm") is not None and len(s["torques_nm"]) == len(pts):
                doc["torques_nm"] = [[float(v) for v in row] for row in s["torques_nm"]]
        if "returns_to" in s:  # the move ends at TSL returns_to's joint values (a return)
            doc["returns_to"] = s["returns_to"]
        if not ok:
            doc["reason"] = s.get("reason", "no points")
        doc["joint_trajectory"] = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
                                   "joint_names": list(s["joint_names"]), "points": _points(s)}
        out.append(doc)
    return {"segments": out}


def trajectories_json(paths_json: str) -> str:
    """``trajectories.json`` text."""
    return json.dumps(trajectories(paths_json), indent=1)


def trajectories_csv(paths_json: str) -> str:
    """``trajectories.csv`` text: one row per point of every planned and followed segment
    (``segment`` is the index in ``trajectories.json``, whose ``kind`` says which)."""
    segs = json.loads(paths_json)["segments"]
    names = next((s["joint_names"] for s in segs), [])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["segment", "from", "to", "time_from_start"]
               + [f"{j}.{x}" for x in ("position", "velocity", "acceleration") for j in names])
    for k, s in enumerate(segs):
        if s["joint_names"] != names:
            raise ValueError(f"segment {k}: joint_names {s['joint_names']} differ from {names}")
        for src, p in zip(s.get("points", []), _points(s)):
            w.writerow([k, s["from"], s["to"], repr(float(src["t"]))]
                       + [repr(v) for v in p["positions"] + p["velocities"] + p["accelerations"]])
    return buf.getvalue()


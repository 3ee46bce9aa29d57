"""The design viewer: one HTML page with three.js, urdf-loader and the design's data.

:func:`viewer_html` assembles the page from ``engine/export/viewer_assets`` (the template
``viewer.html``, the app ``viewer.js`` and ``vendor.js``, the bundle of the npm packages
``three`` and ``urdf-loader``; see that folder's README).  The data (URDF text,
obstacles, TSL frames with their tolerances, the planned motion with the tool's trace,
the process paths (their poses, the samples the synthesis saw and the followed tool trace),
the point of least clearance from :mod:`engine.export.review`, and the designs checked,
result.json's ``candidates``, each other one with an arm with its own URDF and TSL joint
values, :func:`candidate_urdf`) is inlined as JSON.
With ``script_base=None`` the scripts are inlined too, so the page is one file that
draws from ``file://`` (browsers refuse module scripts there); with a URL prefix it loads
them from there (the service serves them under ``/viewer-assets/``).
"""
from __future__ import annotations

import html
import json
import re
from pathlib import Path
from typing import Mapping, Optional

import numpy as np

from modsynth.engine.candidates import arm_of
from modsynth.engine.composition import arm_urdf
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.synthesis.kinematics import dh_from_rows, pose_matrix
from modsynth.engine.task import Task
from modsynth.engine.export import plots
from modsynth.engine.export.names import resolve_prefix, spec_artifacts
from modsynth.engine.export.review import Review, review_design, row_names, tsl_joint_values, tsl_rows
from modsynth.engine.tolerance import tolerances_of

ASSETS = Path(__file__).resolve().parent / "viewer_assets"
SCRIPTS = ("vendor.js", "viewer.js")
ASSET_TYPES = {"vendor.js": "text/javascript", "viewer.js": "text/javascript"}


def asset(name: str) -> bytes:
    """The bytes of a served viewer asset (``vendor.js`` or ``viewer.js``)."""
    if name not in ASSET_TYPES:
        raise KeyError(name)
    return (ASSETS / name).read_bytes()


def _rows(T: np.ndarray) -> list[float]:
    """A (4, 4) pose as 16 row-major floats (three.js ``Matrix4.set`` order)."""
    return [round(float(x), 9) for x in np.asarray(T).reshape(-1)]


def _obstacles(rv: Review) -> list[dict]:
    out = []
    for k, ob in enumerate(rv.spec.obstacles):
        item = {"type": ob.type, "name": _obstacle_name(k, ob), "matrix": _rows(pose_matrix(ob.position, ob.rpy))}
        if ob.type == "box":
            item["size"] = list(ob.size)
        elif ob.type == "mesh":
            item.update(vertices=ob.vertices, faces=ob.faces)
        else:  # cylinder, sphere: drawn as their triangulation (the page draws meshes)
            item.update(_primitive_mesh(ob))
        out.append(item)
    return out


def _obstacle_name(k: int, ob) -> str:
    """Obstacle k's name as the checks' reasons give it (:mod:`engine.synthesis.collision`)."""
    return ob.name or f"obstacle {k}"


def _primitive_mesh(ob) -> dict:
    """The dimensions and a triangulation {vertices (V, 3) [m], faces (F, 3)} of a
    cylinder (64 sides, along local z) or sphere (icosphere of 2 subdivisions) obstacle."""
    import trimesh

    if ob.type == "cylinder":
        m, dims = trimesh.creation.cylinder(radius=ob.radius, height=ob.length, sections=64), \
            {"radius": ob.radius, "length": ob.length}
    else:
        m, dims = trimesh.creation.icosphere(subdivisions=2, radius=ob.radius), {"radius": ob.radius}
    return {**dims, "vertices": np.round(m.vertices, 9).tolist(), "faces": m.faces.tolist()}


def _row_q(rv: Review) -> list[Optional[list[float]]]:
    """The reported design's joint values (n,) [rad] at each row of the task (its TSLs and
    path samples in visiting order; None where it has none)."""
    q = tsl_joint_values(rv.result or {}) or []
    n = len(rv.timeline.joint_names) if rv.timeline is not None else None
    return [qk if n is None or len(qk) == n else None for qk in q]


def _tsls(rv: Review) -> list[dict]:
    """The user's TSLs (``spec.task_locations``), each with its ``row`` in the task."""
    tol = rv.task.targets.tol if rv.task is not None else tolerances_of(rv.spec)  # the one model (per
    # row): the drawn sphere encloses the TSL's region
    tp = np.where(np.isfinite(tol.reach_radius), tol.reach_radius, tol.scale_p)
    to = tol.angle
    q = _row_q(rv)
    out = []
    for k, (t, r) in enumerate(zip(rv.spec.task_locations, tsl_rows(rv))):
        rpy = t.orientation_rpy if t.orientation_rpy is not None else (0.0, 0.0, 0.0)
        out.append({"index": k, "row": r, "matrix": _rows(pose_matrix(t.position, rpy)),
                    "has_orientation": bool(tol.oriented[r]), "position_tolerance": float(tp[r]),
                    "orientation_tolerance": float(to[r]), "q": q[r] if r < len(q) else None})
    return out


def _paths(rv: Review) -> list[dict]:
    """The spec's process paths as the page draws them: per path its ``poses`` (M, 3) [m]
    (the polyline), the ``samples`` the synthesis saw (their ``row`` in the task, ``pose``
    index, pose ``matrix`` and the design's joint values ``q`` (n,) [rad] there), and once
    followed its ``follow``: the segment, start and end time [s], the tool ``trace`` (K, 3)
    [m] (the engine's FK of the followed states) and the largest deviation from the path."""
    layout = rv.task.layout if rv.task is not None else None
    rows = {pr.path: pr for pr in layout.path_rows} if layout is not None else {}
    follows = {f.path: f for f in rv.follows}
    q = _row_q(rv)
    out = []
    for p, path in enumerate(rv.spec.paths):
        pr, f = rows.get(p), follows.get(p)
        samples = []
        for r, i in zip(pr.rows, pr.poses) if pr is not None else ():
            pose = path.poses[i]
            rpy = pose.orientation_rpy if pose.orientation_rpy is not None else (0.0, 0.0, 0.0)
            samples.append({"row": r, "pose": i, "matrix": _rows(pose_matrix(pose.position, rpy)),
                            "has_orientation": pose.orientation_rpy is not None, "q": q[r] if r < len(q) else None})
        follow = None if f is None else {
            "segment": f.segment, "t0": round(float(f.t[0]), 6), "t1": round(float(f.t[-1]), 6),
            "trace": np.round(f.trace, 6).tolist(), "max_position_error_mm": float(1e3 * f.position_error.max()),
            "max_orientation_error_mrad": float(1e3 * f.orientation_error.max()),
            "max_normalized_error": float(f.normalized.max())}
        out.append({"index": p, "name": path.name, "poses": np.round([x.position for x in path.poses], 6).tolist(),
                    "samples": samples, "wrench": path.wrench_vector(), "follow": follow})
    return out


def _path(rv: Review) -> Optional[dict]:
    tl = rv.timeline
    if tl is None or not tl.is_path or rv.arm is None:
        return None
    return {"t": [round(float(x), 6) for x in tl.t], "q": np.round(tl.q, 6).tolist(),
            "trace": np.round(rv.tool_trace, 5).tolist(),
            "segments": [{"from": s["from"], "to": s["to"], "ok": s["ok"], "t0": s["t0"],
                          "reason": s.get("reason"), "kind": s.get("kind", "plan")} for s in tl.segments],
            "followed_states": [[int(f.at[0]), int(f.at[-1])] for f in rv.follows]}  # first, last index


def _least(rv: Review) -> Optional[dict]:
    lc = rv.least
    if lc is None:
        return None
    on_path = rv.timeline.is_path
    names = row_names(rv)
    where = None if on_path else names[int(lc.t)] if int(lc.t) < len(names) else f"TSL {int(lc.t)}"
    return {"value": lc.value, "t": lc.t if on_path else None, "tsl": None if on_path else int(lc.t), "where": where,
            "what": lc.what, "obstacle": lc.obstacle, "q": lc.q.tolist(),
            "on_arm": lc.on_arm.tolist(), "on_obstacle": lc.on_obstacle.tolist()}


def _summary(rv: Review, status: str) -> tuple[str, list[str]]:
    """The status line and the notes (what is missing and why) of the panel."""
    r, notes = rv.result, []
    if r is None:
        return f"job {status}: no result", ["no arm to show: the job ended without a result"]
    mods = r.get("modules") or {}
    units = "-".join(mods.get("units") or [])
    line = f"{r.get('status')}: {r.get('dof')}-DoF arm" + (f" {units}" if units else "")
    if r.get("status") != "succeeded" and r.get("reason"):
        notes.append(f"reason: {r['reason']}")
    if rv.arm is None:
        notes.append("no as-built arm to show (no URDF)")
    plan = r.get("planning")
    if plan is not None:
        line += ", planned" if plan.get("ok") else ", planning incomplete"
        for s in plan.get("segments", []):
            if not s.get("ok") and s.get("kind") == "follow":
                notes.append(f"path {s.get('path')} not followed: {s.get('reason')}")
            elif not s.get("ok"):
                notes.append(f"segment TSL {s['from']} → {s['to']} not planned: {s.get('reason')}")
        if rv.timeline is not None and not rv.timeline.is_path:
            notes.append("no planned motion: the arm is shown at its TSL poses")
    for f in rv.follows:
        line += f"; path {f.path} followed, {1e3 * f.position_error.max():.3g} mm from it at most"
    if rv.least is not None:
        line += f"; least clearance {1e3 * rv.least.value:.1f} mm (δ {1e3 * rv.spec.safety_margin:g} mm)"
    return line, notes


def _candidates(rv: Review, urdf: Optional[str]) -> list[dict]:
    """The designs checked (result.json's ``candidates``), as the page's table shows them,
    each with what the page needs to show its arm (:func:`_candidate_arm`)."""
    rows = (rv.result or {}).get("candidates") or []
    return [{"index": c["index"], "dof": c["dof"], "source": c["source"], "units": "-".join(c["units"]),
             "mass_kg": c["mass_kg"], "least_clearance_mm": None if c["least_clearance_m"] is None
             else round(1e3 * c["least_clearance_m"], 2), "cycle_time_s": c["cycle_time_s"],
             "outcome": "reported" if c["accepted"] else c["failed"]["check"] + " fails" if c["failed"]
             else "does the job" if c["margins_ok"] else "lacks the margins",
             "reason": None if c["failed"] is None else f"{c['failed']['check']}: {c['failed']['reason']}",
             **_failed_where(rv, c["failed"]), **_candidate_arm(rv, c, urdf)} for c in rows]


def _failed_where(rv: Review, failed: Optional[dict]) -> dict:
    """Where a candidate's failed check fails, from its reason: ``failed_tsl``, the first TSL
    it names (``TSL 1: ...``, or a segment's start in ``segment 0->1: ...``), where the page
    poses that candidate first (None without one), and ``failed_obstacles``, the indices of
    the obstacles it names (the page draws them in red)."""
    reason = (failed or {}).get("reason") or ""
    m = re.search(r"\bTSL (\d+)|\bsegment (\d+)->", reason)
    names = [_obstacle_name(k, ob) for k, ob in enumerate(rv.spec.obstacles)] if reason else []
    return {"failed_tsl": None if m is None else int(m.group(1) or m.group(2)),
            "failed_obstacles": [k for k, name in enumerate(names)
                                 if re.search(rf"(?<!\w){re.escape(name)}(?!\w)", reason)]}


def _candidate_arm(rv: Review, c: dict, urdf: Optional[str]) -> dict:
    """``selectable``: whether the page can show candidate row ``c``'s arm (the row has one:
    result.json's ``arm``, absent in results written before it); ``reported``: whether that is
    the page's own arm (``urdf``, with its path and least clearance: the accepted design's, or
    of an infeasible result the attempt it reports, whose arm is the result's own); else its
    ``urdf``, built from its own DH table and H/L sequence as checked (names prefixed as the
    design's files), its ``joint_names`` and its TSL joint values ``q`` (N, n) [rad]."""
    arm = c.get("arm")
    own = c["accepted"] or (arm is not None and arm == arm_of(rv.result))
    if own and urdf is not None and rv.arm is not None:
        return {"selectable": True, "reported": True}
    if arm is None or rv.task is None:
        return {"selectable": False, "reported": False}
    prefix = resolve_prefix(rv.spec.name_prefix, rv.spec.name)
    q = None if arm["joint_values"] is None else np.round(arm["joint_values"], 9).tolist()
    return {"selectable": True, "reported": False, "urdf": candidate_urdf(rv.task, arm),
            "joint_names": [f"{prefix}joint_{i + 1}" for i in range(len(arm["dh"]))],
            "q": None if q is None else [q[r] if r < len(q) else None for r in tsl_rows(rv)]}


def candidate_urdf(task: Task, arm: dict) -> str:
    """The ``robot.urdf`` of a candidate's ``arm`` (result.json's ``candidates``), as
    :func:`engine.composition.export_artifacts` and :func:`engine.export.names.spec_artifacts`
    write a design's: its DH table mapped to ``task``'s catalog again (idempotent on a snapped
    table, as :func:`engine.export.review.as_built_arm` does) with the bodies of its sequence."""
    spec, cat = task.spec, task.catalog
    urdf, _ = arm_urdf(task, map_dh(dh_from_rows(arm["dh"]), cat, spec.bounds), arm["variants"], cat)
    return spec_artifacts(spec, {"robot.urdf": urdf})["robot.urdf"]


def viewer_data(rv: Review, urdf: Optional[str], status: Optional[str] = None) -> dict:
    """The JSON the page draws.  urdf : robot.urdf text (None: no arm); status : the
    job's status, shown when the design has no result."""
    summary, notes = _summary(rv, status or (rv.result or {}).get("status", "unknown"))
    return {"title": rv.spec.name or "modsynth design", "summary": summary, "notes": notes,
            "urdf": urdf if rv.arm is not None else None,
            "joint_names": rv.timeline.joint_names if rv.timeline is not None else [],
            "safety_margin": rv.spec.safety_margin, "obstacles": _obstacles(rv), "tsls": _tsls(rv),
            "path": _path(rv), "paths": _paths(rv), "least_clearance": _least(rv),
            "candidates": _candidates(rv, urdf)}


def viewer_html(rv: Review, urdf: Optional[str], script_base: Optional[str] = None,
                status: Optional[str] = None) -> str:
    """The viewer page.  script_base None inlines the scripts (a single file for
    ``file://``); else e.g. ``"/viewer-assets/"``, where :data:`SCRIPTS` are served."""
    data = viewer_data(rv, urdf, status)
    if script_base is None:
        scripts = "\n".join(f"<script>\n{(ASSETS / s).read_text()}\n</script>" for s in SCRIPTS)
    else:
        scripts = "\n".join(f'<script src="{html.escape(script_base + s)}"></script>' for s in SCRIPTS)
    page = (ASSETS / "viewer.html").read_text()
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    parts = {"TITLE": html.escape(data["title"]), "SCRIPTS": scripts, "DATA": payload}
    return re.sub(r"\{\{(TITLE|SCRIPTS|DATA)\}\}", lambda m: parts[m.group(1)], page)


def design_views(spec, result: dict, artifacts: Mapping[str, str], task=None) -> dict[str, str | bytes]:
    """``viewer.html`` (one self-contained file) and ``plots/NAME.png`` for every plot the
    design has, by path.  task : the design's prepared :class:`engine.task.Task`, if the
    caller has it."""
    rv = review_design(spec, result, artifacts, task)
    files: dict[str, str | bytes] = {"viewer.html": viewer_html(rv, artifacts.get("robot.urdf"))}
    files.update({f"plots/{name}.png": png for name, png in plots.render_all(rv, plots.available(rv)).items()})
    return files


def design_files(spec, result: dict, artifacts: Mapping[str, str], task=None) -> dict[str, str | bytes]:
    """Every file of a design by path, as ``modsynth design --out`` writes them and
    ``artifacts.zip`` holds them: ``result.json``, the artifacts, ``spec.json`` (the validated
    spec, for ``modsynth plan/remap OUTDIR``) and :func:`design_views`.  spec : a
    :class:`engine.spec.TaskSpec` or its JSON dict."""
    spec_json = spec.model_dump_json(indent=2) if hasattr(spec, "model_dump_json") else json.dumps(spec, indent=2)
    return {"result.json": json.dumps(result, indent=2), **artifacts, "spec.json": spec_json,
            **design_views(spec, result, artifacts, task)}


def write_files(out: Path, files: Mapping[str, str | bytes]) -> list[str]:
    """Write ``files`` (path -> text or bytes) under ``out``; return their paths."""
    for name, content in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            (out / name).write_bytes(content)
        else:
            (out / name).write_text(content)
    return list(files)


def write_design_views(out: Path, spec, result: dict, artifacts: dict[str, str], task=None) -> list[str]:
    """Write :func:`design_views` under ``out``; return the written paths relative to ``out``."""
    return write_files(out, design_views(spec, result, artifacts, task))

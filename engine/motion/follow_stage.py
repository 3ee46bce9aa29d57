"""The planning stage's followed segments: one per process path, from its first sample's
joint values through every pose of the path (:mod:`engine.motion.follow`), timed and held
under the path's wrench.  :func:`follow_segment` gives the segment of ``paths.json`` (kind
"follow") and the joint values at the path's samples, where the follow put them (the
next segment starts from the last).
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.follow import follow, time_follow, torque_ratios, wrench_torques
from modsynth.engine.path_layout import PathRows
from modsynth.engine.task import Task


def follow_segment(task: Task, chain: Chain, validator, dynamics, q0: np.ndarray, pr: PathRows,
                   names: Sequence[str], vmax: np.ndarray, amax) -> tuple[dict, Optional[np.ndarray]]:
    """(the followed segment of path ``pr``, the followed joint values (len(pr.rows), n) [rad] at its
    samples, or None when it failed).

    The segment: from/to rows, ``kind`` "follow", ``path``, ``points`` (t, q, qd, qdd and the
    path parameter ``pose`` of each state), the deviation and step figures, the timing and the
    peak torque ratio under gravity, inertia and the wrench (with ``dynamics``; None: not checked)."""
    path = task.layout.paths[pr.path]
    tol = task.layout.tolerances[pr.path]
    M = len(path.poses)
    seg = {"from": pr.rows[0], "to": pr.rows[-1], "kind": "follow", "path": pr.path, "joint_names": list(names),
           "points": [], "poses": M, "samples": list(pr.poses), "skipped_by_synthesis": pr.skipped}
    fol = follow(chain, validator, tol, q0, 0, M - 1)
    seg.update(states=len(fol.q), max_step_rad=fol.max_step_rad, max_normalized_error=float(fol.error.max()),
               max_normalized_error_midpoint=fol.worst_midpoint)
    if not fol.ok:
        seg["reason"] = f"path {pr.path} not followed: {fol.reason}"
        return seg, None
    amax = np.broadcast_to(np.asarray(amax, dtype=float), vmax.shape)
    tm = time_follow(chain, fol.q, fol.pose, vmax, amax, speed=path.speed, times=path.times)
    w = np.asarray(path.wrench_vector(), dtype=float)
    seg["timing"] = {"method": "follow", "note": tm.reason}
    seg["wrench"] = w.tolist()
    if not tm.ok:
        seg["reason"] = f"path {pr.path}: the timing is not within the joint limits ({tm.reason})"
    if dynamics is not None:
        tau, ratio = torque_ratios(chain, dynamics, fol.q, tm.qd, tm.qdd, w)
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        seg["peak_torque_ratio"] = float(ratio[k, j])
        seg["torques_nm"] = tau.tolist()
        if ratio[k, j] > 1.0 + 1e-6:
            wtau = wrench_torques(chain, fol.q[k:k + 1], w)[0, j]
            seg.setdefault("reason", (
                f"path {pr.path}: joint {j + 1} needs {abs(tau[k, j]):.1f} N m near pose {fol.pose[k]:.0f} "
                f"(of which the wrench {np.round(w, 3).tolist()} N, N m gives {abs(wtau):.1f}), beyond its nominal "
                f"{dynamics.torque_limits[j]:.1f} N m"))
    seg["points"] = [{"t": float(t), "q": q.tolist(), "qd": v.tolist(), "qdd": a.tolist(), "pose": float(s)}
                     for t, q, v, a, s in zip(tm.t, fol.q, tm.qd, tm.qdd, fol.pose)]
    seg["duration_s"] = float(tm.t[-1])
    at = [int(np.flatnonzero(fol.pose == i)[0]) for i in pr.poses]  # the state at each sample's pose
    return seg, (fol.q[at] if "reason" not in seg else None)

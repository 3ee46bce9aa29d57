"""PNG plots of a design (matplotlib, Agg; no pyplot state, so safe in a server).

Each plot is :data:`WIDTH_PX` x :data:`HEIGHT_PX` pixels and is drawn from a
:class:`engine.export.review.Review`:

* ``joints``: joint angles [rad] and interval velocities [rad/s] against time, with the
  velocity limits;
* ``torques``: the static gravity torque of every joint along the path [N m], against
  its actuator's nominal and maximum torque; along a followed process path also the
  segment's own torques (paths.json's ``torques_nm``: gravity + inertia - J^T w, the
  process wrench included);
* ``clearance``: the exact obstacle and self clearances along the path [mm] against the
  safety margin delta, the least obstacle clearance marked;
* ``search``: the DoF search trace (DoF tried, feasible or not, objective, seconds);
* ``candidates``: every design the whole-job search checked (``result.json``'s
  ``candidates``), side by side: its least clearance against delta, its cycle time, its
  DoF, units and mass, and the check it failed;
* ``path_deviation``: along each followed process path, the tool's deviation from the path
  (:class:`engine.export.review.FollowView`): position error [mm], orientation error
  [mrad] and the normalized tolerance error (<= 1 within, log scale) per state.

A design without a planned path plots its TSL poses (x axis: TSL index).
:func:`available` says which plots a design has and why the others are missing.
"""
from __future__ import annotations

import io
from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from modsynth.engine import parallel

if TYPE_CHECKING:  # matplotlib is imported when a plot is drawn, not with the names
    from matplotlib.figure import Figure

    from modsynth.engine.export.review import Review

WIDTH_PX, HEIGHT_PX, DPI = 1200, 800, 100
NAMES = ("joints", "torques", "clearance", "search", "candidates", "path_deviation")


def _figure() -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI, layout="constrained")


def _xlabel(rv: Review) -> str:
    return "time along the planned path [s]" if rv.timeline.is_path else "TSL (no planned path)"


def _segment_marks(ax, rv: Review) -> None:
    """Dotted lines where a new planned segment starts; TSL ticks without a path."""
    if rv.timeline.is_path:
        for s in rv.timeline.segments[1:]:
            ax.axvline(s["t0"], color="0.7", lw=0.8, ls=":")
    else:
        from modsynth.engine.export.review import row_names

        names = row_names(rv)
        ax.set_xticks(rv.timeline.t, [names[int(k)] if int(k) < len(names) else f"TSL {int(k)}"
                                      for k in rv.timeline.t])


def _style(rv: Review) -> dict:
    """Lines along a path; unconnected markers at the TSL poses of a design without one."""
    return {} if rv.timeline.is_path else {"marker": "o", "ms": 9, "ls": "none"}


def joints_figure(rv: Review) -> Figure:
    """Joint angles (top) and velocities with their limits (bottom) against time."""
    tl = rv.timeline
    fig = _figure()
    ax_q, ax_v = fig.subplots(2, 1, sharex=True)
    for j, name in enumerate(tl.joint_names):
        ax_q.plot(tl.t, tl.q[:, j], label=name, **_style(rv))
    ax_q.set_ylabel("joint angle [rad]")
    ax_q.set_title(f"joint angles and velocities ({len(tl.t)} points)")
    ax_q.legend(loc="upper right", fontsize="small", ncols=min(4, len(tl.joint_names)))
    if rv.velocity is not None:
        mid = 0.5 * (tl.t[1:] + tl.t[:-1])
        for j, name in enumerate(tl.joint_names):
            ax_v.plot(mid, rv.velocity[:, j], lw=1, label=name)
        if rv.velocity_limits is not None:  # one pair of lines per distinct limit
            for k, lim in enumerate(sorted(set(np.round(rv.velocity_limits, 9)))):
                which = [i + 1 for i, v in enumerate(rv.velocity_limits) if abs(v - lim) < 1e-9]
                for sign in (1, -1):
                    ax_v.axhline(sign * lim, color="k", ls=("--", ":")[k % 2], lw=0.9,
                                 label=f"±{lim:.3f} rad/s limit (joints {', '.join(map(str, which))})"
                                 if sign > 0 else None)
        ax_v.legend(loc="upper right", fontsize="small", ncols=min(4, len(tl.joint_names) + 1))
    else:
        ax_v.text(0.5, 0.5, "no planned path: no velocities", ha="center", va="center",
                  transform=ax_v.transAxes)
    ax_v.set_ylabel("joint velocity [rad/s]\n(over each interval)")
    ax_v.set_xlabel(_xlabel(rv))
    for ax in (ax_q, ax_v):
        _segment_marks(ax, rv)
        ax.grid(alpha=0.3)
    return fig


def torques_figure(rv: Review) -> Figure:
    """Gravity torque per joint against its nominal and maximum torque, one panel each."""
    tl = rv.timeline
    n = len(tl.joint_names)
    cols = 1 if n <= 4 else 2
    rows = -(-n // cols)
    fig = _figure()
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    for j, name in enumerate(tl.joint_names):
        ax, unit = axes[j], rv.arm.mapping.labels(rv.arm.variants)[j]
        ax.plot(tl.t, rv.torques[:, j], color="C0", label="gravity torque", **_style(rv))
        for i, f in enumerate(fw for fw in rv.follows if fw.torques is not None):
            ax.plot(f.t, f.torques[:, j], color="C2", lw=1.2, label="followed path: gravity + inertia − Jᵀw"
                    if i == 0 else None)
        for sign in (1, -1):
            ax.axhline(sign * rv.nominal_torque[j], color="C1", ls="--", lw=1,
                       label=f"nominal {rv.nominal_torque[j]:g} N·m" if sign > 0 else None)
            ax.axhline(sign * rv.max_torque[j], color="C3", ls=":", lw=1,
                       label=f"max {rv.max_torque[j]:g} N·m" if sign > 0 else None)
        ax.set_ylabel(f"{name} ({unit})\n[N·m]")
        _segment_marks(ax, rv)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize="x-small", ncols=3)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[max(0, n - cols):n]:
        ax.set_xlabel(_xlabel(rv))
        ax.tick_params(labelbottom=True)
    wrenches = [f"path {f.path}: wrench {_num(f.wrench)} N, N·m" for f in rv.follows if f.torques is not None]
    head = f"static gravity torque per joint ({rv.arm.variants}, payload {rv.spec.payload_kg:g} kg)"
    fig.suptitle(head + (", and gravity + inertia − Jᵀw along the followed paths\n" + "; ".join(wrenches)
                         if wrenches else ""))
    return fig


def _num(v: np.ndarray) -> str:
    """A short list of numbers, e.g. ``[0, 0, -10, 0, 0, 0]``."""
    return "[" + ", ".join(f"{x:g}" for x in np.round(np.asarray(v, dtype=float), 3)) + "]"


def path_deviation_figure(rv: Review) -> Figure:
    """Along every followed process path: the tool's position error [mm] (top), orientation
    error [mrad] (middle) and normalized tolerance error (bottom, log scale, 1 = the
    tolerance's edge) per followed state against time, from the as-built FK."""
    fig = _figure()
    if not rv.follows:  # a point-to-point task (or no follow was planned): said so, as the other plots do
        ax = fig.subplots()
        ax.axis("off")
        ax.text(0.5, 0.5, "no followed process path: the task has no paths, or none was followed",
                ha="center", va="center", fontsize="large")
        return fig
    ax_p, ax_o, ax_n = fig.subplots(3, 1, sharex=True)
    worst = []
    for i, f in enumerate(rv.follows):
        c, name = f"C{i % 10}", rv.spec.paths[f.path].name if f.path < len(rv.spec.paths) else None
        label = f"path {f.path}" + (f" ({name})" if name else "") + f", {len(f.t)} states"
        ax_p.plot(f.t, 1e3 * f.position_error, color=c, lw=1, label=label)
        ax_o.plot(f.t, 1e3 * f.orientation_error, color=c, lw=1, label=label if f.oriented else label +
                  " (no orientation)")
        ax_n.plot(f.t, np.maximum(f.normalized, 1e-7), color=c, lw=1, label=label)
        worst.append(f"path {f.path}: max {1e3 * f.position_error.max():.3g} mm, "
                     f"{1e3 * f.orientation_error.max():.3g} mrad, normalized {f.normalized.max():.3g} "
                     f"(tolerance {1e3 * f.position_tolerance.min():.3g} mm"
                     + (f", {1e3 * f.orientation_tolerance.min():.3g} mrad)" if f.oriented else ")"))
    ax_n.set_yscale("log")
    ax_n.axhline(1.0, color="C3", ls="--", lw=1, label="tolerance edge (1)")
    top = max([1.0] + [float(f.normalized.max()) for f in rv.follows])
    ax_n.set_ylim(max(1e-7, min([1.0] + [float(np.maximum(f.normalized, 1e-7).min()) for f in rv.follows]) / 3),
                  3 * top)
    ax_p.set_ylabel("position error [mm]")
    ax_o.set_ylabel("orientation error [mrad]")
    ax_n.set_ylabel("normalized error\n(≤ 1 within tolerance)")
    ax_n.set_xlabel("time along the planned path [s]")
    for ax in (ax_p, ax_o):
        ax.set_ylim(bottom=0.0)
    for ax in (ax_p, ax_o, ax_n):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    if len(rv.follows) == 1:  # the path's pose index along the top
        f = rv.follows[0]
        sec = ax_p.secondary_xaxis("top", functions=(lambda t: np.interp(t, f.t, f.pose),
                                                     lambda s: np.interp(s, f.pose, f.t)))
        sec.set_xlabel("path pose")
    ax_p.set_title("tool deviation from the process path along the follow (as-built FK)\n" + "; ".join(worst))
    return fig


def clearance_figure(rv: Review) -> Figure:
    """Exact obstacle and self clearance [mm] against the safety margin delta."""
    tl, at = rv.timeline, rv.clearance_at
    fig = _figure()
    ax = fig.subplots()
    t = tl.t[at]
    if np.isfinite(rv.obstacle_clearance).any():
        ax.plot(t, 1e3 * rv.obstacle_clearance, label="to obstacles", **_style(rv))
    if np.isfinite(rv.self_clearance).any():
        ax.plot(t, 1e3 * rv.self_clearance, label="self (link boxes)", **_style(rv))
    delta = 1e3 * rv.spec.safety_margin
    ax.axhline(delta, color="C3", ls="--", label=f"δ = {delta:g} mm")
    if rv.least is not None:
        lc = rv.least
        ax.plot([lc.t], [1e3 * lc.value], "v", color="C3", ms=10)
        ax.annotate(f"least {1e3 * lc.value:.1f} mm\n{lc.what}\n↔ {lc.obstacle}", (lc.t, 1e3 * lc.value),
                    xytext=(12 if lc.t <= 0.6 * tl.t[-1] else -190, 30), textcoords="offset points",
                    fontsize="small",
                    arrowprops={"arrowstyle": "-", "color": "C3"})
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.set_ylabel("exact clearance [mm]")
    ax.set_xlabel(_xlabel(rv))
    ax.set_title(f"clearance along the path ({len(at)} states: link boxes and module cylinders)")
    _segment_marks(ax, rv)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    return fig


def search_figure(rv: Review) -> Figure:
    """The DoF search in the order tried: seconds per DoF (bars, green feasible, red not)
    and the objective reached (markers, log scale)."""
    trace = rv.result["search"]
    fig = _figure()
    ax = fig.subplots()
    x = np.arange(len(trace))
    feasible = [bool(s["feasible"]) for s in trace]
    ax.bar(x, [s["seconds"] for s in trace], color=["tab:green" if f else "tab:red" for f in feasible])
    ax.set_xticks(x, [f"#{i + 1}\ndof {s['dof']}\n{'feasible' if s['feasible'] else 'infeasible'}"
                      for i, s in enumerate(trace)])
    ax.set_ylabel("synthesis time [s] (bars)")
    ax.set_xlabel("DoF tried, in order")
    obj = [s.get("objective") for s in trace]
    ax2 = ax.twinx()
    ok = [i for i, o in enumerate(obj) if o is not None and o > 0]
    if ok:
        ax2.semilogy(ok, [obj[i] for i in ok], "kD", label="objective f")
        ax2.set_ylabel("objective f = sqrt(P_err) + sqrt(O_err) (markers)")
    for i, s in enumerate(trace):
        ax.annotate(f"{s['seconds']:.2f} s", (i, s["seconds"]), ha="center", va="bottom", fontsize="small")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color="tab:green", label="feasible"), Patch(color="tab:red", label="infeasible")],
              loc="upper left")
    ax.set_title(f"DoF search: {rv.result['status']}, dof {rv.result.get('dof')}")
    ax.grid(axis="y", alpha=0.3)
    return fig


def candidates_figure(rv: Review) -> Figure:
    """The designs checked, in order: least clearance [mm] (bars: green the reported design,
    blue another that does the job, red one that failed, its failed check below), delta
    dashed, and the cycle time [s] of those planned through (markers)."""
    rows = rv.result["candidates"]
    fig = _figure()
    ax = fig.subplots()
    x = np.arange(len(rows))
    clear = [1e3 * r["least_clearance_m"] if r["least_clearance_m"] is not None else 0.0 for r in rows]
    colors = ["tab:green" if r["accepted"] else "tab:blue" if r["failed"] is None else "tab:red" for r in rows]
    ax.bar(x, clear, color=colors)
    ax.axhline(1e3 * rv.spec.safety_margin, color="k", ls="--", lw=1, label="delta")
    labels = []
    for r in rows:
        what = ("reported" if r["accepted"] else f"{r['failed']['check']} fails" if r["failed"] is not None
                else "does the job" if r["margins_ok"] else "lacks the margins")
        mass = f"{r['mass_kg']:.2f} kg" if r["mass_kg"] is not None else "-"
        labels.append(f"#{r['index']} dof {r['dof']}\n{'-'.join(r['units']) or '-'}\n{mass}\n{what}")
    ax.set_xticks(x, labels, fontsize="small")
    ax.set_ylabel("least clearance at the TSLs [mm] (bars)")
    ax.set_xlabel("designs checked, in order (source: " + ", ".join(sorted({r["source"] for r in rows})) + ")")
    ax2 = ax.twinx()
    timed = [i for i, r in enumerate(rows) if r["cycle_time_s"] is not None]
    if timed:
        ax2.plot(timed, [rows[i]["cycle_time_s"] for i in timed], "kD", label="cycle time")
        ax2.set_ylim(bottom=0.0)
    ax2.set_ylabel("cycle time [s] (markers; planned designs)")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color="tab:green", label="reported"), Patch(color="tab:blue", label="does the job"),
                       Patch(color="tab:red", label="failed a check"), Line2D([], [], color="k", ls="--", label="delta"),
                       Line2D([], [], color="k", marker="D", ls="", label="cycle time")], loc="upper left")
    ax.set_title(f"{len(rows)} designs checked: {rv.result['status']}, dof {rv.result.get('dof')}")
    ax.grid(axis="y", alpha=0.3)
    return fig


FIGURES: dict[str, Callable[[Review], Figure]] = {
    "joints": joints_figure, "torques": torques_figure, "clearance": clearance_figure, "search": search_figure,
    "candidates": candidates_figure, "path_deviation": path_deviation_figure}


def missing(rv: Review, name: str) -> Optional[str]:
    """Why plot ``name`` cannot be drawn for this design, or None when it can."""
    if rv.result is None:
        return "the design has no result (its job did not end with one)"
    if name == "search":
        return None if rv.result.get("search") else "result.json has no search trace"
    if name == "candidates":
        return None if rv.result.get("candidates") else "no design was checked as built"
    if rv.timeline is None or rv.arm is None:
        return "the design has no as-built arm (the synthesis found no design to build)"
    if name == "path_deviation" and not rv.follows:
        return "the design followed no process path (no followed segment in paths.json)"
    if name == "clearance" and rv.clearance_at is None:
        return "no clearances were evaluated"
    return None


def available(rv: Review) -> list[str]:
    """The names of the plots this design has."""
    return [name for name in NAMES if missing(rv, name) is None]


def render_all(rv: Review, names: list[str]) -> dict[str, bytes]:
    """Every plot of ``names`` as PNG bytes, by name, drawn side by side on the cores that
    are free (:func:`engine.parallel.executor_for`: forked processes that inherit ``rv``;
    inline on one core).  The PNGs are those of :func:`render`, whatever the count."""
    if len(names) < 2:
        return {name: render(rv, name) for name in names}
    _warm()
    with parallel.executor_for({"review": rv}, min(parallel.usable_cores(), len(names))) as ex:
        return dict(zip(names, parallel.ordered_map(ex, _render_item, [(name,) for name in names])))


def _warm() -> None:
    """Import what drawing needs and load the fonts, once, before the workers fork (each
    would otherwise pay for it on its first plot)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 2), dpi=20, layout="constrained")
    fig.add_subplot().set_title("x")
    fig.savefig(io.BytesIO(), format="png")


def _render_item(name: str) -> bytes:
    """:func:`render` of the inherited review (a work item)."""
    return render(parallel.inherited("review"), name)


def render(rv: Review, name: str) -> bytes:
    """Plot ``name`` as PNG bytes (:data:`WIDTH_PX` x :data:`HEIGHT_PX`)."""
    why = missing(rv, name)
    if why is not None:
        raise ValueError(f"plot {name!r} is not available: {why}")
    fig = FIGURES[name](rv)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()

"""Process paths (issue 22) in the views and the exports of a design: the viewer draws each
path (its poses, the samples the synthesis saw, the followed tool trace), the plots show the
tool's deviation from the path and the followed segment's torques, and trajectories.json, its
CSV and the MoveIt package carry the followed segment's points exactly.

One real design, built once for the module by the CLI: CoBRA's traj_1 (1000 poses along a
line, 1 mm and 1 mrad), imported with ``modsynth import-cobra``, designed with ``modsynth
design`` (about 12 s) and exported with ``modsynth export --moveit``.
"""
from __future__ import annotations

import csv
import io
import json
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from modsynth.engine.export.moveit import package_files
from modsynth.engine.export.plots import WIDTH_PX, HEIGHT_PX, available, torques_figure
from modsynth.engine.export.review import Review, review_design, tsl_rows
from modsynth.engine.export.trajectories import trajectories_json
from modsynth.engine.export.viewer import _tsls
from modsynth.engine.spec import TaskSpec
from modsynth.engine.task import prepare_task

ROOT = Path(__file__).resolve().parents[1]
TRAJ_1 = ROOT / "tests" / "data" / "cobra" / "traj_1.json"
PATH_COLOR, FOLLOW_COLOR = (0x1F, 0x5F, 0xD0), (0xF0, 0x8C, 0x00)  # viewer.js's PATH_COLOR, FOLLOW_COLOR

pytestmark = pytest.mark.timeout(300)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=240)


@pytest.fixture(scope="module")
def design(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """The traj_1 design's directory and files, its trajectories and its MoveIt package."""
    tmp = tmp_path_factory.mktemp("path_views")
    spec_path, out, moveit = tmp / "spec.json", tmp / "out", tmp / "moveit"
    for args in (("import-cobra", str(TRAJ_1), "--out", str(spec_path)),
                 ("design", str(spec_path), "--out", str(out), "--quiet"),
                 ("export", str(out), "--moveit", str(moveit))):
        r = _cli(*args)
        assert r.returncode == 0, (args, r.stderr)
    read = lambda name: json.loads((out / name).read_text())  # noqa: E731
    html = (out / "viewer.html").read_text()
    data = json.loads(re.search(r'<script type="application/json" id="modsynth-data">(.*?)</script>', html,
                                re.S).group(1))
    paths = read("paths.json")
    follow = [s for s in paths["segments"] if s.get("kind") == "follow"]
    assert len(follow) == 1 and follow[0]["points"], paths["segments"]
    return SimpleNamespace(out=out, moveit=moveit, spec=read("spec.json"), result=read("result.json"), paths=paths,
                           follow=follow[0], data=data, traj=read("trajectories.json"),
                           csv=(out / "trajectories.csv").read_text())


def _review(d: SimpleNamespace) -> Review:
    artifacts = {n: (d.out / n).read_text() for n in ("paths.json", "robot.urdf", "robot.srdf")}
    return review_design(d.spec, d.result, artifacts)


def _at_pose(poses: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Positions (K, 3) of the polyline ``poses`` (M, 3) at path parameters s (K,)."""
    i = np.clip(np.floor(s).astype(int), 0, len(poses) - 2)
    u = (s - i)[:, None]
    return (1 - u) * poses[i] + u * poses[i + 1]


# ---- the viewer ---------------------------------------------------------------------


def test_viewer_draws_the_path_its_samples_and_the_followed_trace(design) -> None:
    d, spec_poses = design.data, design.spec["paths"][0]["poses"]
    assert d["tsls"] == []  # the samples are the path's, not ordinary TSLs
    (pp,) = d["paths"]
    poses = np.array([p["position"] for p in spec_poses])
    assert len(pp["poses"]) == len(spec_poses) == 1000
    assert np.abs(np.array(pp["poses"]) - poses).max() <= 5e-7  # rounded to 1 um
    seq = design.result["task_sequence"]  # the rows of the samples
    assert [(s["row"], s["pose"]) for s in pp["samples"]] == [
        (r, x["pose"]) for r, x in enumerate(seq) if x.get("path") == 0]
    assert [s["pose"] for s in pp["samples"]] == design.follow["samples"]
    joint_values = design.result["planning"]["joint_values"]
    assert all(s["q"] == joint_values[s["row"]] for s in pp["samples"])
    f = pp["follow"]
    pts = design.follow["points"]
    assert len(f["trace"]) == len(pts) and f["t0"] == 0.0 and f["t1"] == pytest.approx(pts[-1]["t"], abs=1e-6)
    # the followed tool trace is on the path: every state within its pose's 1 mm (plus the rounding)
    gap = np.linalg.norm(np.array(f["trace"]) - _at_pose(poses, np.array([p["pose"] for p in pts])), axis=1)
    assert gap.max() <= 1e-3 + 1e-6 and f["max_position_error_mm"] == pytest.approx(1e3 * gap.max(), abs=2e-3)
    assert f["max_normalized_error"] == pytest.approx(design.follow["max_normalized_error"], rel=1e-6)
    # the planned moves' trace leaves the followed states out (drawn in the path's own colour)
    assert d["path"]["followed_states"] == [[0, len(pts) - 1]]


def test_viewer_tsls_are_the_users_at_their_rows() -> None:
    """With TSLs and a path between them, a TSL's tolerance and joint values are its row's."""
    line = [{"position": [0.3, -0.1 + 0.02 * i, 0.3], "position_tolerance": 0.002} for i in range(11)]
    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0.0, 0.4], "position_tolerance": 0.004},
                                                       {"position": [0.2, 0.2, 0.3], "position_tolerance": 0.006}],
                                    "paths": [{"poses": line, "after": 0}]})
    task = prepare_task(spec)
    n_rows = len(task.spec.task_locations)
    rows = tsl_rows(Review(spec, None, None, None, task=task))
    assert rows == [0, n_rows - 1] and n_rows > 3
    result = {"joint_values": [[0.1 * r, 0.0] for r in range(n_rows)]}
    tsls = _tsls(Review(spec, result, None, None, task=task))
    assert [(t["index"], t["row"], t["q"]) for t in tsls] == [(0, 0, [0.0, 0.0]),
                                                              (1, n_rows - 1, [0.1 * (n_rows - 1), 0.0])]
    assert [t["position_tolerance"] for t in tsls] == [0.004, 0.006]


def test_viewer_page_renders_the_path(design) -> None:
    """The single-file viewer.html in headless Chromium: no error, the path's three objects
    built, and the path's blue and the followed trace's orange on the screen."""
    from tests.browser import Chromium, chromium_path, image

    if chromium_path() is None:
        pytest.fail("chromium is not installed: `make setup` installs Debian's chromium")
    browser = Chromium()
    try:
        page = browser.page()
        page.goto((design.out / "viewer.html").as_uri() + "?still")
        page.wait_for("window.modsynthViewer && window.modsynthViewer.ready", 90)
        page.pump(0.5)
        assert page.errors() == []
        drawn = page.evaluate("JSON.stringify(modsynthViewer.pathObjects.map(o => [o.poses.geometry.attributes.position"
                              ".count, o.samples.children.length, o.follow.geometry.attributes.position.count]))")
        (poses, samples, trace), = json.loads(drawn)
        assert poses > 100 and samples == len(design.follow["samples"]) and trace == len(design.follow["points"])
        page.evaluate(f"modsynthViewer.showRow({design.data['paths'][0]['samples'][-1]['row']})")
        page.pump(0.3)
        assert page.evaluate("document.getElementById('clock').textContent") == "path 0 pose 999"
        px = image(page.screenshot()).astype(int)
        for color, least in ((PATH_COLOR, 30), (FOLLOW_COLOR, 10)):
            near = (np.abs(px[..., :3] - np.array(color)).max(axis=-1) <= 40).sum()
            assert near >= least, f"{color}: {near} pixels"
        assert page.errors() == []
    finally:
        browser.close()


# ---- the plots ----------------------------------------------------------------------


def test_the_deviation_plot_is_written_and_is_the_followed_error(design) -> None:
    from PIL import Image

    png = (design.out / "plots" / "path_deviation.png").read_bytes()
    img = Image.open(io.BytesIO(png))
    assert img.size == (WIDTH_PX, HEIGHT_PX)
    px = np.asarray(img.convert("RGB")).astype(int)
    assert (px.max(axis=-1) - px.min(axis=-1) > 60).mean() > 0.0005  # drawn in colour
    rv = _review(design)
    assert "path_deviation" in available(rv)
    (f,) = rv.follows
    pts = design.follow["points"]
    assert f.path == 0 and len(f.t) == len(pts) and np.array_equal(f.pose, [p["pose"] for p in pts])
    # the engine's own figure of the follow's states, recomputed from the files
    assert float(f.normalized.max()) == pytest.approx(design.follow["max_normalized_error"], rel=1e-6)
    assert f.position_error.max() <= 1e-3 and f.orientation_error.max() <= 1e-3


def test_the_torques_plot_has_the_followed_torques(design) -> None:
    rv = _review(design)
    fig = torques_figure(rv)
    tau = np.array(design.follow["torques_nm"])
    for j, ax in enumerate(fig.axes[:tau.shape[1]]):
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("followed path")]
        assert len(lines) == 1 and np.array_equal(lines[0].get_ydata(), tau[:, j])
        assert np.allclose(lines[0].get_xdata(), [p["t"] for p in design.follow["points"]])
        nominal = [ln for ln in ax.get_lines() if ln.get_label().startswith("nominal")]
        assert len(nominal) == 1


# ---- the exports --------------------------------------------------------------------


def _check_follow_doc(doc: dict, src: dict) -> None:
    (seg,) = [s for s in doc["segments"] if s["kind"] == "follow"]
    assert (seg["from"], seg["to"], seg["path"], seg["ok"]) == (src["from"], src["to"], 0, True)
    assert seg["wrench"] == src["wrench"] and seg["torques_nm"] == src["torques_nm"]
    pts = seg["joint_trajectory"]["points"]
    assert len(pts) == len(src["points"]) == len(seg["path_pose"])
    for p, s, pose in zip(pts, src["points"], seg["path_pose"]):
        assert p["positions"] == s["q"] and p["velocities"] == s["qd"] and p["accelerations"] == s["qdd"]
        d = p["time_from_start"]
        assert d["sec"] + 1e-9 * d["nanosec"] == pytest.approx(s["t"], abs=1e-9) and pose == s["pose"]


def test_trajectories_carry_the_followed_segment_exactly(design) -> None:
    _check_follow_doc(design.traj, design.follow)
    rows = list(csv.reader(io.StringIO(design.csv)))[1:]
    k = [s.get("kind") for s in design.paths["segments"]].index("follow")
    mine = [r for r in rows if int(r[0]) == k]
    assert [[float(x) for x in r[4:4 + len(p["q"])]] for r, p in zip(mine, design.follow["points"])] == [
        p["q"] for p in design.follow["points"]] and len(mine) == len(design.follow["points"])


def test_moveit_package_carries_the_followed_segment(design) -> None:
    paths_json = (design.out / "paths.json").read_text()
    urdf, srdf = (design.out / "robot.urdf").read_text(), (design.out / "robot.srdf").read_text()
    pkg, files = package_files(design.spec, urdf, srdf, timestamp=0, paths_json=paths_json)
    assert files["config/trajectories.json"] == trajectories_json(paths_json)
    _check_follow_doc(json.loads(files["config/trajectories.json"]), design.follow)
    assert "config/trajectories.json" not in package_files(design.spec, urdf, srdf, timestamp=0)[1]
    assert (design.moveit / pkg / "package.xml").is_file()  # `modsynth export --moveit` wrote the package

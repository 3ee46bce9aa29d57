"""The viewer, the plots and the offline API docs, as a person sees them: in a real
headless Chromium (tests/browser.py), against a real server with a real worker and
against the CLI's single-file ``viewer.html`` opened from ``file://``.

Designs: the paper case, CoBRA PTP_3 (a CNC machine mesh) and the paper case with a
planning budget too small to plan anything (a design whose planning failed).  The API
runs them with two workers while the CLI runs PTP_3 beside it (the CLI's paper case is
the session's shared run, tests/conftest.py).
Set ``MODSYNTH_SCREENSHOT_DIR=docs`` to refresh the README's screenshot.
"""
from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Iterator

import numpy as np
import pytest

from tests.browser import Chromium, Page, chromium_path, differs_from_background, image
from tests.service_harness import PAPER_SPEC, ROOT, Cluster, JOB_WAIT_S, DESIGN_RUN_S

COBRA_SPEC = json.loads((ROOT / "examples" / "cobra_PTP_3.json").read_text())
#: a quick 2-DoF design whose motion cannot be planned within a 1 us budget
UNPLANNED_SPEC = {"name": "unplanned", "task_locations": [{"position": [0.3, 0.0, 0.3]}, {"position": [0.1, 0.3, 0.4]}],
                  "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.3, 0.3, 0.1]}],
                  "dof_candidates": [2], "max_starts": 16, "planning": {"time_budget_s": 1e-6}}
BACKGROUND = (0xEE, 0xF1, 0xF5)  # the viewer's scene background
PLOT_SIZE = (1200, 800)  # engine.export.plots.WIDTH_PX, HEIGHT_PX: the size the README states

pytestmark = pytest.mark.timeout(900)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> Iterator[SimpleNamespace]:
    tmp = tmp_path_factory.mktemp("viewer")
    cluster = Cluster(f"sqlite:///{tmp / 'modsynth.db'}", tmp)
    cli = {}
    try:
        cluster.start_api(workers=2)
        ids = {name: cluster.submit(spec) for name, spec in
               (("paper", PAPER_SPEC), ("cobra", COBRA_SPEC), ("unplanned", UNPLANNED_SPEC))}
        procs = {}
        for name, spec in (("cobra", COBRA_SPEC),):
            (tmp / f"{name}.json").write_text(json.dumps(spec))
            cli[name] = tmp / f"cli-{name}"
            procs[name] = subprocess.Popen([sys.executable, "-m", "modsynth.worker.cli", "design", str(tmp / f"{name}.json"),
                                            "--out", str(cli[name]), "--quiet"], cwd=ROOT,
                                           env={**os.environ, "PYTHONPATH": str(ROOT)},
                                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        # the CLI's paper case: the session's one real run (tests/conftest.py), made now if
        # no other file made it yet (beside the API's designs and the PTP_3 CLI run)
        paper = request.getfixturevalue("paper_cli")
        assert paper.returncode == 0, f"CLI paper: {paper.stderr}"
        cli = {"paper": paper.out, **cli}
        for name, p in procs.items():
            out, _ = p.communicate(timeout=DESIGN_RUN_S)
            assert p.returncode == 0, f"CLI {name}: {out}"
        for name, acc in ids.items():
            job = cluster.wait_status(acc["job_id"], {"succeeded", "infeasible", "failed", "cancelled"}, JOB_WAIT_S)
            # a design whose motion cannot be planned does not do the job: infeasible, its files kept
            assert job["status"] == ("infeasible" if name == "unplanned" else "succeeded"), (name, job, cluster.logs())
        yield SimpleNamespace(cluster=cluster, ids={k: v["id"] for k, v in ids.items()}, cli=cli, tmp=tmp)
    finally:
        cluster.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Chromium]:
    if chromium_path() is None:
        pytest.fail("chromium is not installed: `make setup` installs Debian's chromium")
    b = Chromium()
    yield b
    b.close()


@pytest.fixture
def page(browser: Chromium) -> Iterator[Page]:
    p = browser.page()
    yield p
    p.close()


# ---- plots --------------------------------------------------------------------------


def _png_ok(png: bytes) -> np.ndarray:
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    img = Image.open(io.BytesIO(png))
    img.verify()
    px = image(png)
    assert (px.shape[1], px.shape[0]) == PLOT_SIZE
    ink = (px.min(axis=-1) < 200).mean()  # not (near) white: axes, text and data
    data = (px.max(axis=-1).astype(int) - px.min(axis=-1) > 60).mean()  # coloured: the data (axes are grey)
    assert ink > 0.005 and data > 0.0002, f"plot looks blank: {ink:.4f} drawn, {data:.4f} in colour"
    return px


def test_cli_writes_plots_and_one_file_viewer(runs) -> None:
    for name, out in runs.cli.items():
        for plot in ("joints", "torques", "clearance", "search", "candidates"):
            _png_ok((out / "plots" / f"{plot}.png").read_bytes())
        page = (out / "viewer.html").read_text()
        assert "<script src" not in page and 'src="http' not in page and "<link rel=\"stylesheet\"" not in page
        assert "window.MS3" in page and '"urdf":"<?xml' in page.replace("\\u003c", "<")


def test_joint_angle_plot_is_the_paths_json_series(runs) -> None:
    """The plotted joint_1 series is paths.json's, segments back to back in time."""
    from modsynth.engine.export.review import review_design
    from modsynth.engine.export.plots import joints_figure

    out = runs.cli["paper"]
    paths = json.loads((out / "paths.json").read_text())
    ts, qs, t0 = [], [], 0.0
    for seg in paths["segments"]:
        ts += [t0 + p["t"] for p in seg["points"]]
        qs += [p["q"] for p in seg["points"]]
        t0 += seg["points"][-1]["t"]
    result = json.loads((out / "result.json").read_text())
    rv = review_design(PAPER_SPEC, result, {"paths.json": (out / "paths.json").read_text()})
    fig = joints_figure(rv)
    angles = [ln for ln in fig.axes[0].lines if not ln.get_label().startswith("_")]  # not the segment marks
    assert [ln.get_label() for ln in angles] == paths["segments"][0]["joint_names"]
    for j, line in enumerate(angles):
        np.testing.assert_allclose(line.get_xdata(), ts, atol=1e-12)
        np.testing.assert_allclose(line.get_ydata(), np.array(qs)[:, j], atol=1e-12)
    # velocities: the interval differences of the same points, within the reported limits
    v = next(ln for ln in fig.axes[1].lines if ln.get_label() == "joint_1").get_ydata()
    dq, dt = np.diff(np.array(qs)[:, 0]), np.diff(ts)
    inside = np.isfinite(v)
    np.testing.assert_allclose(v[inside], (dq / np.where(dt > 0, dt, 1))[inside], rtol=1e-9)
    assert np.nanmax(np.abs(v)) <= result["planning"]["velocity_limits"][0] * (1 + 1e-9)


def test_least_clearance_and_trace_against_brute_force_and_own_kinematics(runs) -> None:
    """The marked least clearance is the smallest over every path point (the engine's
    validator at full resolution), its witness points are that far apart, and the
    evaluated clearances never exceed the link boxes' computed by tests/independent.py
    (the module cylinders can only come closer); the tool trace is the tool's FK."""
    from tests import independent as ind
    from modsynth.engine.export.review import review_design

    out = runs.cli["paper"]
    result = json.loads((out / "result.json").read_text())
    rv = review_design(PAPER_SPEC, result, {"paths.json": (out / "paths.json").read_text()})
    every = np.array([rv.arm.validator.clearance(q).obstacle for q in rv.timeline.q])
    assert rv.least.value == pytest.approx(every.min(), abs=1e-12)
    assert np.linalg.norm(rv.least.on_arm - rv.least.on_obstacle) == pytest.approx(rv.least.value, abs=1e-6)
    assert rv.least.value >= PAPER_SPEC.get("safety_margin", 0.005) - 1e-9
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in result["as_built"]["dh"]])
    base, obs = ind.base_T(PAPER_SPEC), ind.obstacles(PAPER_SPEC)
    width = PAPER_SPEC.get("link_width", 0.04)
    for k, i in enumerate(rv.clearance_at[::10]):
        q = rv.timeline.q[i]
        boxes = min(ind.signed_distance(b, o) for _, b in ind.link_boxes(dh, q, width, base) for o in obs)
        assert rv.obstacle_clearance[10 * k] <= boxes + 1e-9
        np.testing.assert_allclose(rv.tool_trace[i], (base @ ind.chain(dh, q)[-1])[:3, 3], atol=1e-9)
    # the rebuilt arm's torques at the path's first point (TSL 0) are the pipeline's
    combo = next(c for c in result["modules"]["combinations"] if c["variants"] == result["modules"]["exported"])
    assert result["planning"]["tsl_notes"][0] == "kept"  # the path starts at the as-built TSL 0 values
    np.testing.assert_allclose(rv.timeline.q[0], result["as_built"]["joint_values"][0], atol=1e-12)
    np.testing.assert_allclose(rv.torques[0], combo["torques_nm"][0], atol=1e-9)


def test_api_lists_and_serves_plots(runs) -> None:
    http = runs.cluster.http
    for name, design_id in runs.ids.items():
        links = http.get(f"/designs/{design_id}").json()["links"]
        assert links["viewer"] == f"/designs/{design_id}/viewer"
        assert set(links["plots"]) == {"joints", "torques", "clearance", "search", "candidates", "path_deviation"}
        for plot, url in links["plots"].items():
            if name == "cobra" and plot != "clearance":
                continue  # the CLI's PTP_3 plots are checked above; one from the API suffices
            r = http.get(url, timeout=120)
            if plot == "path_deviation":  # these tasks have no process path: a 404 saying so
                assert r.status_code == 404 and "followed no process path" in r.text, r.text[:300]
                continue
            assert r.status_code == 200 and r.headers["content-type"] == "image/png", (name, plot, r.text[:300])
            _png_ok(r.content)
    r = http.get(f"/designs/{runs.ids['paper']}/plots/nope.png")
    assert r.status_code == 422 and r.json()["fields"][0]["field"] == "path.name"
    assert http.get("/designs/no-such-id/plots/joints.png").status_code == 404


# ---- the viewer in Chromium ---------------------------------------------------------


def _local(url: str, base: str) -> bool:
    return url.startswith((base + "/", "file://", "data:", "blob:", "about:"))


def _open(page: Page, url: str, base: str) -> dict:
    page.goto(url)
    page.wait_for("window.modsynthViewer && window.modsynthViewer.ready", 90)
    page.pump(0.5)
    assert page.errors() == []
    outside = [u for u in page.requests() if not _local(u, base)]
    assert outside == [], f"requests left 127.0.0.1: {outside}"
    return page.evaluate("modsynthViewer.state()")


def _viewer_url(runs, name: str, where: str) -> str:
    if where == "api":
        return f"{runs.cluster.base}/designs/{runs.ids[name]}/viewer"
    return (runs.cli[name] / "viewer.html").as_uri()


@pytest.mark.parametrize("name", ["paper", "cobra"])
@pytest.mark.parametrize("where", ["api", "file"])
def test_viewer_draws_the_arm_and_plays_the_path(runs, page: Page, name: str, where: str) -> None:
    state = _open(page, _viewer_url(runs, name, where) + "?still", runs.cluster.base)
    assert state["robot"] and state["duration"] > 1 and not state["playing"]
    shot = page.screenshot()
    drawn = differs_from_background(shot, BACKGROUND)
    assert drawn > 0.1, f"canvas looks blank: {drawn:.3f} of the pixels differ from the background"
    arm = page.evaluate("modsynthViewer.armPixelFraction()")
    assert arm > 0.003, f"the arm covers {arm:.4f} of the canvas"
    lc = page.evaluate("modsynthViewer.data.least_clearance")
    assert lc is not None and lc["value"] >= runs_margin(name) - 1e-9
    if name == "cobra" and where == "api" and os.environ.get("MODSYNTH_SCREENSHOT_DIR"):
        page.evaluate(f"modsynthViewer.setTime({lc['t']})")
        page.pump(1.0)
        Path(os.environ["MODSYNTH_SCREENSHOT_DIR"], "viewer-cobra-ptp3.png").write_bytes(page.screenshot())
    page.evaluate("modsynthViewer.play()")
    page.pump(0.5)
    first, s1 = page.screenshot(), page.evaluate("modsynthViewer.state()")
    page.pump(1.0)
    second, s2 = page.screenshot(), page.evaluate("modsynthViewer.state()")
    assert s1["playing"] and s2["playing"]
    assert s2["scrubber"] != s1["scrubber"] and s2["t"] != s1["t"]
    # the page's scrubber shows the playback time (per mille of the duration), both read in
    # one state() call: two evaluations would let the animation run in between
    for st in (s1, s2):
        assert st["scrubber"] == math.floor(1000 * st["t"] / st["duration"] + 0.5), st
    changed = (np.abs(image(first).astype(int) - image(second).astype(int)).max(axis=-1) > 0).mean()
    assert changed > 0.001, f"playback: only {changed:.5f} of the pixels changed in 1 s"
    assert page.errors() == []


def test_viewer_lists_the_designs_checked(runs, page: Page) -> None:
    """Issue 25, item 3: the page's table of the designs the search checked is result.json's
    candidates, one row each in order, the reported one marked (the CLI's paper case)."""
    result = json.loads((runs.cli["paper"] / "result.json").read_text())
    _open(page, _viewer_url(runs, "paper", "file") + "?still", runs.cluster.base)
    shown = page.evaluate("!document.getElementById('designs').hidden")
    rows = page.evaluate("[...document.querySelectorAll('#candidates tbody tr')].map(tr => "
                         "({cls: tr.className, cells: [...tr.cells].map(td => td.textContent)}))")
    assert shown and len(rows) == len(result["candidates"]) >= 2
    for row, c in zip(rows, result["candidates"]):
        assert row["cells"][:4] == [str(c["index"]), str(c["dof"]), c["source"], "-".join(c["units"]) or "-"]
        assert row["cells"][5] == f"{1e3 * c['least_clearance_m']:.2f}"
        classes = row["cls"].split()
        assert ("reported" in classes) == c["accepted"] and ("pick" in classes) == (c["arm"] is not None), classes
        assert row["cells"][7] == ("reported" if c["accepted"] else f"{c['failed']['check']} fails" if c["failed"]
                                   else "does the job" if c["margins_ok"] else "lacks the margins")


def test_viewer_switches_between_the_designs_checked(paper_cli, page: Page, tmp_path: Path) -> None:
    """Issue 25, item 3: a click on a checked design's row shows that design's own arm (the URDF
    of its row in result.json's candidates, posed at its TSL joint values: the page's tool is
    where tests/independent.py's kinematics of its DH table put it), first at the TSL where its
    check fails, names that check and its reason, draws the obstacle it names in red and hides
    the reported motion; a click on the reported row brings the reported arm and its motion
    back (the CLI's paper case, file://).  The reported row's arm rebuilds robot.urdf exactly."""
    from tests import independent as ind
    from modsynth.engine.export.viewer import candidate_urdf
    from modsynth.engine.spec import TaskSpec
    from modsynth.engine.task import prepare_task

    out = paper_cli.out
    rows = json.loads((out / "result.json").read_text())["candidates"]
    [won] = [c for c in rows if c["accepted"]]
    others = [c for c in rows if not c["accepted"]]
    assert others and all(c["arm"] for c in rows)
    task = prepare_task(TaskSpec.model_validate_json((out / "spec.json").read_text()))
    assert candidate_urdf(task, won["arm"]) == (out / "robot.urdf").read_text()
    state = _open(page, (out / "viewer.html").as_uri() + "?still", "file://")
    assert state["design"] == "reported" and state["mode"] == "path"
    reported_shot, reported_tool = page.screenshot(), state["tool"]
    page.click("#designs summary")  # open the table
    base, width = ind.base_T(PAPER_SPEC), 470  # the panel covers the canvas left of x = 470 px
    for c in others:
        page.click(f"#candidates tbody tr:nth-child({c['index']})")
        page.pump(0.5)
        s = page.evaluate("modsynthViewer.state()")
        assert s["design"] == str(c["index"]) and s["mode"] == "tsl" and not s["playing"], s
        k, reason = s["tsl"], c["failed"]["reason"]
        assert f"TSL {k}:" in reason or f"segment {k}->" in reason, (k, reason)  # where it fails
        assert s["joints"] == [f"joint_{i + 1}" for i in range(len(c["arm"]["dh"]))]
        dh = np.array([[r["a"], r["alpha"], r["d"]] for r in c["arm"]["dh"]])
        tool = (base @ ind.chain(dh, c["arm"]["joint_values"][k])[-1])[:3, 3]
        np.testing.assert_allclose(s["tool"], tool, atol=1e-6)
        assert np.linalg.norm(np.subtract(s["tool"], reported_tool)) > 0.01
        notes = page.evaluate("document.getElementById('notes').textContent")
        assert f"fails {c['failed']['check']}: {c['failed']['reason']}" in notes, notes
        assert not any(r["text"].startswith("least clearance") for r in s["labels"]), s["labels"]
        assert page.evaluate("document.getElementById('play').disabled")
        red = page.evaluate("modsynthViewer.data.obstacles.map(o => "
                            "modsynthViewer.scene.getObjectByName(o.name).material.color.getHex() === 0xe04040)")
        assert [i for i, r in enumerate(red) if r] == [i for i in range(len(PAPER_SPEC["obstacles"]))
                                                       if f"obstacle {i} " in reason + " "]
        assert page.evaluate("document.querySelector('#candidates tr.shown').cells[0].textContent") == str(c["index"])
        shot = page.screenshot()
        changed = (np.abs(image(shot)[:, width:].astype(int) - image(reported_shot)[:, width:].astype(int))
                   .max(axis=-1) > 24).mean()
        assert changed > 0.01, f"design {c['index']}: only {changed:.4f} of the canvas changed"
        (tmp_path / f"design-{c['index']}.png").write_bytes(shot)
        if os.environ.get("MODSYNTH_SCREENSHOT_DIR"):
            Path(os.environ["MODSYNTH_SCREENSHOT_DIR"], f"viewer-paper-design-{c['index']}.png").write_bytes(shot)
    page.click(f"#candidates tbody tr:nth-child({won['index']})")
    page.pump(0.5)
    s = page.evaluate("modsynthViewer.state()")
    assert s["design"] == "reported" and s["mode"] == "path" and s["joints"] == state["joints"]
    assert page.evaluate("document.getElementById('design').value") == "reported"
    np.testing.assert_allclose(s["tool"], reported_tool, atol=1e-9)
    assert not page.evaluate("document.getElementById('play').disabled")
    assert not any(page.evaluate("modsynthViewer.data.obstacles.map(o => "
                                 "modsynthViewer.scene.getObjectByName(o.name).material.color.getHex() === 0xe04040)"))
    page.evaluate("modsynthViewer.play()")
    page.pump(0.5)
    assert page.evaluate("modsynthViewer.state()")["playing"]
    assert page.errors() == []


def _obstacle_boxes(data: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    """The world axis-aligned box (lo, hi) of each obstacle the page draws, from its data."""
    out = []
    for ob in data["obstacles"]:
        T = np.asarray(ob["matrix"], dtype=float).reshape(4, 4)
        if ob["type"] == "box":
            half = np.asarray(ob["size"]) / 2
            pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        else:
            pts = np.asarray(ob["vertices"], dtype=float)
        world = pts @ T[:3, :3].T + T[:3, 3]
        out.append((world.min(axis=0), world.max(axis=0)))
    return out


@pytest.mark.parametrize("name", ["paper", "cobra"])
def test_viewer_axes_labels_and_camera(runs, page: Page, name: str) -> None:
    """Issue 25, item 10: world axes with their scale; labels that do not overlap; a camera that
    starts outside every obstacle (checked against the obstacles' own world boxes)."""
    state = _open(page, _viewer_url(runs, name, "api") + "?still", runs.cluster.base)
    assert page.evaluate("!!modsynthViewer.scene.getObjectByName('world-axes')")
    texts = [r["text"] for r in state["labels"]]
    length = state["axisLength"]
    assert f"x ({length:g} m)" in texts and {"y", "z"} <= set(texts), texts
    assert f"{length:g} m long" in page.evaluate("document.getElementById('help').textContent")
    rects = state["labels"]
    assert len(rects) >= 4
    for i, a in enumerate(rects):
        for b in rects[i + 1:]:
            apart = (a["x"] + a["w"] <= b["x"] or b["x"] + b["w"] <= a["x"] or
                     a["y"] + a["h"] <= b["y"] or b["y"] + b["h"] <= a["y"])
            assert apart, f"labels overlap: {a} and {b}"
    eye = np.asarray(state["camera"])
    data = page.evaluate("modsynthViewer.data")
    for lo, hi in _obstacle_boxes(data):
        assert not ((lo <= eye) & (eye <= hi)).all(), f"the camera {eye} starts inside an obstacle {lo}..{hi}"
    assert page.errors() == []


def runs_margin(name: str) -> float:
    return {"paper": PAPER_SPEC, "cobra": COBRA_SPEC}[name].get("safety_margin", 0.005)


def test_design_whose_planning_failed_shows_its_poses(runs, page: Page) -> None:
    state = _open(page, _viewer_url(runs, "unplanned", "api"), runs.cluster.base)
    assert state["robot"] and state["mode"] == "tsl" and state["duration"] == 0 and not state["playing"]
    assert page.evaluate("document.getElementById('play').disabled")
    assert "not planned" in page.evaluate("document.getElementById('notes').textContent")
    assert page.evaluate("modsynthViewer.armPixelFraction()") > 0.003
    for k in range(len(UNPLANNED_SPEC["task_locations"])):
        page.evaluate(f"modsynthViewer.showTsl({k})")
    page.pump(0.3)
    assert differs_from_background(page.screenshot(), BACKGROUND) > 0.1
    assert page.errors() == []


def test_viewer_of_a_design_without_a_result(runs, page: Page) -> None:
    """A queued design (no worker picks it up here) shows its task without an arm."""
    http = runs.cluster.http
    runs.cluster.stop_api()  # stops its worker too; the next API runs none
    runs.cluster.start_api(workers=0)
    acc = runs.cluster.submit({**PAPER_SPEC, "name": "waiting"})
    assert http.get(f"/designs/{acc['id']}").json()["status"] == "queued"
    state = _open(page, f"{runs.cluster.base}/designs/{acc['id']}/viewer", runs.cluster.base)
    assert not state["robot"]
    assert differs_from_background(page.screenshot(), BACKGROUND) > 0.05
    assert http.get(f"/designs/{acc['id']}/plots/joints.png").status_code == 404


@pytest.mark.parametrize("path, ready", [
    ("/docs", "document.querySelectorAll('#swagger-ui .opblock').length"),
    ("/redoc", "document.querySelectorAll('[data-section-id]').length")])
def test_api_docs_render_offline(runs, page: Page, path: str, ready: str) -> None:
    base = runs.cluster.base
    page.goto(base + path)
    n = page.wait_for(ready, 90)
    assert n >= 5, f"{path}: only {n} operations rendered"
    page.pump(0.5)
    assert page.errors() == []
    outside = [u for u in page.requests() if not _local(u, base)]
    assert outside == [], f"requests left 127.0.0.1: {outside}"


def test_the_service_names_the_engine_plots_and_needs_a_renderer(tmp_path: Path) -> None:
    """The service lists the engine's plot names; an app made without a renderer (the
    service does not import the engine) says so instead of drawing."""
    from fastapi.testclient import TestClient

    from modsynth.service.app import create_app
    from modsynth.service.schemas import PLOT_NAMES
    from modsynth.service.settings import Settings
    from modsynth.engine.export.plots import NAMES

    assert PLOT_NAMES == NAMES
    with TestClient(create_app(Settings(data_dir=tmp_path))) as client:
        design = client.post("/designs", json=PAPER_SPEC).json()
        r = client.get(f"/designs/{design['id']}/viewer")
        assert r.status_code == 404 and "renderer" in r.json()["message"]
        assert client.get("/docs").status_code == 200  # the docs need no engine


def test_vendor_bundle_exports_what_the_viewer_uses() -> None:
    """vendor.js keeps only the named parts of three.js: every THREE.X in viewer.js is one."""
    import re

    assets = ROOT / "engine" / "export" / "viewer_assets"
    used = set(re.findall(r"THREE\.([A-Za-z0-9_]+)", (assets / "viewer.js").read_text()))
    entry = (assets / "src" / "vendor-entry.js").read_text()
    listed = set(re.findall(r"[A-Za-z0-9_]+", entry[entry.index("const THREE = {"):entry.index("};")]))
    assert used and used <= listed, f"add to src/vendor-entry.js and rebuild: {sorted(used - listed)}"

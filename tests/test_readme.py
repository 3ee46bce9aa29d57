"""The README's commands do what it says: every ```sh block of README.md, then of docs/*.md (in
file-name order), in order, in a temporary copy of the repository, with a real ``make run``
server on a free port.

What is run, exactly (the README says the same):

- the files of the repository (``git ls-files``: tracked and untracked-but-not-ignored, as
  they are in the work tree) are copied to a temporary directory;
- its ``.venv`` is this test's interpreter: ``.venv/bin/python`` links to it,
  ``.venv/bin/modsynth`` runs ``python -m modsynth.worker.cli`` with the copy on ``PYTHONPATH``,
  and the Makefile's install stamps are fresh, so ``make`` installs nothing;
- ``make run`` starts in the background (its own process group) with ``PORT`` set to a
  free port, and the next command waits for ``/healthz``; ``API`` points at that port;
- ``make test`` is skipped (it is the suite that runs this test);
- every other command runs verbatim, in one ``bash`` (so shell variables carry from one
  command to the next), each command's stdout and stderr captured apart.

Each command's exit status must be 0 and its output must have the shape the README
describes (checked per command below).
"""
from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import httpx
import pytest

from tests.service_harness import ROOT, free_port, wait_for

README = ROOT / "README.md"


def documents() -> list[Path]:
    """The README, then every page of docs/ in file-name order: the order their commands run in."""
    return [README, *sorted((ROOT / "docs").glob("*.md"))]


def sh_blocks(text: str) -> list[list[str]]:
    """The commands of each ```sh block: comment and blank lines dropped, backslash
    continuations joined."""
    blocks = []
    for body in re.findall(r"^```sh\n(.*?)^```", text, flags=re.S | re.M):
        cmds, cur = [], ""
        for line in body.splitlines():
            if not cur and (not line.strip() or line.lstrip().startswith("#")):
                continue
            cur += line
            if cur.endswith("\\"):
                cur = cur[:-1] + " "
                continue
            cmds.append(cur.strip())
            cur = ""
        blocks.append(cmds)
    return blocks


def copy_repo(dst: Path) -> None:
    """The repository's files as they are in the work tree (no .venv, data or out/)."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=ROOT, capture_output=True, text=True)
    if listed.returncode == 0:
        for name in filter(None, listed.stdout.split("\0")):
            src = ROOT / name
            if src.is_file():
                (dst / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst / name)
    else:  # not a git checkout
        shutil.copytree(ROOT, dst, dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns(".git", ".venv", "data", "out", "__pycache__"))


def fake_venv(clone: Path) -> None:
    """``.venv`` made of this interpreter (already set up by ``make test``)."""
    bin_dir = clone / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "python").symlink_to(sys.executable)
    tool = bin_dir / "modsynth"
    tool.write_text(f'#!/bin/sh\nPYTHONPATH={shlex.quote(str(clone))} exec {shlex.quote(sys.executable)} '
                    f'-m modsynth.worker.cli "$@"\n')
    tool.chmod(0o755)
    time.sleep(0.01)
    for stamp in (".installed-runtime", ".installed-test"):
        (clone / ".venv" / stamp).touch()  # newer than pyproject.toml: make installs nothing


def script(commands: list[str], api: str) -> str:
    """One bash script: each command's stdout/stderr/exit status into out/<k>.{out,err,rc}."""
    lines = ["set -u", "mkdir -p .readme"]
    for k, cmd in enumerate(commands):
        io = f">.readme/{k}.out 2>.readme/{k}.err"
        bare = cmd.split(" #")[0].strip()
        if bare == "make test":
            lines.append(f"echo skipped {io}; echo 0 >.readme/{k}.rc")
        elif bare == "make run":
            lines.append(f"setsid {bare} >.readme/serve.log 2>&1 & echo $! >.readme/serve.pid")
            lines.append(f"for i in $(seq 600); do curl -sf {api}/healthz >/dev/null && break; sleep 0.1; done {io}; "
                         f"curl -sf {api}/healthz >/dev/null; echo $? >.readme/{k}.rc")
        else:
            lines.append(f"{{ {cmd}\n}} {io}; echo $? >.readme/{k}.rc")
    return "\n".join(lines) + "\n"


def check_output(cmd: str, out: str, err: str, clone: Path, readme: str) -> None:
    """The shape the README describes for ``cmd``'s output."""
    if cmd.startswith(("make run ", "make test ")) or cmd in ("make run", "make test"):
        pass  # the server answered /healthz (the script waited for it); make test is not re-run
    elif cmd.startswith(".venv/bin/modsynth --version"):
        assert re.fullmatch(r"modsynth \d+\.\d+\.\d+\n", out), out
    elif cmd.startswith(".venv/bin/modsynth design"):
        assert "[search" in err and "%]" in err
        summary = err.strip().splitlines()[-1]
        assert re.fullmatch(r"succeeded: dof \d+, units [HL]\d(-[HL]\d)* -> out/result\.json", summary), summary
        assert summary in readme, f"the README shows another outcome than {summary!r}"
        for name in ("result.json", "robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json",
                     "viewer.html"):  # the quick start says to open out/viewer.html
            assert (clone / "out" / name).is_file(), name
    elif cmd.startswith(".venv/bin/modsynth ik"):
        doc = json.loads(out)
        assert doc["solutions"] and all(s["ok"] for s in doc["solutions"]), doc
        assert err.count("[ik] target ") == len(doc["solutions"])
    elif cmd.startswith(".venv/bin/modsynth plan"):
        assert (clone / "out" / "plan" / "plan.json").is_file() and (clone / "out" / "plan" / "paths.json").is_file()
    elif cmd.startswith(".venv/bin/modsynth remap"):
        assert json.loads((clone / "out" / "remap" / "result.json").read_text())["status"] == "succeeded"
        assert (clone / "out" / "remap" / "viewer.html").is_file() and (clone / "out" / "remap" / "plots").is_dir()
    elif cmd.startswith("curl -s -OJ") or cmd.startswith("ls ") or re.search(r"-o \w+\.json$", cmd) \
            or cmd.startswith(("until ", "API=", "DESIGN=", "JOB=", "PLAN=", "PJOB=", "REV=", "RJOB=")):
        pass  # files and variables: checked by the commands that use them
    elif cmd.startswith("curl -sN") and cmd.endswith('/events"'):  # the job followed to its end
        kinds = re.findall(r"^event: (\w+)$", out, flags=re.M)
        data = [json.loads(d) for d in re.findall(r"^data: (.*)$", out, flags=re.M)]
        assert kinds[-1] == "end" and set(kinds[:-1]) == {"job"} and data[-1]["status"] == "succeeded", out[-2000:]
        assert data[-2]["progress"] == 1.0 and data[-2]["message"].startswith("succeeded: dof "), data[-2]
    elif cmd.startswith("curl"):
        doc = json.loads(out)
        assert not (isinstance(doc, dict) and {"code", "message", "fields"} <= set(doc)), (cmd, doc)
        if "/cancel" in cmd:
            assert doc["cancel_requested"] is True and doc["status"] in ("running", "cancelled"), doc
        elif re.search(r"/jobs/\$JOB\"$", cmd):
            assert doc["status"] == "succeeded" and (doc["stage"], doc["progress"]) == ("planning", 1.0), doc
            assert doc["message"].startswith("succeeded: dof ")
        elif "/designs?" in cmd:
            assert doc["items"] and doc["total"] >= 1
            if "status=succeeded" in cmd:
                assert all(i["status"] == "succeeded" for i in doc["items"])
        elif cmd.endswith('/spec"'):
            assert doc["name"] == "paper-case-3tsl-10-cubes" and len(doc["task_locations"]) == 3
        elif re.search(r"/designs/\$DESIGN\"$", cmd):
            assert doc["status"] == "succeeded" and doc["result"]["dof"] >= 1
        elif cmd.endswith('/healthz"'):
            assert doc == {"status": "ok"}
        elif cmd.endswith('/modules"'):
            assert {"H", "L"} <= set(doc["actuators"])
    else:
        raise AssertionError(f"the README runs a command this test does not know how to check: {cmd}")


def stop(pid_file: Path) -> None:
    if pid_file.is_file():
        pgid = int(pid_file.read_text())
        try:
            os.killpg(pgid, signal.SIGTERM)
            wait_for(lambda: subprocess.run(["kill", "-0", f"-{pgid}"], capture_output=True).returncode != 0,
                     60, "make run to stop")
        except ProcessLookupError:
            pass
        except AssertionError:  # cleanup only: what the README promises was checked before
            try:
                os.killpg(pgid, signal.SIGKILL)
                print("make run's process group outlived SIGTERM by 60 s; killed")
            except ProcessLookupError:
                pass  # it ended meanwhile


def test_the_readme_fits_a_screen_and_links_every_page() -> None:
    """Issue 25, item 1: what it does, the screenshot above a quick start of <= 15 lines, then the
    contents; <= 250 lines; every page of docs/ linked, and every relative link resolves."""
    text = README.read_text()
    assert len(text.splitlines()) <= 250, len(text.splitlines())
    shot, quick, contents = (text.index(s) for s in ("](docs/viewer-cobra-ptp3.png)", "## Quick start", "## Contents"))
    assert shot < quick < contents
    block = re.search(r"## Quick start\n\n```sh\n(.*?)^```", text, flags=re.S | re.M).group(1)
    assert len(block.splitlines()) <= 15 and "make run" in block and "modsynth design" in block, block
    assert "curl -s -X POST" in block and "until curl" in block and "viewer.html" in block
    for page in sorted((ROOT / "docs").glob("*.md")):
        assert f"](docs/{page.name}" in text, f"README does not link {page.name}"
    for doc in documents():
        for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", doc.read_text()):
            assert (doc.parent / target).exists(), f"{doc.name} links {target}, which does not exist"


@pytest.mark.timeout(600)
def test_every_readme_command_runs_as_printed(tmp_path: Path) -> None:
    readme = "\n".join(doc.read_text() for doc in documents())
    commands = [c for block in sh_blocks(readme) for c in block]
    assert "make run" in " ".join(commands) and any(c.startswith(".venv/bin/modsynth design") for c in commands)
    clone = tmp_path / "clone"
    copy_repo(clone)
    fake_venv(clone)
    port = free_port()
    api = f"http://127.0.0.1:{port}"
    env = {**os.environ, "PORT": str(port), "API": api, "MODSYNTH_DATA_DIR": str(clone / "data")}
    env.pop("MODSYNTH_DATABASE_URL", None)
    (clone / "readme.sh").write_text(script(commands, api))
    try:
        proc = subprocess.run(["bash", "readme.sh"], cwd=clone, env=env, capture_output=True, text=True,
                              timeout=540)
        assert proc.returncode == 0, proc.stderr
        for k, cmd in enumerate(commands):
            out = clone / ".readme"
            rc = (out / f"{k}.rc").read_text().strip() if (out / f"{k}.rc").is_file() else "not run"
            stdout, stderr = ((out / f"{k}.{s}").read_text() if (out / f"{k}.{s}").is_file() else ""
                              for s in ("out", "err"))
            assert rc == "0", f"README command {cmd!r} exited {rc}:\n{stdout[-2000:]}\n{stderr[-2000:]}"
            check_output(cmd, stdout, stderr, clone, readme)
        listed = set((clone / "downloads").iterdir()) if (clone / "downloads").is_dir() else set()
        names = {p.name for p in listed}
        stem = "paper-case-3tsl-10-cubes-"
        assert names == {stem + n for n in ("result.json", "robot.urdf", "robot.srdf", "bom.json", "bom.csv",
                                            "paths.json", "artifacts.zip", "moveit.zip", "trajectories.json",
                                            "trajectories.csv")}, names  # what the README says `ls downloads` shows
        with zipfile.ZipFile(clone / "downloads" / f"{stem}artifacts.zip") as z:
            # what `modsynth design --out out/` wrote for the same spec (less the plan/ and remap/ written into it later)
            written = {str(p.relative_to(clone / "out")) for p in (clone / "out").rglob("*") if p.is_file()}
            written = {n for n in written if not n.startswith(("plan/", "remap/"))}
            assert set(z.namelist()) == written and "viewer.html" in written and "spec.json" in written, \
                set(z.namelist()) ^ written
        assert httpx.get(f"{api}/docs").status_code == 200  # where the README says /docs is
    finally:
        stop(clone / ".readme" / "serve.pid")
    log = (clone / ".readme" / "serve.log").read_text()
    assert "Uvicorn running on" in log and re.search(r"job \w+ ended: succeeded after \d+\.\d s", log), log[-3000:]

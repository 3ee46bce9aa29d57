"""The Docker files without a Docker daemon (none runs here): what `.dockerignore` leaves in
the build context, what the image copies, and that docker/compose.yaml takes the PostgreSQL
credentials from the environment or docker/.env (issue 25, item 8).

`.dockerignore` is matched as Docker does (moby's patternmatcher: Go ``filepath.Match``
per pattern, ``**`` any number of directories, a pattern that matches a directory excludes
everything below it); compose.yaml is interpolated by the compose specification's rules
(``${VAR}``, ``${VAR:-default}``, ``${VAR-default}``, ``${VAR:?error}``, ``${VAR?error}``,
``$$`` for a literal ``$``)."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path
from typing import Mapping

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


def _regex(pattern: str) -> re.Pattern:
    out, i = "", 0
    while i < len(pattern):
        if pattern.startswith("**/", i):
            out, i = out + "(?:.*/)?", i + 3
        elif pattern.startswith("**", i):
            out, i = out + ".*", i + 2
        elif pattern[i] == "*":
            out, i = out + "[^/]*", i + 1
        elif pattern[i] == "?":
            out, i = out + "[^/]", i + 1
        else:
            out, i = out + re.escape(pattern[i]), i + 1
    return re.compile(out)


def ignored(path: str, patterns: list[str]) -> bool:
    """Whether Docker leaves ``path`` (relative to the context) out: the last matching
    pattern decides (``!`` re-includes), and a pattern matching a parent excludes it."""
    parts = path.split("/")
    prefixes = ["/".join(parts[:k]) for k in range(1, len(parts) + 1)]
    out = False
    for p in patterns:
        neg = p.startswith("!")
        rx = _regex(p[1:] if neg else p)
        if any(rx.fullmatch(pre) for pre in prefixes):
            out = not neg
    return out


def dockerignore() -> list[str]:
    lines = (ROOT / ".dockerignore").read_text().splitlines()
    return [ln.strip().strip("/") for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]


def interpolate(value, env: Mapping[str, str]):
    """A compose file's value with ``env`` substituted; ValueError for a ``:?`` / ``?`` variable unset."""
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value

    def sub(m: re.Match) -> str:
        if m.group(0) == "$$":
            return "$"
        name, op, arg = m.group("name"), m.group("op") or "", m.group("arg") or ""
        unset, empty = name not in env, not env.get(name)
        if op in (":?", "?") and (unset or (op == ":?" and empty)):
            raise ValueError(f"{name}: {arg}")
        if op in (":-", "-") and (unset or (op == ":-" and empty)):
            return arg
        return env.get(name, "")
    return re.sub(r"\$\$|\$\{(?P<name>\w+)(?:(?P<op>:?[-?])(?P<arg>[^}]*))?\}", sub, value)


def env_file(path: Path) -> dict[str, str]:
    pairs = (ln.split("=", 1) for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#"))
    return {k.strip(): v.strip() for k, v in pairs}


def test_the_context_leaves_out_venv_data_out_and_git_but_not_what_the_image_copies() -> None:
    patterns = dockerignore()
    for heavy in (".venv/lib/python3.11/site-packages/numpy/__init__.py", "data/modsynth.db", "out/result.json",
                  ".git/HEAD", "engine/__pycache__/spec.cpython-311.pyc", "downloads/x-artifacts.zip",
                  "tests/data/golden/platform.json", "docker/.env"):
        assert ignored(heavy, patterns), heavy
    copied = re.findall(r"^COPY\s+(.+?)\s+\S+$", (ROOT / "docker/Dockerfile").read_text(), flags=re.M)
    sources = [s for line in copied for s in line.split()]
    assert {"engine", "service", "worker", "examples", "pyproject.toml", "README.md"} <= set(sources), sources
    tracked = subprocess.run(["git", "ls-files", *sources], cwd=ROOT, capture_output=True, text=True).stdout.split()
    assert any(t.startswith("examples/") for t in tracked)
    for name in tracked:
        assert not ignored(name, patterns) or "__pycache__" in name, f"{name} is copied into the image but ignored"


def test_compose_takes_the_credentials_from_the_environment_or_env_file() -> None:
    text = (ROOT / "docker/compose.yaml").read_text()
    doc = yaml.safe_load(text)
    example = env_file(ROOT / "docker/.env.example")
    assert example["POSTGRES_PASSWORD"] not in text  # no password is written in compose.yaml
    assert "modsynth:modsynth@" not in text
    db = doc["services"]["db"]["environment"]
    assert db["POSTGRES_PASSWORD"].startswith("${POSTGRES_PASSWORD:?")
    env = {**example, "POSTGRES_PASSWORD": "s3cret-from-env"}
    db_env = interpolate(db, env)
    url = interpolate(doc["x-modsynth"]["environment"]["MODSYNTH_DATABASE_URL"], env)
    assert url == (f"postgresql+psycopg://{db_env['POSTGRES_USER']}:s3cret-from-env@db:5432/"
                   f"{db_env['POSTGRES_DB']}")
    for name in ("api", "worker"):  # the anchor's environment is the services'
        assert doc["services"][name]["environment"]["MODSYNTH_DATABASE_URL"] == \
            doc["x-modsynth"]["environment"]["MODSYNTH_DATABASE_URL"]
    with pytest.raises(ValueError, match="POSTGRES_PASSWORD: set POSTGRES_PASSWORD in docker/.env"):
        interpolate(doc, {})  # `up` without a password stops, saying where to set it
    check = interpolate(doc["services"]["db"]["healthcheck"]["test"], env)
    assert check[1] == 'pg_isready -U "$POSTGRES_USER" -d "$POSTGRES_DB"'  # the container's own variables
    ignored_by_git = subprocess.run(["git", "check-ignore", "-q", "docker/.env"], cwd=ROOT)
    assert ignored_by_git.returncode == 0, "docker/.env (the real credentials) must not be committed"

"""The layering of docs/architecture.md: the engine is pure, and no module imports itself
back through others.

- Importing every engine module loads neither FastAPI, SQLAlchemy, Starlette nor uvicorn,
  nor anything of ``service`` or ``worker`` (a real import in a fresh interpreter).
- No engine file names ``service``, ``worker``, ``fastapi``, ``sqlalchemy``, ``starlette`` or
  ``uvicorn`` in any import, at module level or inside a function (read with ``ast``, so
  an import that a test run would not reach counts too).
- The service takes only the task and catalog models from the engine (it validates requests
  with them; the stages reach the API injected by ``modsynth serve``), and never ``worker``.
- The module graph of ``engine``, ``service`` and ``worker`` is acyclic.  Every import
  counts: module level, function-local and ``TYPE_CHECKING`` ones, since a local import
  is how a cycle hides.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("engine", "service", "worker")
FORBIDDEN = ("service", "worker", "fastapi", "sqlalchemy", "starlette", "uvicorn")
#: the worker's adapters that hand engine parts to the service (modsynth serve): as pure as the engine
PURE_WORKER = ("worker.exports", "worker.pages", "worker.task_imports", "worker.outcome")
#: what the service may import of the engine: the task and catalog models
ENGINE_MODELS = ("engine.spec", "engine.limits", "engine.modules.catalog")


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of :data:`PACKAGES`."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _local(name: str) -> str:
    """The repository's name of an installed module name: ``modsynth.engine.spec`` is
    ``engine.spec`` (the packages install under ``modsynth``, pyproject.toml's package-dir)."""
    return name[len("modsynth."):] if name.startswith("modsynth.") else name


def imported_names(path: Path) -> set[str]:
    """Every absolute module name an ``import`` or ``from ... import`` of ``path`` names,
    anywhere in the file (``from a.b import c`` names ``a.b`` and ``a.b.c``), without the
    ``modsynth.`` prefix (:func:`_local`)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(_local(a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(_local(node.module))
            names.update(f"{_local(node.module)}.{a.name}" for a in node.names)
    return names


def graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (a package's ``__init__`` is its own node)."""
    mods = modules()
    return {m: {n for n in imported_names(p) if n in mods and n != m} for m, p in mods.items()}


def find_cycle(g: dict[str, set[str]]) -> list[str]:
    """One cycle of ``g`` as [a, b, ..., a], or [] when it is acyclic (iterative DFS)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for root in sorted(g):
        if state.get(root):
            continue
        stack, path = [(root, iter(sorted(g[root])))], [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(g[nxt]))))
                path.append(nxt)
    return []


def test_find_cycle_finds_one_and_only_one() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_the_module_graph_is_acyclic() -> None:
    g = graph()
    assert len([m for m in g if m.startswith("engine.")]) > 30  # the walk found the engine
    assert find_cycle(g) == []


def test_engine_files_import_no_service_worker_web_or_database_module() -> None:
    bad = {m: sorted(n for n in imported_names(p) if n.split(".")[0] in FORBIDDEN)
           for m, p in modules().items() if m.split(".")[0] == "engine" or m in PURE_WORKER}
    assert {m: v for m, v in bad.items() if v and not (m in PURE_WORKER and all(
        n.split(".")[0] in ("worker", "engine") for n in v))} == {}


def test_importing_the_engine_loads_no_web_or_database_layer() -> None:
    names = sorted(m for m in modules() if m.split(".")[0] == "engine" or m in PURE_WORKER)
    code = ("import sys\n" + "".join(f"import modsynth.{m}\n" for m in names)
            + f"bad = sorted(k for k in sys.modules if k.split('.')[0] in {FORBIDDEN[2:]!r}"
            + " or k.split('.')[0] == 'service' or k.startswith('modsynth.service'))\nprint(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"the engine pulled in: {out.stdout.strip()}"


def test_the_service_imports_only_the_engine_models_and_no_worker() -> None:
    mods = modules()
    bad = {m: sorted(n for n in imported_names(p) if n in mods and n.split(".")[0] in ("engine", "worker")
                     and n not in ENGINE_MODELS and not n.startswith(tuple(f"{e}." for e in ENGINE_MODELS)))
           for m, p in mods.items() if m.split(".")[0] == "service"}
    assert {m: v for m, v in bad.items() if v} == {}
    assert any(n in ENGINE_MODELS for p in (ROOT / "service").glob("*.py") for n in imported_names(p))


def test_every_module_stays_under_400_lines() -> None:
    """Modules stay small (the house rule of the engine's restructure)."""
    long = {str(p.relative_to(ROOT)): n for pkg in ("engine", "service", "worker") for p in (ROOT / pkg).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long

"""Mesh obstacles given as files (STL, OBJ, PLY), read with trimesh.

A spec may name a mesh by file instead of inlining it:
``{"type": "mesh", "file": "machine.stl", "scale": 0.001, "position": ..., "rpy": ...}``
(``scale`` a number or three, default 1).  :func:`inline_mesh_files` replaces every
such obstacle by the inline ``vertices`` / ``faces`` the task spec holds, before
validation, so the design stages only ever see inline meshes and the same limits
(``MAX_MESH_VERTICES``, ``MAX_MESH_FACES``) apply.  Where the bytes come from is the
caller's: files relative to the spec for the CLI, uploaded parts for the API.
"""
from __future__ import annotations

import io
from pathlib import Path, PurePosixPath
from typing import Callable

import numpy as np

from modsynth.engine.spec import MAX_MESH_FACES, MAX_MESH_VERTICES

MESH_TYPES = ("stl", "obj", "ply")


class MeshFileError(ValueError):
    """A mesh file that cannot be used; the message starts with the field path."""


def mesh_arrays(data: bytes, name: str, scale=1.0, field: str = "file") -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) [m] times ``scale``, faces (F, 3) int) of a mesh file's bytes.

    name : the file name (its suffix picks the format).  Duplicate vertices are merged
    (trimesh's default processing), as a triangle soup (STL) repeats them per face.
    """
    import trimesh

    kind = PurePosixPath(name).suffix.lower().lstrip(".")
    if kind not in MESH_TYPES:
        raise MeshFileError(f"{field}: {name!r} is not a mesh file type modsynth reads ({', '.join(MESH_TYPES)})")
    s = np.broadcast_to(np.asarray(scale, dtype=float), (3,)) if np.ndim(scale) == 0 else np.asarray(scale, float)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise MeshFileError(f"{field}: scale must be a positive number or three, got {scale!r}")
    try:
        mesh = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh")
    except Exception as e:  # trimesh raises many types on bad bytes
        raise MeshFileError(f"{field}: {name!r} cannot be read as {kind.upper()}: {e}") from None
    V, F = np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
    if len(F) == 0:
        raise MeshFileError(f"{field}: {name!r} has no triangles")
    if len(V) > MAX_MESH_VERTICES or len(F) > MAX_MESH_FACES:
        raise MeshFileError(f"{field}: {name!r} has {len(V)} vertices and {len(F)} faces; at most "
                            f"{MAX_MESH_VERTICES} and {MAX_MESH_FACES} per mesh")
    if not np.all(np.isfinite(V)):
        raise MeshFileError(f"{field}: {name!r} has non-finite vertices")
    return V * s, F


def inline_mesh_files(raw: dict, read: Callable[[str, str], bytes]) -> dict:
    """A copy of the raw spec ``raw`` with every ``{"type": "mesh", "file": ...}`` obstacle
    inlined.  read(name, field) -> the file's bytes (MeshFileError naming ``field`` when
    it cannot).  Other obstacles and fields are left to the spec's validation."""
    obstacles = raw.get("obstacles") if isinstance(raw, dict) else None
    if not isinstance(obstacles, list) or not any(isinstance(o, dict) and "file" in o for o in obstacles):
        return raw
    out = []
    for k, ob in enumerate(obstacles):
        if not (isinstance(ob, dict) and "file" in ob):
            out.append(ob)
            continue
        field = f"obstacles.{k}.file"
        if ob.get("type") != "mesh":
            raise MeshFileError(f"{field}: only mesh obstacles take a file, this one is {ob.get('type')!r}")
        if "vertices" in ob or "faces" in ob:
            raise MeshFileError(f"{field}: give either a file or vertices and faces, not both")
        name = ob["file"]
        if not isinstance(name, str) or not name:
            raise MeshFileError(f"{field}: must be a file name, got {name!r}")
        if PurePosixPath(name).suffix.lower().lstrip(".") not in MESH_TYPES:  # before reading it
            raise MeshFileError(f"{field}: {name!r} is not a mesh file type modsynth reads ({', '.join(MESH_TYPES)})")
        V, F = mesh_arrays(read(name, field), name, ob.get("scale", 1.0), field)
        rest = {key: v for key, v in ob.items() if key not in ("file", "scale")}
        out.append({**rest, "vertices": V.tolist(), "faces": F.tolist()})
    return {**raw, "obstacles": out}


def file_reader(*roots: Path) -> Callable[[str, str], bytes]:
    """read(name, field) for :func:`inline_mesh_files`: ``name`` relative to the first of
    ``roots`` that holds it (an absolute name as it is)."""
    def read(name: str, field: str) -> bytes:
        tried = [Path(name)] if Path(name).is_absolute() else [r / name for r in roots]
        for p in tried:
            if p.is_file():
                try:
                    return p.read_bytes()
                except OSError as e:
                    raise MeshFileError(f"{field}: {p} cannot be read: {e}") from None
        raise MeshFileError(f"{field}: {name!r} not found (looked for {', '.join(map(str, tried))})")
    return read


def upload_reader(files: dict[str, bytes]) -> Callable[[str, str], bytes]:
    """read(name, field) over uploaded files keyed by their file names: ``name`` matches
    an upload of that name, or of its last path component."""
    def read(name: str, field: str) -> bytes:
        for key in (name, PurePosixPath(name).name):
            if key in files:
                return files[key]
        have = ", ".join(sorted(files)) or "none"
        raise MeshFileError(f"{field}: {name!r} was not uploaded (uploaded files: {have})")
    return read


"""The engine's task converters, as the API's import routes call them.

``modsynth serve`` hands a :class:`TaskImports` to ``service.app.create_app`` (as it
hands the pages renderer and the exporter), so the service package never imports the
engine's stages: ``POST /designs/cobra`` and ``POST /designs/files`` call these.
"""
from __future__ import annotations

from typing import Any, Optional

from modsynth.engine.importers.cobra import CobraError, convert_task, with_options
from modsynth.engine.importers.mesh_files import MeshFileError, inline_mesh_files, upload_reader


class TaskImports:
    """CoBRA tasks and specs with uploaded mesh files, converted to spec JSON dicts."""

    #: the conversion errors: a 422 naming the element (their text says which)
    errors = (CobraError, MeshFileError)

    def cobra(self, task: Any, files: dict[str, bytes], options: Optional[Any]) -> dict:
        """A CoBRA task (parsed JSON) with its mesh files by name, and optional spec fields."""
        return with_options(convert_task(task, upload_reader(files)), options)

    def with_files(self, spec: Any, files: dict[str, bytes]) -> dict:
        """A spec (parsed JSON) whose mesh obstacles name uploaded files, the meshes inlined."""
        return inline_mesh_files(spec, upload_reader(files))

"""Command-line input shared by the ``modsynth`` subcommands: one error type for exit
code 2 and one JSON file reader whose errors name the file and what it should hold."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any


class InputError(Exception):
    """Bad input: reported on stderr with exit code 2."""


def read_json(path: str, what: str) -> Any:
    """The JSON document in ``path``; InputError saying why when it cannot be had.

    what : what the file should hold ("spec", "targets"), for the messages.
    """
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{what} file not found: {path}")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{what} file {path}: cannot be read: {e}")
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON: {e}")

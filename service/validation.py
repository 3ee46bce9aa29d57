"""Validation of a large ``POST /designs`` body in a separate process.

Parsing and validating an 8 MB mesh holds the interpreter lock for seconds, so a thread
of the API process would still stall every other request; a process of its own does
not.  The child answers with the spec's canonical JSON text, its hash and its summary
(what the store writes), or the validation errors as plain dicts; the API process never
parses the body itself.  Bodies under ``INLINE_BYTES`` are validated in a thread (a
round trip to the child costs more than they do).
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Optional, Union

from pydantic import ValidationError

from engine.spec import TaskSpec
from service.records import StoredSpec, spec_hash, spec_summary

INLINE_BYTES = 256 * 1024

Checked = Union[StoredSpec, list[dict[str, Any]]]


def check_spec(raw: bytes) -> Checked:
    """The body validated and stored-ready, or its pydantic errors (loc, msg, type)."""
    try:
        spec = TaskSpec.model_validate_json(raw or b"null")
    except ValidationError as e:
        return [{"loc": list(err["loc"]), "msg": err["msg"], "type": err["type"]} for err in e.errors()]
    return stored_spec(spec.model_dump(mode="json"))


def stored_spec(body: dict) -> StoredSpec:
    """What the store writes of a validated spec (its JSON dict)."""
    return StoredSpec(text=json.dumps(body), hash=spec_hash(body), summary=spec_summary(body), name=body.get("name"))


def _lower_priority() -> None:
    """In the child: yield the CPU to the API's event loop (as the workers do)."""
    os.nice(10)


class Validator:
    """One validation process, started on first use and replaced if it dies."""

    def __init__(self, processes: int = 1):
        self.processes = processes
        self._pool: Optional[ProcessPoolExecutor] = None
        self._lock = threading.Lock()

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.processes, mp_context=mp.get_context("spawn"),
                                                 initializer=_lower_priority)
            return self._pool

    def check(self, raw: bytes) -> Checked:
        """Blocking (call it from a thread): validate ``raw`` where it cannot stall the API."""
        if len(raw) < INLINE_BYTES:
            return check_spec(raw)
        try:
            return self._executor().submit(check_spec, raw).result()
        except BrokenProcessPool:  # the child died (killed, or out of memory): one more try in a new one
            with self._lock:
                self._pool = None
            return self._executor().submit(check_spec, raw).result()

    def close(self) -> None:
        with self._lock:
            if self._pool is not None:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None

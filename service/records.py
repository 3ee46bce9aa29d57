"""The plain objects the store hands out (never rows or sessions): a design, a stored spec,
a plan, a listed design, a heartbeat's answer; and the spec's hash and summary."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Optional

from modsynth.service.jobs import Job, JobStatus


@dataclass(frozen=True)
class Design:
    """A design with its job's status; ``result`` is the ``result.json`` document once done."""

    id: str
    name: Optional[str]
    spec: dict
    spec_hash: str
    created_at: float
    result: Optional[dict]
    job: Job
    artifacts: tuple[str, ...]
    revision_of: Optional[str] = None
    summary: Optional[dict] = None  # see :func:`spec_summary`; ``spec`` is {} when not loaded
    owner: Optional[str] = None  # the name of the API key that made it


class QuotaReached(Exception):
    """The owner already keeps ``quota`` designs and plans (``MODSYNTH_QUOTA_DESIGNS``)."""

    def __init__(self, quota: int):
        super().__init__(f"the quota of {quota} designs of this key is reached (plans count too); "
                         "DELETE some (or wait for the retention to purge them)")
        self.quota = quota


@dataclass(frozen=True)
class StoredSpec:
    """A validated spec ready to store: its canonical JSON ``text`` (so the API process
    need not build the document), :func:`spec_hash`, :func:`spec_summary` and name."""

    text: str
    hash: str
    summary: dict
    name: Optional[str]


def spec_summary(spec: dict) -> dict:
    """The spec's fields a design view shows (stored beside the spec, which may be MBs)."""
    return {"name": spec.get("name"), "n_task_locations": len(spec.get("task_locations", [])),
            "n_obstacles": len(spec.get("obstacles", [])), "dof_candidates": spec.get("dof_candidates", []),
            "payload_kg": spec.get("payload_kg", 0.0), "seed": spec.get("seed", 0)}


@dataclass(frozen=True)
class Plan:
    """A re-plan of design ``design_id``'s arm: the request, its job and, once done, the result."""

    id: str
    design_id: str
    request: dict
    created_at: float
    result: Optional[dict]
    has_paths: bool
    job: Job


@dataclass(frozen=True)
class DesignSummary:
    """A design as listed: no spec, no result."""

    id: str
    name: Optional[str]
    created_at: float
    job_id: str
    status: JobStatus


@dataclass(frozen=True)
class Beat:
    """A heartbeat's answer: does the worker still hold the lease, was cancel asked?"""

    held: bool
    cancel_requested: bool


def spec_hash(spec: dict) -> str:
    """SHA-256 of the canonical JSON of a spec (idempotency replays must match it)."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

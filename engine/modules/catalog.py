"""The module catalog: actuators, casings, twist unit, link modules, tool flange.

The default catalog ships as ``engine/data/catalog.json`` (the contract: the service serves it at GET /modules, the worker stages use it).  It holds the paper's
Table 1 exactly (KA-75+ for the Heavy variant ``H``, KA-58 for the Light variant ``L``)
and the twist-unit resolutions of the paper's section 3 (pivot slot in 10 deg steps
within +-90 deg; two orthogonal ports Ip1 and Ip2 with 12 holes at 30 deg).  The
paper gives no masses or dimensions for the casings, the twist unit, the link modules
or the tool flange: each of those is an assumption, written in the file as
``{"value": ..., "assumed": true, "note": ...}``.  A plain number is accepted where
such an object is expected (it is then not marked assumed).

Link modules are offered in the lengths listed under ``links.<kind>.lengths_m``
(default 0.025 m to 0.5 m in 0.025 m steps, an assumption); a longer length is built
from up to ``links.max_in_series`` modules bolted in series (default 3, an assumption),
so the realizable lengths are the sums of 1..3 offered lengths (with the default
offering: every multiple of 0.025 m up to 1.5 m), made of the fewest modules.  A length is the module's
*effective* axis-to-axis contribution to the DH parameter it realizes (d for the
parallel-port link, a for the perpendicular-port link).  A link module's mass is
``flange_pair_kg + kg_per_m * length`` for the variant of the joint it is bolted to.

A task spec may carry its own catalog (``spec.catalog``): it is deep-merged over the
default one (objects merge key by key, anything else replaces), then validated, so
``{"actuators": {"L": {"nominal_torque_nm": 1.0}}}`` is a complete custom catalog.  As in
JSON Merge Patch (RFC 7396) a ``null`` removes the key: ``{"actuators": {"L": null}}`` is
a catalog without Light modules (every sequence is then all-Heavy).  A catalog needs at
least one actuator, and each actuator variant its casings, twist-unit mass and link
masses.
"""
from __future__ import annotations

import copy
import json
from functools import lru_cache
from importlib import resources
from typing import Any, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from modsynth.engine.limits import MAX_DOF, format_validation_error

VARIANTS = ("H", "L")
#: catalog size limits (checked at the door): the search enumerates sums of up to
#: ``max_in_series`` offered lengths, so the count of lengths multiplies the work
MAX_CATALOG_LENGTHS = 32
MAX_LINK_LENGTH_M = 10.0
MAX_HOLES = 360  # port, mounting and output holes per part
MAX_CATALOG_VALUE = 1e6  # any other catalog number (kg, m, m/s^2, ...)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Value(_Model):
    """A catalog number, flagged when it is an assumption rather than a paper value."""

    value: float = Field(ge=0, le=MAX_CATALOG_VALUE)
    assumed: bool = False
    note: Optional[str] = None

    @model_validator(mode="before")
    @classmethod
    def _from_number(cls, v: Any) -> Any:
        return {"value": v} if isinstance(v, (int, float)) and not isinstance(v, bool) else v


class Lengths(_Model):
    """Offered link lengths [m], sorted, all > 0."""

    value: list[float] = Field(min_length=1, max_length=MAX_CATALOG_LENGTHS)
    assumed: bool = False
    note: Optional[str] = None

    @model_validator(mode="before")
    @classmethod
    def _from_list(cls, v: Any) -> Any:
        return {"value": v} if isinstance(v, list) else v

    @field_validator("value")
    @classmethod
    def _check(cls, v: list[float]) -> list[float]:
        if any(x < 1e-4 or x > MAX_LINK_LENGTH_M for x in v) or any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError(f"lengths must be in [0.0001, {MAX_LINK_LENGTH_M:g}] m, sorted and unique, got {v}")
        return v


class Actuator(_Model):
    model: str
    source: Optional[str] = None
    mass_kg: float = Field(gt=0, le=MAX_CATALOG_VALUE)
    no_load_speed_rpm: float = Field(gt=0, le=MAX_CATALOG_VALUE)
    nominal_torque_nm: float = Field(gt=0, le=MAX_CATALOG_VALUE)
    max_torque_nm: float = Field(gt=0, le=MAX_CATALOG_VALUE)
    epsilon: int = Field(ge=0, le=MAX_DOF, description="modules of its kind a module can carry: epsilon + 1 in series")
    diameter_m: Value
    length_m: Value


class Casings(_Model):
    input_mass_kg: Value
    output_mass_kg: Value
    mounting_holes: int = Field(default=8, ge=1, le=MAX_HOLES)
    output_holes: int = Field(default=12, ge=1, le=MAX_HOLES)


class TwistUnit(_Model):
    source: Optional[str] = None
    slot_step_deg: float = Field(gt=0, le=90)
    slot_limit_deg: float = Field(ge=45, le=180, description="the Ip1/Ip2 rule pivots at most 45 deg")
    ports: list[Literal["Ip1", "Ip2"]] = Field(default_factory=lambda: ["Ip1", "Ip2"])
    port_holes: int = Field(ge=1, le=MAX_HOLES)
    port_step_deg: float = Field(gt=0, le=360)
    mass_kg: dict[Literal["H", "L"], Value]

    @model_validator(mode="after")
    def _check(self) -> "TwistUnit":
        if abs(90.0 / self.slot_step_deg - round(90.0 / self.slot_step_deg)) > 1e-9:
            raise ValueError(f"slot_step_deg must divide 90, got {self.slot_step_deg}")
        if abs(self.port_holes * self.port_step_deg - 360.0) > 1e-9:
            raise ValueError(f"port_holes * port_step_deg must be 360, got "
                             f"{self.port_holes} * {self.port_step_deg}")
        return self

    def grid(self, port: bool) -> np.ndarray:
        """Every twist [rad] the unit sets: through the port (a != 0), its holes' angles;
        through the slot (a = 0), the slot steps from the Ip1 or Ip2 zero +- the slot limit."""
        if port:
            return np.radians(self.port_step_deg) * np.arange(-self.port_holes // 2 + 1, self.port_holes // 2 + 1)
        m = int(np.floor(90.0 / self.slot_step_deg + self.slot_limit_deg / self.slot_step_deg + 1e-9))
        return np.radians(self.slot_step_deg) * np.arange(-m, m + 1)


class LinkKind(_Model):
    description: Optional[str] = None
    lengths_m: Lengths
    flange_pair_kg: dict[Literal["H", "L"], Value]
    kg_per_m: dict[Literal["H", "L"], Value]

    def mass(self, variant: str, length: float) -> float:
        """Mass [kg] of the module of ``length`` [m] bolted to a ``variant`` joint."""
        return self.flange_pair_kg[variant].value + self.kg_per_m[variant].value * abs(length)


class Links(_Model):
    max_in_series: Value = Field(description="link modules bolted in series for one length, 1..4")

    @field_validator("max_in_series")
    @classmethod
    def _check_series(cls, v: Value) -> Value:
        if v.value != int(v.value) or not 1 <= v.value <= 4:
            raise ValueError(f"must be an integer in 1..4, got {v.value}")
        return v

    parallel: LinkKind
    perpendicular: LinkKind

    def realizable(self, kind: str) -> np.ndarray:
        """Sorted lengths [m] (> 0) that up to ``max_in_series`` modules of ``kind`` make."""
        return np.array(sorted(_combinations(tuple(getattr(self, kind).lengths_m.value),
                                             int(self.max_in_series.value))))

    def step(self, kind: str) -> float:
        """The finest step [m] of the ``kind`` lengths offered, 0 included."""
        return float(np.min(np.diff(np.concatenate([[0.0], self.realizable(kind)]))))

    def decompose(self, kind: str, length: float) -> list[float]:
        """The modules [m] that make ``|length|``: fewest, longest first; ValueError if none."""
        if abs(length) < 1e-12:
            return []
        table = _combinations(tuple(getattr(self, kind).lengths_m.value), int(self.max_in_series.value))
        key = min(table, key=lambda L: abs(L - abs(length)))
        if abs(key - abs(length)) > 1e-9:
            raise ValueError(f"length {length} m is not realizable by {kind} link modules")
        return list(table[key])


@lru_cache(maxsize=64)
def _combinations(offered: tuple[float, ...], k: int) -> dict[float, tuple[float, ...]]:
    """Every sum of 1..k offered lengths -> its modules (fewest, then longest first)."""
    best: dict[int, tuple[float, ...]] = {}
    level: dict[int, tuple[float, ...]] = {0: ()}
    for _ in range(k):
        nxt: dict[int, tuple[float, ...]] = {}
        for s, mods in level.items():
            for L in sorted(offered, reverse=True):
                if mods and L > mods[-1]:
                    continue  # modules in non-increasing order: each multiset once
                t = s + round(L * 1e9)
                cand = mods + (L,)
                if t not in best and (t not in nxt or cand > nxt[t]):
                    nxt[t] = cand
        best.update(nxt)
        level = nxt
    return {t / 1e9: mods for t, mods in best.items()}


class ToolFlange(_Model):
    mass_kg: Value
    diameter_m: Value
    thickness_m: Value


class Catalog(_Model):
    """The validated module catalog (see the module docstring)."""

    name: Optional[str] = None
    gravity_m_s2: Value
    actuators: dict[Literal["H", "L"], Actuator]
    casings: dict[Literal["H", "L"], Casings]
    twist_unit: TwistUnit
    links: Links
    tool_flange: ToolFlange

    @model_validator(mode="after")
    def _variants_complete(self) -> "Catalog":
        if not self.actuators:
            raise ValueError("actuators: the catalog needs at least one actuator variant (H or L)")
        have = set(self.actuators)
        for what, got in (("casings", self.casings), ("twist_unit.mass_kg", self.twist_unit.mass_kg),
                          *((f"links.{k}.{f}", getattr(getattr(self.links, k), f))
                            for k in ("parallel", "perpendicular") for f in ("flange_pair_kg", "kg_per_m"))):
            missing = have - set(got)
            if missing:
                raise ValueError(f"{what.split('.')[0]}: {what} lacks the actuator variant(s) {sorted(missing)}")
        return self

    def modules_in_series(self, variant: str) -> int:
        """How many modules of ``variant`` may be in series (epsilon + 1; 0 when not offered)."""
        return self.actuators[variant].epsilon + 1 if variant in self.actuators else 0

    def joint_module_mass(self, variant: str) -> float:
        """Actuator + input casing + twist unit [kg]: the part fixed to the parent body."""
        return (self.actuators[variant].mass_kg + self.casings[variant].input_mass_kg.value
                + self.twist_unit.mass_kg[variant].value)

    def assumptions(self) -> list[str]:
        """Dotted paths of every value marked assumed."""
        out: list[str] = []
        _collect_assumed(self.model_dump(), "", out)
        return out


def _collect_assumed(node: Any, path: str, out: list[str]) -> None:
    if isinstance(node, dict):
        if node.get("assumed") is True:
            out.append(path)
        for k, v in node.items():
            _collect_assumed(v, f"{path}.{k}" if path else str(k), out)


def default_catalog_dict() -> dict:
    """The shipped catalog as a plain dict (a fresh copy)."""
    text = resources.files("modsynth.engine").joinpath("data/catalog.json").read_text()
    return json.loads(text)


def deep_merge(base: dict, override: dict) -> dict:
    """``base`` with ``override`` merged in: dicts merge recursively, ``None`` removes the
    key (JSON Merge Patch, RFC 7396), other values replace."""
    out = copy.deepcopy(base)
    for k, v in override.items():
        if v is None:
            out.pop(k, None)
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_catalog(custom: Optional[dict] = None) -> Catalog:
    """The default catalog, or ``custom`` deep-merged over it; ValueError names the field.

    The default one is read and validated once per process (treat it as read-only).
    """
    if not custom:
        return _default_catalog()
    return _validated(deep_merge(default_catalog_dict(), custom))


@lru_cache(maxsize=1)
def _default_catalog() -> Catalog:
    return _validated(default_catalog_dict())


def _validated(raw: dict) -> Catalog:
    try:
        return Catalog.model_validate(raw)
    except ValidationError as e:
        lines = format_validation_error(e).splitlines()
        raise ValueError("; ".join(f"catalog.{line}" for line in lines)) from None

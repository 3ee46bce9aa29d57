"""DH table -> modular units H^k / L^k, twist settings and link lengths (paper sec. 4).

Conventions (standard DH, row i = (a_i, alpha_i, d_i), 0-based here, joint i turns
about z_{i-1}):

* **Link modules.** d_i is realized by a *parallel-port* link module stacked on joint
  i's output (along its axis), a_i by a *perpendicular-port* link module on joint i's
  output (along the common normal x_i).  Lengths snap to the nearest of
  ``{0} U realizable lengths`` (sums of up to ``links.max_in_series`` offered modules,
  see :mod:`engine.modules.catalog`; sign kept; a value within ``bounds`` is preferred).
* **Twist alpha_i** (about x_i, between the axes of joints i and i+1) is realized where
  joint i+1 (or the tool, for the last row) is bolted on, following the paper's rules:
  a_i = 0 -> pivot of the casings in the twist unit's slot (``slot_step_deg`` steps);
  a_i != 0 -> the 12 holes of the connection port (``port_step_deg`` steps); a twist
  that snaps to 0 needs no setting (method ``"none"``).
* **Input port of joint i+1 (the rule for Ip1 vs Ip2, our choice; the paper gives
  none).** Ip1 is the port coaxial with the actuator axis, Ip2 the port orthogonal to
  it.  When a_i != 0 the parent's common-normal link arrives perpendicular to the axis
  of joint i+1 (x_i is normal to z_i), so the joint is bolted through Ip2, and the
  port's holes set alpha_i.  When a_i = 0 the parent arrives along z_{i-1} and the
  casings pivot by alpha_i from the port's zero: Ip1 (zero at 0 deg) when
  |alpha_i| <= 45 deg, otherwise Ip2 (zero at +-90 deg), so the pivot never exceeds
  45 deg.  The base joint is always bolted through Ip1 (the paper: base is H1 or H3).
* **Unit type.** k = (1 if Ip1 else 2) + (2 if a_i != 0 else 0): a != 0 gives k in
  {3, 4} (a link at Op), else k in {1, 2}; a row with both a != 0 and d != 0 follows
  the a rule (its d is a parallel link stacked under the perpendicular one).

The paper's Table 2 (a = [0, .3, .3], alpha = [1.0367, 1.0624, 0], d = [.25, 0, 0])
maps to k = [1, 4, 4], i.e. H1-L4-L4 with variants HLL.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Optional, Sequence

import numpy as np

from modsynth.engine.modules.catalog import Catalog

PIVOT_SWITCH = np.pi / 4  # [rad]: |alpha| above this pivots from Ip2's zero


@dataclass(frozen=True)
class TwistSetting:
    """How the twist alpha of one DH row is set on the hardware.

    row : 0-based DH row; requested / angle : continuous and realized alpha [rad];
    method : "slot" | "port" | "none"; port : the input port of the next joint;
    zero_deg : the port's pivot zero (slot); slot_index : pivot in slot steps from that
    zero; hole_index : 0..holes-1 on the port (port method); at : where it is set
    ("joint k", 1-based, the joint bolted on after the row, or "tool").
    """

    row: int
    requested: float
    angle: float
    method: str
    port: str
    zero_deg: float
    slot_index: Optional[int]
    hole_index: Optional[int]
    at: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["angle_deg"] = round(float(np.degrees(self.angle)), 9)
        return d


@dataclass(frozen=True)
class Mapping:
    """An as-built DH table and its units.

    dh : (n, 3) snapped (a [m], alpha [rad], d [m]); k : unit type per joint (1..4);
    ports : input port per joint; twists : one :class:`TwistSetting` per row.
    """

    dh: np.ndarray
    k: list[int]
    ports: list[str]
    twists: list[TwistSetting]

    @property
    def n(self) -> int:
        return len(self.k)

    def labels(self, variants: str) -> list[str]:
        """Unit names, e.g. ``["H1", "L4", "L4"]`` for variants ``"HLL"``."""
        if len(variants) != self.n:
            raise ValueError(f"variants {variants!r} has {len(variants)} letters for {self.n} joints")
        return [f"{v}{k}" for v, k in zip(variants, self.k)]


def _nearest(x: float, grid: np.ndarray, lo: float, hi: float) -> float:
    """The grid value nearest x, preferring values in [lo, hi] when there are any."""
    inside = grid[(grid >= lo - 1e-12) & (grid <= hi + 1e-12)]
    pool = inside if inside.size else grid
    return float(pool[np.argmin(np.abs(pool - x))])


def snap_length(x: float, lengths: Sequence[float], bounds: tuple[float, float] = (-np.inf, np.inf)) -> float:
    """Nearest realizable length [m]: 0, or +- one of ``lengths`` (> 0, sorted)."""
    off = np.asarray(lengths, dtype=float)
    grid = np.concatenate([-off[::-1], [0.0], off])
    return _nearest(float(x), grid, *bounds)


def snap_twist(alpha: float, a_nonzero: bool, catalog: Catalog, row: int = 0,
               bounds: tuple[float, float] = (-np.pi, np.pi)) -> TwistSetting:
    """Snap ``alpha`` [rad] to the slot (a = 0) or port (a != 0) grid; see module doc."""
    ang = _nearest(float(alpha), catalog.twist_unit.grid(port=a_nonzero), *bounds)
    return _setting(row, float(alpha), ang, a_nonzero, catalog)


def _setting(row: int, requested: float, ang: float, a_nonzero: bool, catalog: Catalog) -> TwistSetting:
    tu = catalog.twist_unit
    deg = float(np.degrees(ang))
    if a_nonzero:
        hole = int(round(deg / tu.port_step_deg)) % tu.port_holes
        return TwistSetting(row, requested, ang, "port" if hole else "none", "Ip2", 0.0, None, hole)
    zero = 0.0 if abs(ang) <= PIVOT_SWITCH + 1e-12 else float(np.copysign(90.0, deg))
    slot = int(round((deg - zero) / tu.slot_step_deg))
    port = "Ip1" if zero == 0.0 else "Ip2"
    return TwistSetting(row, requested, ang, "slot" if abs(ang) > 1e-12 else "none", port, zero, slot, None)


def map_dh(dh: np.ndarray, catalog: Catalog, bounds=None) -> Mapping:
    """Snap a DH table to the catalog and derive units and twist settings.

    dh : (n, 3) continuous (a [m], alpha [rad], d [m]); bounds : ``spec.bounds`` or None.
    """
    dh = np.asarray(dh, dtype=float)
    if dh.ndim != 2 or dh.shape[1] != 3 or dh.shape[0] < 1:
        raise ValueError(f"dh must have shape (n, 3), got {dh.shape}")
    b = {k: tuple(getattr(bounds, k)) if bounds is not None else (-np.inf, np.inf) for k in ("a", "alpha", "d")}
    out = dh.copy()
    twists = []
    for i, (a, alpha, d) in enumerate(dh):
        out[i, 0] = snap_length(a, catalog.links.realizable("perpendicular"), b["a"])
        out[i, 2] = snap_length(d, catalog.links.realizable("parallel"), b["d"])
        tw = snap_twist(alpha, out[i, 0] != 0.0, catalog, i, b["alpha"])
        out[i, 1] = tw.angle
        twists.append(replace(tw, at=f"joint {i + 2}" if i + 1 < len(dh) else "tool"))
    ports = ["Ip1"] + [tw.port for tw in twists[:-1]]
    k = [(1 if p == "Ip1" else 2) + (2 if out[i, 0] != 0.0 else 0) for i, p in enumerate(ports)]
    return Mapping(out, k, ports, twists)

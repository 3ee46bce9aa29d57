"""Re-checks of an exported SRDF with pinocchio (its SRDF parser, its URDF collision
geometry and coal), written apart from engine/export/srdf.py."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from tests.modules_helpers import pin_q


def _link_of(geom_model, model, k: int) -> str:
    return model.frames[geom_model.geometryObjects[k].parentFrame].name


def check_srdf(srdf: str, urdf: str, tsl_q: np.ndarray, limits: tuple[float, float], seed: int,
               tmp: Path, samples: int = 1000) -> dict[tuple[str, str], str]:
    """Assert what robot.srdf claims and return its disabled pairs {(a, b): reason}.

    - pinocchio loads its group states: tsl_k = the TSL joint values tsl_q (N, n);
    - "Adjacent" = exactly the pairs (link, nearest URDF ancestor with geometry);
    - "Never" / "Always" = the pairs that collide in none / all of the documented
      samples (``np.random.default_rng(seed).uniform(lo, hi, (samples, n))``), by coal
      on pinocchio's collision model;
    - at every TSL state no pair left enabled collides (MoveIt would accept the states).
    """
    (tmp / "r.urdf").write_text(urdf)
    model = pin.buildModelFromUrdf(str(tmp / "r.urdf"))
    geom = pin.buildGeomFromUrdf(model, str(tmp / "r.urdf"), pin.GeometryType.COLLISION)
    data = model.createData()
    pin.loadReferenceConfigurationsFromXML(model, srdf, False)
    for k, q in enumerate(np.atleast_2d(tsl_q)):
        np.testing.assert_allclose(model.referenceConfigurations[f"tsl_{k}"], pin_q(model, q), atol=1e-12)

    root = ET.fromstring(srdf)
    claimed = {(e.get("link1"), e.get("link2")): e.get("reason") for e in root.iter("disable_collisions")}
    [chain] = root.find("group").findall("chain")
    assert (chain.get("base_link"), chain.get("tip_link")) == ("base_link", "tool")

    links = sorted({_link_of(geom, model, k) for k in range(geom.ngeoms)})
    parent = {j.find("child").get("link"): j.find("parent").get("link") for j in ET.fromstring(urdf).iter("joint")}
    adjacent = set()
    for b in links:  # a link and its nearest ancestor with collision geometry
        a = parent.get(b)
        while a is not None and a not in links:
            a = parent.get(a)
        if a is not None:
            adjacent.add(frozenset((a, b)))
    assert {frozenset(p) for p, r in claimed.items() if r == "Adjacent"} == adjacent

    geom.addAllCollisionPairs()
    by_links: dict[frozenset, list[int]] = {}
    for c, cp in enumerate(geom.collisionPairs):
        la, lb = _link_of(geom, model, cp.first), _link_of(geom, model, cp.second)
        if la != lb:
            by_links.setdefault(frozenset((la, lb)), []).append(c)
    n = model.njoints - 1
    theta = np.random.default_rng(seed).uniform(limits[0], limits[1], (samples, n))
    hits = {p: 0 for p in by_links if p not in adjacent}
    gdata = pin.GeometryData(geom)
    for th in theta:
        pin.computeCollisions(model, data, geom, gdata, pin_q(model, th), False)
        for p in hits:
            hits[p] += any(gdata.collisionResults[c].isCollision() for c in by_links[p])
    expect = {p: ("Never" if h == 0 else "Always") for p, h in hits.items() if h in (0, samples)}
    assert {frozenset(p): r for p, r in claimed.items() if r != "Adjacent"} == expect

    pin.removeCollisionPairsFromXML(model, geom, srdf, False)
    gdata = pin.GeometryData(geom)
    for k in range(len(np.atleast_2d(tsl_q))):
        assert not pin.computeCollisions(model, data, geom, gdata, model.referenceConfigurations[f"tsl_{k}"], True), \
            f"tsl_{k}: a pair the SRDF leaves enabled collides"
    return claimed

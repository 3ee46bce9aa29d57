"""Bill of materials and assembly notes of a composition (``bom.json``, ``bom.csv``).

One row per distinct part (actuator, input/output casing, twist unit, link module
of a given kind and length, tool flange) with quantity, unit mass and total mass [kg],
whether that mass is an assumption of the catalog, and the joints it is used at.
The payload is not a part.  Numbers are rounded to what the hardware means: lengths to
the millimetre (3 decimals of m), masses to the gram (3 decimals of kg; a row's total is
its quantity times the rounded unit mass, ``total_mass_kg`` of the arm the rounded sum of
the exact masses).  In ``bom.csv`` ``mass_assumed`` is ``yes`` or ``no``.  The assembly notes give, per joint, the unit (H^k / L^k),
the actuator, the input port, the twist it sets (method, angle, slot or hole index)
and the link modules on its output; a last note covers the tool flange.
"""
from __future__ import annotations

import csv
import io
import json

import numpy as np

from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.modules.mass_model import Body, Part
from modsynth.engine.modules.mapping import Mapping, TwistSetting

CSV_COLUMNS = ("part", "kind", "variant", "length_m", "quantity", "unit_mass_kg",
               "total_mass_kg", "mass_assumed", "used_at")


def _part_name(p: Part, cat: Catalog) -> str:
    if p.kind == "actuator":
        return f"{cat.actuators[p.variant].model} actuator"
    if p.kind.endswith("_link"):
        return f"{p.variant} {p.kind.replace('_', ' ')} module {p.length:.3f} m"
    if p.kind == "tool_flange":
        return "tool flange"
    return f"{p.variant} {p.kind.replace('_', ' ')}"


def _assumed(p: Part, cat: Catalog) -> bool:
    if p.kind == "actuator":
        return False
    if p.kind in ("input_casing", "output_casing"):
        return getattr(cat.casings[p.variant], f"{p.kind.split('_')[0]}_mass_kg").assumed
    if p.kind == "twist_unit":
        return cat.twist_unit.mass_kg[p.variant].assumed
    if p.kind == "tool_flange":
        return cat.tool_flange.mass_kg.assumed
    kind = getattr(cat.links, p.kind.split("_")[0])
    return kind.flange_pair_kg[p.variant].assumed or kind.kg_per_m[p.variant].assumed


MM, GRAM = 3, 3  # decimals of m and kg that the hardware means


def bom_rows(bodies: list[Body], cat: Catalog) -> list[dict]:
    """Part rows, in first-use order; masses [kg] to the gram, lengths [m] to the mm."""
    rows: dict[str, dict] = {}
    for b, p in ((b, q) for b in bodies for q in b.parts if q.kind != "payload"):
        name = _part_name(p, cat)
        length = None if p.length is None else round(float(p.length), MM)
        r = rows.setdefault(name, {"part": name, "kind": p.kind, "variant": p.variant,
                                   "length_m": length, "quantity": 0, "unit_mass_kg": round(float(p.mass), GRAM),
                                   "mass_assumed": _assumed(p, cat), "used_at": []})
        r["quantity"] += 1
        where = "tool" if b.name == "tool" else f"joint {p.joint}"
        if where not in r["used_at"]:
            r["used_at"].append(where)
    for r in rows.values():
        r["total_mass_kg"] = round(r["unit_mass_kg"] * r["quantity"], GRAM)
    return list(rows.values())


def _twist_text(t: TwistSetting, cat: Catalog) -> str:
    deg = np.degrees(t.angle)
    if t.method == "slot":
        return (f"pivot the casings in the twist-unit slot to index {t.slot_index:+d} "
                f"({t.slot_index * cat.twist_unit.slot_step_deg:+g} deg from the {t.port} zero "
                f"{t.zero_deg:+g} deg): alpha = {deg:+g} deg")
    if t.method == "port":
        return f"bolt {t.port} at hole {t.hole_index} of {cat.twist_unit.port_holes}: alpha = {deg:+g} deg"
    return f"no twist (alpha = 0): {t.port} at its zero"


def assembly_notes(mapping: Mapping, variants: str, cat: Catalog) -> list[dict]:
    """Per-joint notes, then the tool flange."""
    notes = []
    labels = mapping.labels(variants)
    for i in range(mapping.n):
        a, _, d = mapping.dh[i]
        links = ([f"parallel link {L:.3f} m" for L in cat.links.decompose("parallel", d)]
                 + [f"perpendicular link {L:.3f} m" for L in cat.links.decompose("perpendicular", a)])
        twist = None if i == 0 else mapping.twists[i - 1]
        notes.append({
            "joint": i + 1, "unit": labels[i], "actuator": cat.actuators[variants[i]].model,
            "input_port": mapping.ports[i],
            "mounting": "base plate through Ip1" if twist is None else _twist_text(twist, cat),
            "twist": None if twist is None else twist.to_dict(),
            "output_links": links,
        })
    last = mapping.twists[-1]
    notes.append({"joint": None, "unit": "tool", "mounting": "tool flange: " + _twist_text(last, cat),
                  "twist": last.to_dict()})
    return notes


def bom_documents(bodies: list[Body], mapping: Mapping, variants: str, cat: Catalog) -> tuple[str, str]:
    """(bom.json text, bom.csv text)."""
    rows = bom_rows(bodies, cat)
    doc = {"units": mapping.labels(variants), "variants": variants, "parts": rows,
           "total_mass_kg": round(float(sum(q.mass for b in bodies for q in b.parts if q.kind != "payload")), GRAM),
           "assembly": assembly_notes(mapping, variants, cat),
           "assumed_values": cat.assumptions()}
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({**r, "length_m": "" if r["length_m"] is None else f"{r['length_m']:.3f}",
                    "unit_mass_kg": f"{r['unit_mass_kg']:.3f}", "total_mass_kg": f"{r['total_mass_kg']:.3f}",
                    "mass_assumed": "yes" if r["mass_assumed"] else "no",
                    "variant": r["variant"] or "", "used_at": "; ".join(r["used_at"])})
    return json.dumps(doc, indent=2) + "\n", buf.getvalue()

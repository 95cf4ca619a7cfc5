"""Plain-data and text views of database entries, for `pregrasp templates list | show`."""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from pregrasp.knowledge.regions import FinalRegion, resolve_region
from pregrasp.knowledge.schema import (
    GraspType,
    Manipulation,
    ObjectCategory,
    Preshape,
    TemplateDatabase,
)


def to_plain(value: Any) -> Any:
    """JSON-ready copy of a dataclass / mapping / tuple tree."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, float):
        return round(value, 9)
    return value


def kind_of(entry: object) -> str:
    for cls, name in ((ObjectCategory, "category"), (Preshape, "preshape"), (GraspType, "grasp_type"),
                      (Manipulation, "manipulation"), (FinalRegion, "region")):
        if isinstance(entry, cls):
            return name
    return type(entry).__name__


def entry_payload(db: TemplateDatabase, name: str) -> dict[str, Any]:
    """`show NAME` as plain data: kind, the entry, and derived facts (region bounds, eq. 5/6)."""
    entry = db.entry(name)
    payload: dict[str, Any] = {"name": name, "kind": kind_of(entry), "entry": to_plain(entry)}
    if isinstance(entry, FinalRegion):
        bounds = resolve_region(entry, db.reference_scene, db.reference_object_depth)
        payload["reference_scene"] = {
            "bounds": to_plain(bounds),
            "area": round(bounds.area, 9),
            "size": round(bounds.area / db.rating.size_reference_area, 9),
            "object_depth": db.reference_object_depth if entry.kind == "edge_band" else None,
        }
    if isinstance(entry, Preshape):
        home = db.categories.get(entry.category) or next(iter(db.categories.values()))
        payload["final"] = {
            m.name: {"final_region": m.final_region,
                     "grasp_types": [g.name for g in db.final_grasp_types(entry, m.final_region)]}
            for m in db.final_manipulations(home, entry)
        }
        payload["starting_positions"] = {h.hand: h.pose.position_count() for h in entry.hands}
    return payload


def _lines(value: Any, indent: int) -> list[str]:
    pad = "  " * indent
    out: list[str] = []
    if isinstance(value, dict):
        for k, v in value.items():
            if isinstance(v, (dict, list)) and v and not _flat_list(v):
                out.append(f"{pad}{k}:")
                out += _lines(v, indent + 1)
            else:
                out.append(f"{pad}{k}: {_scalar(v)}")
    elif isinstance(value, list):
        for k, v in enumerate(value):
            if isinstance(v, (dict, list)) and not _flat_list(v):
                out.append(f"{pad}[{k}]")
                out += _lines(v, indent + 1)
            else:
                out.append(f"{pad}- {_scalar(v)}")
    else:
        out.append(f"{pad}{_scalar(value)}")
    return out


def _flat_list(v: Any) -> bool:
    return isinstance(v, list) and all(not isinstance(x, (dict, list)) for x in v)


def _scalar(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{}"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return "-" if v is None else str(v)


def entry_text(payload: Mapping[str, Any]) -> str:
    head = f"{payload['kind']} {payload['name']}"
    rest = {k: v for k, v in payload.items() if k not in ("name", "kind")}
    return "\n".join([head] + _lines(rest, 1))


def list_payload(db: TemplateDatabase) -> dict[str, Any]:
    return {
        "source": db.source,
        "variant": db.variant,
        "hand_model": db.hand_model,
        "assignment": dict(db.assignment),
        "categories": {
            c.name: {"id": c.paper_id, "examples": list(c.examples), "manipulations": list(c.manipulations),
                     "preshapes": {p.name: {"hands": list(p.hand_names), "example_object": p.example_object,
                                            "grasp_types": list(p.grasp_types), "manipulations": list(p.manipulations)}
                                   for p in c.preshapes}}
            for c in db.categories.values()
        },
        "grasp_types": {g.name: {"hands": g.hands, "regions": list(g.regions)} for g in db.grasp_types.values()},
        "manipulations": {m.name: {"action": m.action, "final_region": m.final_region} for m in db.manipulations.values()},
        "regions": {r.name: {"kind": r.kind, "description": r.description} for r in db.regions.values()},
    }


def list_text(db: TemplateDatabase) -> str:
    lines = [f"{db.source} (variant {db.variant}, hand {db.hand_model})", "categories:"]
    for c in db.categories.values():
        lines.append(f"  {c.name} ({c.paper_id}): {len(c.preshapes)} preshapes from {', '.join(c.examples)}; "
                     f"manipulations {', '.join(c.manipulations)}")
        for p in c.preshapes:
            lines.append(f"    {p.name} [{'+'.join(p.hand_names)}] -> {', '.join(p.grasp_types)}")
    if db.variant != "categories":
        lines.append("assignment: " + ", ".join(f"{k} -> {v}" for k, v in db.assignment.items()))
    lines.append(f"grasp types ({len(db.grasp_types)}):")
    for g in db.grasp_types.values():
        lines.append(f"  {g.name} [{g.hands}] valid in {', '.join(g.regions)}")
    lines.append(f"manipulations ({len(db.manipulations)}):")
    for m in db.manipulations.values():
        lines.append(f"  {m.name}: {m.action} -> {m.final_region}")
    lines.append(f"regions ({len(db.regions)}):")
    for r in db.regions.values():
        lines.append(f"  {r.name} ({r.kind}): {r.description}")
    return "\n".join(lines)

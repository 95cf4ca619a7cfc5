"""The inverse of the loader: a database back to TOML data and text (round trips exactly).

Useful for tools that write templates (e.g. new examples, §8.1) and for testing the loader.
Only the stored form can be written (variant `categories`); joints at 0 are written too.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Mapping

from pregrasp.knowledge.loader import SCHEMA_VERSION
from pregrasp.knowledge.regions import FinalRegion
from pregrasp.knowledge.schema import SIDES, Constraint, GraspType, Manipulation, Preshape, TemplateDatabase


def _constraints(items: tuple[Constraint, ...]) -> dict[str, Any]:
    return {c.name: c.value for c in items}


def _region(r: FinalRegion) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": r.kind, "description": r.description, "y_anchor": r.y_anchor,
                           "y_offset": r.y_offset, "width": r.width}
    if r.x_range is not None:
        out["x_range"] = list(r.x_range)
    if r.overhang_fraction is not None:
        out["overhang_fraction"] = list(r.overhang_fraction)
    return out


def _manipulation(m: Manipulation) -> dict[str, Any]:
    return {"action": m.action, "final_region": m.final_region, "description": m.description,
            "constraints": _constraints(m.constraints)}


def _grasp(g: GraspType) -> dict[str, Any]:
    out: dict[str, Any] = {"description": g.description, "source": g.source, "hands": g.hands, "approach": dict(g.approach),
                           "regions": list(g.regions), "aperture": list(g.aperture),
                           "configuration": {h: dict(c) for h, c in g.configurations.items()}}
    if g.open_configurations:
        out["open"] = {h: dict(c) for h, c in g.open_configurations.items()}
    if g.palm_hold is not None:
        out["palm_hold"] = list(g.palm_hold)
    if g.holds_with:
        out["holds_with"] = [list(group) for group in g.holds_with]
    return out


def _preshape(p: Preshape) -> dict[str, Any]:
    out: dict[str, Any] = {"name": p.name, "example_object": p.example_object, "description": p.description,
                           "source": p.source, "d": list(p.pose.d), "constraints": _constraints(p.constraints),
                           "grasp_types": list(p.grasp_types), "manipulations": list(p.manipulations)}
    for h in p.hands:
        pose = h.pose
        out[h.hand] = {"x_s": list(pose.x_s), "f": list(pose.f), "r": list(pose.r), "w": list(pose.w),
                       "normal": list(pose.normal), "contacts": list(pose.contacts),
                       "retarget": {s: list(pose.retarget[s]) for s in SIDES}, "c": dict(h.c)}
    return out


def database_to_data(db: TemplateDatabase) -> dict[str, Any]:
    """TOML-ready data that `loader.parse_database` turns back into an equal database."""
    if db.variant != "categories":
        raise ValueError(f"only the stored form can be written, not the {db.variant} variant")
    s = db.reference_scene
    return {
        "schema_version": SCHEMA_VERSION,
        "hand_model": db.hand_model,
        "held_out": list(db.held_out),
        "rating": {"alpha": list(db.rating.alpha), "beta": list(db.rating.beta),
                   "qp_threshold": db.rating.qp_threshold, "size_reference_area": db.rating.size_reference_area},
        "reference_scene": {"table_near_edge_x": s.table_near_edge_x, "right_shoulder_y": s.right_shoulder_y,
                            "left_shoulder_y": s.left_shoulder_y, "body_centre_y": s.body_centre_y,
                            "object_depth": db.reference_object_depth},
        "regions": {n: _region(r) for n, r in db.regions.items()},
        "manipulations": {n: _manipulation(m) for n, m in db.manipulations.items()},
        "grasp_types": {n: _grasp(g) for n, g in db.grasp_types.items()},
        "categories": {n: {"id": c.paper_id, "description": c.description, "examples": list(c.examples),
                           "manipulations": list(c.manipulations),
                           "preshapes": [_preshape(p) for p in c.preshapes]}
                       for n, c in db.categories.items()},
    }


_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else json.dumps(k, ensure_ascii=False)


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError("TOML data must be finite")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_scalar(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], path: list[str], out: list[str]) -> None:
    simple = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_array(v)]
    for k, v in simple:
        out.append(f"{_key(k)} = {_scalar(v)}")
    for k, v in table.items():
        if isinstance(v, Mapping):
            sub = path + [_key(k)]
            out.append("")
            out.append("[" + ".".join(sub) + "]")
            _emit(v, sub, out)
        elif _is_table_array(v):
            sub = path + [_key(k)]
            for item in v:
                out.append("")
                out.append("[[" + ".".join(sub) + "]]")
                _emit(item, sub, out)


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text for nested tables, arrays of tables and scalar arrays (enough for the database)."""
    out: list[str] = []
    _emit(data, [], out)
    return "\n".join(out).lstrip("\n") + "\n"

"""Loading and validating the template database (TOML) by an explicit schema walk.

`load_database` reads the file, walks every table against the schema below and collects every
fault as one line `FILE: PATH: problem` (e.g. `templates.toml: categories.flat.preshapes[2].
right.c.FFJ9: joint 'FFJ9' is not a joint of the hand (known: FFJ3, ...)`); if there is any,
it raises `TemplateError` whose message is the first fault and whose `problems` are all of
them. Checked: unknown keys, missing fields, types, joint names and values against the hand's
limits and tendon couplings, empty or overlapping regions, grasp types that no hand of the
robot can perform, dangling references, preshapes that can never reach a final grasp
(eq. 5 and 6 give nothing), and examples that are held-out test objects.

Variants (§7): `categories` (Table 1 as stored), `single_class` (all preshapes in one class,
§7.1) and `misclassified` (the classification is swapped O0<->O1, O2<->O3, §7.2; see
`TemplateDatabase.category_for`).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from types import MappingProxyType
from typing import Any, Collection, Mapping, Sequence

import numpy as np

from pregrasp.errors import TemplateError
from pregrasp.knowledge.hand_limits import (
    WRIST_JOINTS,
    JointCoupling,
    shadow_hand_couplings,
    shadow_hand_joint_limits,
)
from pregrasp.knowledge.regions import REGION_KINDS, Y_ANCHORS, FinalRegion, SceneAnchors, resolve_region
from pregrasp.knowledge.schema import (
    ACTIONS,
    APPROACH_SIDES,
    CONTACT_PARTS,
    HAND_SETS,
    HANDS,
    PAPER_IDS,
    RETARGET_MODES,
    SIDES,
    VARIANTS,
    Constraint,
    GraspType,
    HandPreshape,
    Manipulation,
    ObjectCategory,
    Preshape,
    RatingWeights,
    StartingPose,
    TemplateDatabase,
)

SCHEMA_VERSION = 1
#: Constraint vocabulary: name -> (type, description). C_S for preshapes, C_M for manipulations.
PRESHAPE_CONSTRAINTS: Mapping[str, tuple[type, str]] = MappingProxyType({
    "fingertip_contact": (int, "minimum number of the listed contacts touching the object after adaptation"),
    "collision_free_arm": (bool, "the arm configuration of the pose is collision-free"),
    "joint_limits": (bool, "the adapted configuration respects the hand's joint limits"),
    "max_contact_force": (float, "largest force per contact the push may need (N)"),
})
MANIPULATION_CONSTRAINTS: Mapping[str, tuple[type, str]] = MappingProxyType({
    "finger_contact_throughout": (bool, "the fingers stay in contact during the whole slide"),
    "continuous_arm_path": (bool, "continuous arm configurations exist along the whole path"),
    "max_joint_step": (float, "largest arm joint change between interpolated poses (rad)"),
    "keep_upright": (bool, "the object's orientation about x and y is kept (no tipping)"),
})
_UNIT_TOL = 1e-3  # tolerance on |r|, |w|, |normal| = 1 and r . w = 0
_INSIDE_TOL = 1e-3  # x_s may lie up to 1 mm outside the example's bounding box
_OVERLAP_TOL = 1e-9  # m^2
_NAME = re.compile(r"[a-z][a-z0-9_]*")


def default_database_path() -> Path:
    """The database shipped with the package."""
    return Path(__file__).resolve().parent / "data" / "templates.toml"


class _Walk:
    """Collects problems while reading typed fields; readers return None on a fault."""

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def fault(self, path: str, message: str) -> None:
        self.problems.append(f"{self.source}: {path}: {message}")

    def table(self, value: Any, path: str, required: Collection[str], optional: Collection[str] = ()) -> dict | None:
        if not isinstance(value, dict):
            self.fault(path, f"must be a table, got {_kind(value)}")
            return None
        known = list(required) + list(optional)
        for key in value:
            if key not in known:
                self.fault(f"{path}.{key}" if path else key, f"unknown key (known: {', '.join(known)})")
        for key in required:
            if key not in value:
                self.fault(f"{path}.{key}" if path else key, "missing field")
        return value

    def entries(self, value: Any, path: str) -> dict | None:
        """A table of named entries (names: lower-case letters, digits and underscores)."""
        if not isinstance(value, dict):
            self.fault(path, f"must be a table of named entries, got {_kind(value)}")
            return None
        out = {}
        for name, entry in value.items():
            if not _NAME.fullmatch(name):
                self.fault(f"{path}.{name}", "bad name: use lower-case letters, digits and underscores, starting with a letter")
                continue
            out[name] = entry
        if not value:
            self.fault(path, "no entry defined")
        return out

    def string(self, value: Any, path: str, choices: Sequence[str] | None = None) -> str | None:
        if not isinstance(value, str) or not value.strip():
            self.fault(path, f"must be a non-empty string, got {_kind(value)}")
            return None
        if choices is not None and value not in choices:
            self.fault(path, f"{value!r} is not one of {', '.join(choices)}")
            return None
        return value

    def number(self, value: Any, path: str, positive: bool = False, unit: str = "") -> float | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            self.fault(path, f"must be a finite number{' (' + unit + ')' if unit else ''}, got {_kind(value)}")
            return None
        if positive and not value > 0:
            self.fault(path, f"must be > 0, got {value}")
            return None
        return float(value)

    def boolean(self, value: Any, path: str) -> bool | None:
        if not isinstance(value, bool):
            self.fault(path, f"must be true or false, got {_kind(value)}")
            return None
        return value

    def numbers(self, value: Any, path: str, length: int, unit: str = "") -> tuple[float, ...] | None:
        if not isinstance(value, list) or len(value) != length:
            self.fault(path, f"must be a list of {length} numbers{' (' + unit + ')' if unit else ''}, got {_kind(value)}")
            return None
        out = [self.number(v, f"{path}[{k}]") for k, v in enumerate(value)]
        return None if any(v is None for v in out) else tuple(out)  # type: ignore[arg-type]

    def strings(self, value: Any, path: str, non_empty: bool = True, choices: Sequence[str] | None = None) -> tuple[str, ...] | None:
        if not isinstance(value, list) or (non_empty and not value):
            self.fault(path, f"must be a {'non-empty ' if non_empty else ''}list of strings, got {_kind(value)}")
            return None
        out = [self.string(v, f"{path}[{k}]", choices) for k, v in enumerate(value)]
        if any(v is None for v in out):
            return None
        if len(set(out)) != len(out):
            self.fault(path, "lists a name twice")
            return None
        return tuple(out)  # type: ignore[arg-type]


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


class _HandCheck:
    """Joint names, limits and couplings of the hand (both hands share names and ranges)."""

    def __init__(self, limits: Mapping[str, tuple[float, float]], couplings: Sequence[JointCoupling]):
        self.limits = {k: (float(v[0]), float(v[1])) for k, v in limits.items()}
        self.fingers = tuple(k for k in self.limits if k not in WRIST_JOINTS)
        self.couplings = tuple(c for c in couplings if c.joint_a in self.fingers and c.joint_b in self.fingers)

    def configuration(self, walk: _Walk, value: Any, path: str) -> dict[str, float] | None:
        if not isinstance(value, dict):
            walk.fault(path, f"must be a table of joint = value (rad), got {_kind(value)}")
            return None
        out = {name: 0.0 for name in self.fingers}  # omitted joints default to 0
        ok = True
        for name, raw in value.items():
            p = f"{path}.{name}"
            if name in WRIST_JOINTS and name in self.limits:
                walk.fault(p, f"joint {name!r} belongs to the arm's IK chain; c gives the finger joints only")
                ok = False
                continue
            if name not in self.fingers:
                walk.fault(p, f"joint {name!r} is not a joint of the hand (known: {', '.join(self.fingers)})")
                ok = False
                continue
            q = walk.number(raw, p, unit="rad")
            if q is None:
                ok = False
                continue
            lo, hi = self.limits[name]
            if not lo - 1e-9 <= q <= hi + 1e-9:
                walk.fault(p, f"{name} = {q:g} rad is outside the hand's range [{lo:g}, {hi:g}]")
                ok = False
                continue
            out[name] = q
        if not ok:
            return None
        for c in self.couplings:
            if c.residual(out[c.joint_a], out[c.joint_b]) != 0.0:
                ratio = -c.coef_b / c.coef_a
                walk.fault(
                    f"{path}.{c.joint_a}",
                    f"{c.joint_a} = {out[c.joint_a]:g} and {c.joint_b} = {out[c.joint_b]:g} break the tendon coupling "
                    f"{c.name} ({c.coef_a:g}*{c.joint_a} {c.coef_b:+g}*{c.joint_b} must lie in [{c.lo:g}, {c.hi:g}]); "
                    f"set {c.joint_a} ~ {ratio:.3g}*{c.joint_b}",
                )
                return None
        return out


def _constraints(walk: _Walk, value: Any, path: str, vocabulary: Mapping[str, tuple[type, str]]) -> tuple[Constraint, ...] | None:
    if not isinstance(value, dict):
        walk.fault(path, f"must be a table of constraint = value, got {_kind(value)}")
        return None
    out, ok = [], True
    for name, raw in value.items():
        p = f"{path}.{name}"
        if name not in vocabulary:
            walk.fault(p, f"unknown constraint (known: {', '.join(vocabulary)})")
            ok = False
            continue
        kind = vocabulary[name][0]
        if kind is bool:
            v = walk.boolean(raw, p)
        elif kind is int:
            v = raw if isinstance(raw, int) and not isinstance(raw, bool) and raw >= 1 else None
            if v is None:
                walk.fault(p, f"must be an integer >= 1, got {_kind(raw)}")
        else:
            v = walk.number(raw, p, positive=True)
        if v is None:
            ok = False
            continue
        out.append(Constraint(name, v))
    return tuple(out) if ok else None


def _unit_vector(walk: _Walk, value: Any, path: str) -> tuple[float, float, float] | None:
    v = walk.numbers(value, path, 3)
    if v is None:
        return None
    norm = float(np.linalg.norm(v))
    if abs(norm - 1.0) > _UNIT_TOL:
        walk.fault(path, f"must be a unit vector, has length {norm:.4g}")
        return None
    return v  # kept as written (unit within 1e-3); palm_rotation normalises  # type: ignore[return-value]


def _starting_pose(walk: _Walk, data: dict, path: str, d: tuple[float, float, float] | None) -> StartingPose | None:
    x_s = walk.numbers(data.get("x_s"), f"{path}.x_s", 3, "m") if "x_s" in data else None
    f = walk.numbers(data.get("f"), f"{path}.f", 3, "m") if "f" in data else None
    r = _unit_vector(walk, data.get("r"), f"{path}.r") if "r" in data else None
    w = _unit_vector(walk, data.get("w"), f"{path}.w") if "w" in data else None
    normal = _unit_vector(walk, data.get("normal"), f"{path}.normal") if "normal" in data else None
    contacts = walk.strings(data.get("contacts"), f"{path}.contacts", choices=CONTACT_PARTS) if "contacts" in data else None
    retarget = None
    if "retarget" in data:
        table = walk.table(data["retarget"], f"{path}.retarget", SIDES)
        if table is not None and all(s in table for s in SIDES):
            modes = {s: walk.strings(table[s], f"{path}.retarget.{s}", choices=RETARGET_MODES) for s in SIDES}
            if all(m is not None for m in modes.values()):
                retarget = MappingProxyType(modes)
    if r is not None and w is not None and abs(float(np.dot(r, w))) > _UNIT_TOL:
        walk.fault(f"{path}.w", f"roll axis r and yaw axis w must be orthogonal (r . w = {np.dot(r, w):.4g})")
        return None
    if x_s is not None and d is not None:
        for k, side in enumerate(SIDES):
            if abs(x_s[k]) > d[k] / 2 + _INSIDE_TOL:
                walk.fault(f"{path}.x_s", f"{side} = {x_s[k]:g} m lies outside the example's bounding box (d/2 = {d[k] / 2:g} m)")
                return None
    if f is not None and float(np.linalg.norm(f)) > 0.5:
        walk.fault(f"{path}.f", f"offset of {np.linalg.norm(f):.3g} m from the surface is implausible (> 0.5 m)")
        return None
    parts = (x_s, f, r, w, normal, contacts, retarget, d)
    if any(p is None for p in parts):
        return None
    return StartingPose(x_s=x_s, f=f, d=d, r=r, w=w, retarget=retarget, normal=normal, contacts=contacts)  # type: ignore[arg-type]


_POSE_KEYS = ("c", "x_s", "f", "r", "w", "normal", "contacts", "retarget")


class _Reader:
    def __init__(self, walk: _Walk, hand: _HandCheck, available_hands: Collection[str], top: Mapping[str, Any]):
        self.walk, self.hand, self.available = walk, hand, tuple(available_hands)
        # names present in the file, valid or not: a reference to a faulty entry is not reported again
        self.defined = {k: set(top.get(k) or ()) if isinstance(top.get(k), dict) else set()
                        for k in ("regions", "manipulations", "grasp_types")}

    def dangling(self, kind: str, name: str, valid: Mapping[str, Any], path: str, what: str) -> bool:
        """True if `name` is not usable; reports it unless it is defined but faulty."""
        if name in valid:
            return False
        if name not in self.defined[kind]:
            known = ", ".join(sorted(self.defined[kind])) or "none"
            self.walk.fault(path, f"unknown {what} {name!r} (known: {known})")
        return True

    def regions(self, data: Any) -> dict[str, FinalRegion]:
        out: dict[str, FinalRegion] = {}
        table = self.walk.entries(data, "regions")
        for name, raw in (table or {}).items():
            path = f"regions.{name}"
            t = self.walk.table(raw, path, ("kind", "description", "y_anchor", "y_offset", "width"), ("x_range", "overhang_fraction"))
            if t is None:
                continue
            kind = self.walk.string(t.get("kind"), f"{path}.kind", REGION_KINDS) if "kind" in t else None
            desc = self.walk.string(t.get("description"), f"{path}.description") if "description" in t else None
            anchor = self.walk.string(t.get("y_anchor"), f"{path}.y_anchor", Y_ANCHORS) if "y_anchor" in t else None
            offset = self.walk.number(t.get("y_offset"), f"{path}.y_offset", unit="m") if "y_offset" in t else None
            width = self.walk.number(t.get("width"), f"{path}.width", unit="m") if "width" in t else None
            if width is not None and width <= 0:
                self.walk.fault(f"{path}.width", f"must be > 0 m, got {width:g} (the region is empty)")
                width = None
            x_range = overhang = None
            if kind == "rectangle":
                if "overhang_fraction" in t:
                    self.walk.fault(f"{path}.overhang_fraction", "only an edge_band has an overhang fraction")
                if "x_range" not in t:
                    self.walk.fault(f"{path}.x_range", "missing field (a rectangle needs [x_min, x_max] from the near edge)")
                else:
                    x_range = self.walk.numbers(t["x_range"], f"{path}.x_range", 2, "m")
                    if x_range is not None and not x_range[0] < x_range[1]:
                        self.walk.fault(f"{path}.x_range", f"[{x_range[0]:g}, {x_range[1]:g}] is empty (need x_min < x_max)")
                        x_range = None
            elif kind == "edge_band":
                if "x_range" in t:
                    self.walk.fault(f"{path}.x_range", "an edge_band is placed by its overhang_fraction, not an x_range")
                if "overhang_fraction" not in t:
                    self.walk.fault(f"{path}.overhang_fraction", "missing field (an edge_band needs [min, max] of the object's depth)")
                else:
                    overhang = self.walk.numbers(t["overhang_fraction"], f"{path}.overhang_fraction", 2)
                    if overhang is not None and not 0.0 <= overhang[0] < overhang[1] <= 1.0:
                        self.walk.fault(f"{path}.overhang_fraction", f"[{overhang[0]:g}, {overhang[1]:g}] is empty or outside [0, 1]")
                        overhang = None
            if None in (kind, desc, anchor, offset, width) or (x_range is None and overhang is None):
                continue
            out[name] = FinalRegion(name=name, kind=kind, description=desc, y_anchor=anchor, y_offset=offset,
                                    width=width, x_range=x_range, overhang_fraction=overhang)
        return out

    def check_overlaps(self, regions: Mapping[str, FinalRegion], scene: SceneAnchors | None, depth: float | None) -> None:
        if scene is None or depth is None:
            return
        bounds = {n: resolve_region(r, scene, depth) for n, r in regions.items()}
        names = list(bounds)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                overlap = bounds[a].intersection_area(bounds[b])
                if overlap > _OVERLAP_TOL:
                    self.walk.fault(f"regions.{b}", f"overlaps regions.{a} by {overlap:.4g} m^2 in the reference scene")

    def manipulations(self, data: Any, regions: Mapping[str, FinalRegion]) -> dict[str, Manipulation]:
        out: dict[str, Manipulation] = {}
        table = self.walk.entries(data, "manipulations")
        for name, raw in (table or {}).items():
            path = f"manipulations.{name}"
            t = self.walk.table(raw, path, ("action", "final_region", "description", "constraints"))
            if t is None:
                continue
            action = self.walk.string(t.get("action"), f"{path}.action", ACTIONS) if "action" in t else None
            region = self.walk.string(t.get("final_region"), f"{path}.final_region") if "final_region" in t else None
            if region is not None and self.dangling("regions", region, regions, f"{path}.final_region", "region"):
                region = None
            desc = self.walk.string(t.get("description"), f"{path}.description") if "description" in t else None
            cons = _constraints(self.walk, t.get("constraints"), f"{path}.constraints", MANIPULATION_CONSTRAINTS) if "constraints" in t else None
            if None in (action, region, desc, cons):
                continue
            out[name] = Manipulation(name=name, action=action, constraints=cons, final_region=region, description=desc)
        return out

    def grasp_types(self, data: Any, regions: Mapping[str, FinalRegion]) -> dict[str, GraspType]:
        out: dict[str, GraspType] = {}
        table = self.walk.entries(data, "grasp_types")
        for name, raw in (table or {}).items():
            path = f"grasp_types.{name}"
            t = self.walk.table(raw, path, ("description", "hands", "approach", "regions", "aperture", "source", "configuration"), ("open", "palm_hold", "holds_with"))
            if t is None:
                continue
            desc = self.walk.string(t.get("description"), f"{path}.description") if "description" in t else None
            source = self.walk.string(t.get("source"), f"{path}.source") if "source" in t else None
            hands = self.walk.string(t.get("hands"), f"{path}.hands", tuple(HAND_SETS)) if "hands" in t else None
            used: tuple[str, ...] = HAND_SETS[hands] if hands else ()
            missing_hands = [h for h in used if h not in self.available]
            if missing_hands:
                self.walk.fault(f"{path}.hands", f"{hands!r} needs the {' and '.join(missing_hands)} hand, which the robot does not have "
                                f"(hands: {', '.join(self.available) or 'none'}); no hand can perform this grasp")
                hands = None
            configs = self.hand_configurations(t["configuration"], f"{path}.configuration", hands) if "configuration" in t and hands else None
            # the optional open configuration the fingers start from before closing (default: c scaled open)
            opened = self.hand_configurations(t["open"], f"{path}.open", hands) if "open" in t and hands else {}
            approach = None
            if "approach" in t and hands:
                at = self.walk.table(t["approach"], f"{path}.approach", used)
                if at is not None and all(h in at for h in used):
                    sides = {h: self.walk.string(at[h], f"{path}.approach.{h}", APPROACH_SIDES) for h in used}
                    approach = MappingProxyType(sides) if all(sides.values()) else None
            valid = self.walk.strings(t.get("regions"), f"{path}.regions") if "regions" in t else None
            for k, r in enumerate(valid or ()):
                if self.dangling("regions", r, regions, f"{path}.regions[{k}]", "region"):
                    valid = None
            aperture = self.walk.numbers(t.get("aperture"), f"{path}.aperture", 2, "m") if "aperture" in t else None
            if aperture is not None and not 0.0 < aperture[0] < aperture[1]:
                self.walk.fault(f"{path}.aperture", f"[{aperture[0]:g}, {aperture[1]:g}] must satisfy 0 < min < max (m)")
                aperture = None
            # a power grasp: where the held object's middle lies under the palm (palm frame x, z; m)
            palm_hold = self.walk.numbers(t["palm_hold"], f"{path}.palm_hold", 2, "m") if "palm_hold" in t else ()
            holds_with = self.holds_with(t["holds_with"], f"{path}.holds_with") if "holds_with" in t else ()
            if None in (desc, source, hands, configs, opened, approach, valid, aperture, palm_hold, holds_with):
                continue
            out[name] = GraspType(name=name, description=desc, hands=hands, configurations=MappingProxyType(configs),
                                  approach=approach, regions=valid, aperture=aperture, source=source,
                                  open_configurations=MappingProxyType(opened), palm_hold=palm_hold or None,
                                  holds_with=holds_with)
        return out

    def holds_with(self, raw: Any, path: str) -> tuple[tuple[str, ...], ...] | None:
        """A grasp type's `holds_with`: a non-empty list of non-empty lists of CONTACT_PARTS."""
        if not isinstance(raw, list) or not raw:
            self.walk.fault(path, f"must be a non-empty list of lists of hand parts ({', '.join(CONTACT_PARTS)}), got {_kind(raw)}")
            return None
        groups = [self.walk.strings(g, f"{path}[{k}]", choices=CONTACT_PARTS) for k, g in enumerate(raw)]
        return None if any(g is None for g in groups) else tuple(groups)  # type: ignore[arg-type]

    def hand_configurations(self, raw: Any, path: str, hands: str) -> dict[str, Mapping[str, float]] | None:
        """A per-hand table of hand configurations (`<path>.<hand>`), one for every hand of `hands`."""
        used = HAND_SETS[hands]
        ct = self.walk.table(raw, path, used, tuple(h for h in HANDS if h not in used))
        if ct is None:
            return None
        configs: dict[str, Mapping[str, float]] | None = {}
        for h in HANDS:
            if h in ct and h not in used:
                self.walk.fault(f"{path}.{h}", f"given, but hands = {hands!r} does not use the {h} hand")
                configs = None
        for h in used:
            if h in ct and configs is not None:
                c = self.hand.configuration(self.walk, ct[h], f"{path}.{h}")
                if c is None:
                    configs = None
                else:
                    configs[h] = MappingProxyType(c)
        if configs is not None and set(configs) != set(used):
            return None
        return configs

    def preshape(self, raw: Any, path: str, category: str, examples: tuple[str, ...] | None,
                 grasps: Mapping[str, GraspType], manipulations: Mapping[str, Manipulation],
                 category_manipulations: tuple[str, ...] | None) -> Preshape | None:
        w = self.walk
        t = w.table(raw, path, ("name", "example_object", "source", "description", "d", "constraints",
                                "grasp_types", "manipulations"), HANDS)
        if t is None:
            return None
        name = w.string(t.get("name"), f"{path}.name") if "name" in t else None
        example = w.string(t.get("example_object"), f"{path}.example_object") if "example_object" in t else None
        if example is not None and examples is not None and example not in examples:
            w.fault(f"{path}.example_object", f"{example!r} is not an example of category {category} (examples: {', '.join(examples)})")
            example = None
        source = w.string(t.get("source"), f"{path}.source") if "source" in t else None
        desc = w.string(t.get("description"), f"{path}.description") if "description" in t else None
        d = w.numbers(t.get("d"), f"{path}.d", 3, "m") if "d" in t else None
        if d is not None and min(d) <= 0:
            w.fault(f"{path}.d", "bounding-box dimensions must be > 0 m")
            d = None
        cons = _constraints(w, t.get("constraints"), f"{path}.constraints", PRESHAPE_CONSTRAINTS) if "constraints" in t else None
        g = w.strings(t.get("grasp_types"), f"{path}.grasp_types") if "grasp_types" in t else None
        for k, gname in enumerate(g or ()):
            if self.dangling("grasp_types", gname, grasps, f"{path}.grasp_types[{k}]", "grasp type"):
                g = None
        m = w.strings(t.get("manipulations"), f"{path}.manipulations") if "manipulations" in t else None
        for k, mname in enumerate(m or ()):
            if self.dangling("manipulations", mname, manipulations, f"{path}.manipulations[{k}]", "manipulation"):
                m = None
        hands_present = [h for h in HANDS if h in t]
        if not hands_present:
            w.fault(f"{path}.right", "missing field (a preshape gives the right and/or the left hand)")
        hands: list[HandPreshape] = []
        ok = True
        for h in hands_present:
            hp = f"{path}.{h}"
            if h not in self.available:
                w.fault(hp, f"the robot has no {h} hand (hands: {', '.join(self.available) or 'none'})")
                ok = False
                continue
            ht = w.table(t[h], hp, _POSE_KEYS)
            if ht is None:
                ok = False
                continue
            c = self.hand.configuration(w, ht["c"], f"{hp}.c") if "c" in ht else None
            pose = _starting_pose(w, ht, hp, d)
            if c is None or pose is None:
                ok = False
                continue
            hands.append(HandPreshape(hand=h, c=MappingProxyType(c), pose=pose))
        if cons is not None and hands:
            need = next((x.value for x in cons if x.name == "fingertip_contact"), None)
            for hp_ in hands:
                if need is not None and need > len(hp_.pose.contacts):
                    w.fault(f"{path}.constraints.fingertip_contact", f"asks for {need} contacts but {hp_.hand}.contacts lists {len(hp_.pose.contacts)}")
                    cons = None
                    break
        if m is not None and category_manipulations is not None:
            final = [x for x in m if x in category_manipulations]
            if not final:
                w.fault(f"{path}.manipulations", f"none is a manipulation of category {category} ({', '.join(category_manipulations)}): M_f of eq. (5) is empty")
                m = None
            elif g is not None:
                for mname in final:
                    region = manipulations[mname].final_region
                    if not any(grasps[x].valid_in(region) for x in g):
                        w.fault(f"{path}.grasp_types", f"no grasp type is valid in {region!r}, the final region of {mname}: G_f of eq. (6) is empty")
                        g = None
                        break
        if not ok or None in (name, example, source, desc, d, cons, g, m) or not hands:
            return None
        return Preshape(name=name, category=category, example_object=example, source=source, description=desc,
                        hands=tuple(hands), constraints=cons, grasp_types=g, manipulations=m)

    def categories(self, data: Any, grasps: Mapping[str, GraspType], manipulations: Mapping[str, Manipulation],
                   held_out: tuple[str, ...]) -> dict[str, ObjectCategory]:
        w = self.walk
        out: dict[str, ObjectCategory] = {}
        table = w.entries(data, "categories")
        ids: dict[str, str] = {}
        for name, raw in (table or {}).items():
            path = f"categories.{name}"
            t = w.table(raw, path, ("id", "description", "examples", "manipulations", "preshapes"))
            if t is None:
                continue
            pid = w.string(t.get("id"), f"{path}.id", PAPER_IDS) if "id" in t else None
            if pid is not None and pid in ids:
                w.fault(f"{path}.id", f"{pid} is also the id of categories.{ids[pid]}")
                pid = None
            elif pid is not None:
                ids[pid] = name
            desc = w.string(t.get("description"), f"{path}.description") if "description" in t else None
            examples = w.strings(t.get("examples"), f"{path}.examples") if "examples" in t else None
            for k, ex in enumerate(examples or ()):
                if ex in held_out:
                    w.fault(f"{path}.examples[{k}]", f"{ex!r} is a held-out test object (held_out); the paper kept tested objects out of the database")
                    examples = None
            cm = w.strings(t.get("manipulations"), f"{path}.manipulations") if "manipulations" in t else None
            for k, mname in enumerate(cm or ()):
                if self.dangling("manipulations", mname, manipulations, f"{path}.manipulations[{k}]", "manipulation"):
                    cm = None
            preshapes: list[Preshape] = []
            pok = True
            raw_pre = t.get("preshapes")
            if "preshapes" in t and (not isinstance(raw_pre, list) or not raw_pre):
                w.fault(f"{path}.preshapes", f"must be a non-empty list of preshape tables, got {_kind(raw_pre)}")
                pok = False
            for k, pr in enumerate(raw_pre if isinstance(raw_pre, list) else ()):
                p = self.preshape(pr, f"{path}.preshapes[{k}]", name, examples, grasps, manipulations, cm)
                if p is None:
                    pok = False
                else:
                    preshapes.append(p)
            if None in (pid, desc, examples, cm) or not pok or not preshapes:
                continue
            out[name] = ObjectCategory(name=name, paper_id=pid, description=desc, examples=examples,
                                       preshapes=tuple(preshapes), manipulations=cm)
        return out


def parse_database(
    data: Mapping[str, Any],
    source: str = "templates.toml",
    variant: str = "categories",
    hand_limits: Mapping[str, tuple[float, float]] | None = None,
    couplings: Sequence[JointCoupling] | None = None,
    available_hands: Collection[str] = HANDS,
) -> TemplateDatabase:
    """Validate parsed TOML data and build the database (see `load_database`)."""
    if variant not in VARIANTS:
        raise TemplateError(f"unknown database variant {variant!r} (known: {', '.join(VARIANTS)})")
    if hand_limits is None:
        hand_limits = shadow_hand_joint_limits()
        couplings = shadow_hand_couplings() if couplings is None else couplings
    walk = _Walk(source)
    hand = _HandCheck(hand_limits, couplings or ())
    top = walk.table(dict(data), "", ("schema_version", "hand_model", "held_out", "rating", "reference_scene",
                                      "regions", "manipulations", "grasp_types", "categories"))
    if top is None:
        raise TemplateError(walk.problems[0], tuple(walk.problems))
    reader = _Reader(walk, hand, available_hands, top)
    version = top.get("schema_version")
    if "schema_version" in top and version != SCHEMA_VERSION:
        walk.fault("schema_version", f"must be {SCHEMA_VERSION}, got {_kind(version)}")
    hand_model = walk.string(top.get("hand_model"), "hand_model") if "hand_model" in top else None
    held_out = walk.strings(top.get("held_out", []), "held_out", non_empty=False) or ()

    rating = None
    rt = walk.table(top.get("rating"), "rating", ("alpha", "beta", "qp_threshold", "size_reference_area")) if "rating" in top else None
    if rt is not None:
        alpha = walk.numbers(rt.get("alpha"), "rating.alpha", 4) if "alpha" in rt else None
        beta = walk.numbers(rt.get("beta"), "rating.beta", 3) if "beta" in rt else None
        qp = walk.number(rt.get("qp_threshold"), "rating.qp_threshold") if "qp_threshold" in rt else None
        area = walk.number(rt.get("size_reference_area"), "rating.size_reference_area", positive=True, unit="m^2") if "size_reference_area" in rt else None
        if None not in (alpha, beta, qp, area):
            rating = RatingWeights(alpha=alpha, beta=beta, qp_threshold=qp, size_reference_area=area)

    scene = depth = None
    st = walk.table(top.get("reference_scene"), "reference_scene",
                    ("table_near_edge_x", "right_shoulder_y", "left_shoulder_y", "body_centre_y", "object_depth")) if "reference_scene" in top else None
    if st is not None:
        vals = {k: walk.number(st.get(k), f"reference_scene.{k}", unit="m") for k in
                ("table_near_edge_x", "right_shoulder_y", "left_shoulder_y", "body_centre_y") if k in st}
        depth = walk.number(st.get("object_depth"), "reference_scene.object_depth", positive=True, unit="m") if "object_depth" in st else None
        if len(vals) == 4 and None not in vals.values():
            scene = SceneAnchors(**vals)  # type: ignore[arg-type]

    regions = reader.regions(top.get("regions")) if "regions" in top else {}
    reader.check_overlaps(regions, scene, depth)
    manipulations = reader.manipulations(top.get("manipulations"), regions) if "manipulations" in top else {}
    grasps = reader.grasp_types(top.get("grasp_types"), regions) if "grasp_types" in top else {}
    categories = reader.categories(top.get("categories"), grasps, manipulations, held_out) if "categories" in top else {}

    seen: dict[str, str] = {}
    kinds = [("categories", categories), ("regions", regions), ("manipulations", manipulations), ("grasp_types", grasps)]
    kinds.append(("preshapes", {p.name: p for c in categories.values() for p in c.preshapes}))
    for kind, table in kinds:
        for n in table:
            if n in seen:
                walk.fault(f"{kind}.{n}", f"name {n!r} is also used by {seen[n]}; names must be unique (`templates show NAME`)")
            seen[n] = f"{kind}.{n}"
    all_pre = [p.name for c in categories.values() for p in c.preshapes]
    dup = sorted({n for n in all_pre if all_pre.count(n) > 1})
    for n in dup:
        walk.fault(f"preshapes.{n}", "preshape name used twice")

    if walk.problems:
        more = f" (and {len(walk.problems) - 1} more)" if len(walk.problems) > 1 else ""
        raise TemplateError(walk.problems[0] + more, tuple(walk.problems))
    assert rating is not None and scene is not None and depth is not None and hand_model is not None
    categories, assignment = _apply_variant(variant, categories, source)
    return TemplateDatabase(
        source=source,
        variant=variant,
        hand_model=hand_model,
        categories=MappingProxyType(categories),
        grasp_types=MappingProxyType(grasps),
        manipulations=MappingProxyType(manipulations),
        regions=MappingProxyType(regions),
        rating=rating,
        reference_scene=scene,
        reference_object_depth=depth,
        held_out=held_out,
        assignment=MappingProxyType(assignment),
    )


_SWAP_IDS = {"O0": "O1", "O1": "O0", "O2": "O3", "O3": "O2"}


def _apply_variant(variant: str, categories: dict[str, ObjectCategory], source: str) -> tuple[dict[str, ObjectCategory], dict[str, str]]:
    if variant == "categories":
        return categories, {n: n for n in categories}
    if variant == "single_class":
        preshapes = tuple(p for c in categories.values() for p in c.preshapes)
        manipulations = tuple(dict.fromkeys(m for c in categories.values() for m in c.manipulations))
        examples = tuple(dict.fromkeys(e for c in categories.values() for e in c.examples))
        single = ObjectCategory(
            name="single_class", paper_id="O*",
            description="all example preshapes in one class, no classification (paper §7.1)",
            examples=examples, preshapes=preshapes, manipulations=manipulations,
        )
        return {"single_class": single}, {n: "single_class" for n in categories}
    by_id = {c.paper_id: n for n, c in categories.items()}
    missing = sorted(set(_SWAP_IDS) - set(by_id))
    if missing:
        raise TemplateError(f"{source}: the misclassified variant (§7.2) needs categories {', '.join(missing)}")
    return categories, {by_id[i]: by_id[_SWAP_IDS[i]] for i in _SWAP_IDS}


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing or malformed file is a `TemplateError` naming it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TemplateError(f"template database {p} not found") from None
    except (OSError, UnicodeDecodeError) as error:
        raise TemplateError(f"template database {p} cannot be read: {error}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise TemplateError(f"{p.name}: not valid TOML: {error}") from None


def load_database(
    path: str | Path | None = None,
    variant: str = "categories",
    hand_limits: Mapping[str, tuple[float, float]] | None = None,
    couplings: Sequence[JointCoupling] | None = None,
    available_hands: Collection[str] = HANDS,
) -> TemplateDatabase:
    """Load, validate and return the template database (default: the shipped one).

    `hand_limits` maps finger (and wrist) joint names to (lower, upper) rad; by default the
    Shadow Hand's, read from the installed model, together with its J0-J1 tendon couplings
    (`couplings`, checked only when given or defaulted with the limits). `available_hands`
    are the robot's hands. Raises `TemplateError` listing every fault.
    """
    target = Path(path) if path is not None else default_database_path()
    return parse_database(read_toml(target), source=target.name, variant=variant,
                          hand_limits=hand_limits, couplings=couplings, available_hands=available_hands)


def validate_file(path: str | Path, **kwargs: Any) -> tuple[str, ...]:
    """All faults of a database file (empty when it is valid)."""
    try:
        load_database(path, **kwargs)
    except TemplateError as error:
        return error.problems
    return ()



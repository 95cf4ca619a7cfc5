"""The object library (paper Table 1) and loading of user meshes.

An `ObjectModel` is a closed triangle mesh in the object frame (origin at the bounding-box
centre, +z the known upright axis, metres), its mass, its collision geometry as convex parts,
its sliding friction against the table and, for library objects, its Table 1 category.

Library objects are built from primitives with the dimensions and masses in
`pregrasp/world/data/objects.toml` (copied from the project's dimension reference, each with
its `source`). User meshes (STL, OBJ, PLY) are converted to metres, recentred and decomposed
into convex parts with CoACD when they are not convex.

Meshes handed out are frozen: their vertex and face arrays are read-only and cannot be
re-assigned (`apply_transform` raises); `mesh.copy()` gives an ordinary mutable `Trimesh`.
"""

from __future__ import annotations

import argparse
import difflib
import functools
import importlib.resources
import logging
import math
import numbers
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import trimesh

from pregrasp.errors import MeshError, PregraspInputError, UnknownObjectError
from pregrasp.world import primitives

log = logging.getLogger(__name__)

CATEGORIES = ("flat", "light_box", "heavy_box", "cylinder")
"""Paper categories O0..O3 (Table 1), in order."""

DEFAULT_FRICTION = 0.4
"""Object-table sliding friction coefficient: a typical value for plastic, card or wood on a
laminate table top, and the table friction of the contact model in DESIGN.md."""

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Mesh file units accepted by `--units`, as metres per file unit."""

MAX_EXTENT_M = 3.0
MIN_EXTENT_M = 0.0003
MIN_THICKNESS_M = 1e-6
CONVEX_REL_TOL = 0.01
"""A mesh is treated as convex when its volume is within 1 % of its convex hull's."""

CHORD_ERROR_M = 0.0005
"""Largest gap allowed between a curved surface and its convex-part approximation (0.5 mm)."""

OUTLINE_CHORD_ERROR_M = 0.0001
"""Largest gap between a rounded corner and its polygon in a mesh outline (0.1 mm)."""

COACD_THRESHOLD = 0.05
COACD_MAX_PARTS = 16
COACD_SEED = 0

LIBRARY_FILE = "pregrasp/world/data/objects.toml"
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb")


class ObjectLibraryError(PregraspInputError):
    """The object library data file is malformed; the message names the file and the field."""


class FrozenTrimesh(trimesh.Trimesh):
    """A `Trimesh` whose vertices and faces can be neither written nor re-assigned."""

    @property
    def vertices(self) -> np.ndarray:  # type: ignore[override]
        return trimesh.Trimesh.vertices.fget(self)

    @vertices.setter
    def vertices(self, values: Any) -> None:
        self._refuse_change()
        trimesh.Trimesh.vertices.fset(self, values)

    @property
    def faces(self) -> np.ndarray:  # type: ignore[override]
        return trimesh.Trimesh.faces.fget(self)

    @faces.setter
    def faces(self, values: Any) -> None:
        self._refuse_change()
        trimesh.Trimesh.faces.fset(self, values)

    def _refuse_change(self) -> None:
        if self.__dict__.get("_frozen", False):
            raise AttributeError("this mesh is shared and read-only: use mesh.copy() to get one you can change")


def freeze(mesh: trimesh.Trimesh) -> FrozenTrimesh:
    """A read-only copy of `mesh` (same vertices and faces, no processing)."""
    frozen = FrozenTrimesh(vertices=np.array(mesh.vertices, dtype=float), faces=np.array(mesh.faces), process=False)
    frozen.vertices.flags.writeable = False
    frozen.faces.flags.writeable = False
    frozen.__dict__["_frozen"] = True
    return frozen


ROLL_TOLERANCE = 1e-3  # m: a part turned about an axis of revolution stays this close to itself (a 64-gon of 33 mm: 0.04 mm)


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """An object to plan for: mesh and collision parts in the object frame (metres), mass in kg.

    Equality and hashing are by identity; library objects are cached, so loading one name
    twice gives the same instance.
    """

    name: str
    mesh: trimesh.Trimesh
    mass: float
    convex_parts: tuple[trimesh.Trimesh, ...]
    friction: float = DEFAULT_FRICTION
    category: str | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise PregraspInputError("an object needs a non-empty name")
        _check_mass(self.mass)
        if not (math.isfinite(self.friction) and self.friction >= 0.0):
            raise PregraspInputError(f"object '{self.name}': friction must be finite and >= 0, got {self.friction}")
        if self.category is not None and self.category not in CATEGORIES:
            raise PregraspInputError(f"object '{self.name}': category must be one of {', '.join(CATEGORIES)}")
        if not self.convex_parts:
            raise PregraspInputError(f"object '{self.name}' needs at least one convex part")

    @property
    def extents(self) -> np.ndarray:
        """(3,) bounding-box size in the object frame, metres."""
        bounds = self.mesh.bounds
        return np.array(bounds[1] - bounds[0], dtype=float)

    @functools.cached_property
    def roll_axis(self) -> int | None:
        """The horizontal object axis (0: x, 1: y) through the origin about which the collision
        parts are bodies of revolution (a bat, a bottle lying on its side), or None. Such an
        object rolls as it is pushed, and rolled about that axis it is the same object lying the
        same way. Test: turned about the axis by angles that no polygon's sections repeat, every
        vertex of a part stays within `ROLL_TOLERANCE` outside the part's faces."""
        from scipy.spatial import ConvexHull

        hulls = [ConvexHull(np.asarray(part.vertices, dtype=float)).equations for part in self.convex_parts]
        for axis in (0, 1):
            i, j = [k for k in range(3) if k != axis]
            symmetric = True
            for angle in (0.7, 1.9, 2.9):
                c, s = math.cos(angle), math.sin(angle)
                for part, planes in zip(self.convex_parts, hulls):
                    v = np.array(part.vertices, dtype=float)
                    v[:, i], v[:, j] = c * v[:, i] - s * v[:, j], s * v[:, i] + c * v[:, j]
                    if float(np.max(v @ planes[:, :3].T + planes[:, 3])) > ROLL_TOLERANCE:
                        symmetric = False
                        break
                if not symmetric:
                    break
            if symmetric:
                return axis
        return None


# --------------------------------------------------------------------------------------------
# Library data file


@dataclass(frozen=True)
class _Shape:
    """The dims (reference) and model (our estimate) keys one shape needs, in millimetres."""

    dims: tuple[str, ...]
    optional_dims: tuple[str, ...] = ()
    model: tuple[str, ...] = ()


_SHAPES: dict[str, _Shape] = {
    "box": _Shape(dims=("x", "y", "z")),
    "rounded_box": _Shape(dims=("x", "y", "z", "corner_radius")),
    "disc_with_hole": _Shape(dims=("diameter", "thickness", "hole_diameter")),
    "key": _Shape(dims=("x", "y", "z"),
                  model=("head_length", "head_corner_radius", "blade_width", "tip_length", "tip_width")),
    "cylinder": _Shape(dims=("diameter", "height")),
    "frustum": _Shape(dims=("top_diameter", "bottom_diameter", "height")),
    "bat": _Shape(dims=("typical_length", "diameter_max", "handle_diameter"), optional_dims=("length_max",),
                  model=("handle_length", "taper_length")),
    "jug": _Shape(dims=("x", "y", "z"),
                  model=("corner_radius", "square_top", "round_bottom", "shoulder_bottom", "neck_bottom",
                         "neck_diameter")),
}

_REQUIRED_KEYS = ("reference_name", "shape", "category", "mass_g", "dims_mm", "source")
_OPTIONAL_KEYS = ("model_mm", "dims_estimate", "mass_estimate")


@dataclass(frozen=True)
class ObjectSpec:
    """One library entry as written in the data file (millimetres and grams)."""

    name: str
    reference_name: str
    shape: str
    category: str
    mass_g: float
    dims_mm: Mapping[str, float]
    model_mm: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    dims_estimate: bool = False
    mass_estimate: bool = False
    source: str = ""

    @property
    def mass_kg(self) -> float:
        return self.mass_g / 1000.0


def _fail(source: str, where: str, message: str) -> ObjectLibraryError:
    return ObjectLibraryError(f"{source}: [{where}] {message}")


def _positive_numbers(table: Any, source: str, where: str, required: tuple[str, ...],
                      optional: tuple[str, ...] = ()) -> Mapping[str, float]:
    """Validate a table of lengths: exactly the required keys (plus optional ones), all > 0."""
    if not isinstance(table, dict):
        raise _fail(source, where, "must be a table of numbers in mm")
    unknown = sorted(set(table) - set(required) - set(optional))
    if unknown:
        raise _fail(source, where, f"unknown key '{unknown[0]}' (allowed: {', '.join(required + optional)})")
    for key in required:
        if key not in table:
            raise _fail(source, where, f"missing field '{key}'")
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise _fail(source, f"{where}.{key}", f"must be a positive number, got {value!r}")
    return MappingProxyType({key: float(value) for key, value in table.items()})


def _parse_entry(name: str, entry: Any, source: str) -> ObjectSpec:
    """Validate one `[name]` table of the library file."""
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise _fail(source, name, "object names must be lower-case letters, digits and '_'")
    if not isinstance(entry, dict):
        raise _fail(source, name, "must be a table")
    unknown = sorted(set(entry) - set(_REQUIRED_KEYS) - set(_OPTIONAL_KEYS))
    if unknown:
        raise _fail(source, name, f"unknown key '{unknown[0]}' (allowed: {', '.join(_REQUIRED_KEYS + _OPTIONAL_KEYS)})")
    for key in _REQUIRED_KEYS:
        if key not in entry:
            raise _fail(source, name, f"missing field '{key}'")
    shape = _SHAPES.get(entry["shape"])
    if shape is None:
        raise _fail(source, f"{name}.shape", f"unknown shape {entry['shape']!r} (known: {', '.join(_SHAPES)})")
    if entry["category"] not in CATEGORIES:
        raise _fail(source, f"{name}.category", f"must be one of {', '.join(CATEGORIES)}, got {entry['category']!r}")
    mass = entry["mass_g"]
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not math.isfinite(mass) or mass <= 0:
        raise _fail(source, f"{name}.mass_g", f"must be a positive number of grams, got {mass!r}")
    for key in ("reference_name", "source"):
        if not isinstance(entry[key], str) or not entry[key].strip():
            raise _fail(source, f"{name}.{key}", "must be a non-empty string")
    for key in ("dims_estimate", "mass_estimate"):
        if not isinstance(entry.get(key, False), bool):
            raise _fail(source, f"{name}.{key}", "must be true or false")
    dims = _positive_numbers(entry["dims_mm"], source, f"{name}.dims_mm", shape.dims, shape.optional_dims)
    model = _positive_numbers(entry.get("model_mm", {}), source, f"{name}.model_mm", shape.model)
    return ObjectSpec(name=name, reference_name=entry["reference_name"], shape=entry["shape"],
                      category=entry["category"], mass_g=float(mass), dims_mm=dims, model_mm=model,
                      dims_estimate=entry.get("dims_estimate", False),
                      mass_estimate=entry.get("mass_estimate", False), source=entry["source"])


def parse_library(text: str, source: str = LIBRARY_FILE, check_geometry: bool = True) -> dict[str, ObjectSpec]:
    """Parse and validate library TOML; errors name `source` and the offending field.

    With `check_geometry` every entry is also built once, which checks consistency between
    fields (e.g. the hole smaller than the disc); building raises the same errors lazily.
    """
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ObjectLibraryError(f"{source}: not valid TOML: {error}") from None
    if not document:
        raise ObjectLibraryError(f"{source}: defines no objects")
    specs = {name: _parse_entry(name, entry, source) for name, entry in document.items()}
    if check_geometry:
        for spec in specs.values():
            _build_geometry(spec, source)
    return specs


@functools.lru_cache(maxsize=1)
def _library_specs() -> dict[str, ObjectSpec]:
    text = importlib.resources.files("pregrasp.world").joinpath("data/objects.toml").read_text(encoding="utf-8")
    return parse_library(text, LIBRARY_FILE, check_geometry=False)


def library_names() -> tuple[str, ...]:
    """Names of the built-in objects, in paper Table 1 order."""
    return tuple(_library_specs())


def library_spec(name: str) -> ObjectSpec:
    """The data-file entry of a library object (dimensions, mass, category, source)."""
    return _library_specs()[_canonical_name(name)]


# --------------------------------------------------------------------------------------------
# Builders: mesh + convex parts (None: the mesh is convex) from a spec, in metres

Geometry = tuple[trimesh.Trimesh, tuple[trimesh.Trimesh, ...] | None]


def _mm(values: Mapping[str, float]) -> dict[str, float]:
    return {key: value / 1000.0 for key, value in values.items()}


def _require(condition: bool, source: str, where: str, message: str) -> None:
    if not condition:
        raise _fail(source, where, message)


def _build_box(spec: ObjectSpec, source: str) -> Geometry:
    d = _mm(spec.dims_mm)
    return trimesh.creation.box(extents=(d["x"], d["y"], d["z"])), None


def _build_rounded_box(spec: ObjectSpec, source: str) -> Geometry:
    d = _mm(spec.dims_mm)
    _require(2 * d["corner_radius"] <= min(d["x"], d["y"]), source, f"{spec.name}.dims_mm.corner_radius",
             "must be at most half the smaller of x and y")
    ring = primitives.rounded_rect_ring(d["x"] / 2, d["y"] / 2, d["corner_radius"], OUTLINE_CHORD_ERROR_M)
    return primitives.prism_hull(ring, d["z"]), None


def _build_disc_with_hole(spec: ObjectSpec, source: str) -> Geometry:
    """An annulus (CD, ECMA-130) and its ring sectors, each convex with inner chord error < 0.5 mm."""
    d = _mm(spec.dims_mm)
    _require(d["hole_diameter"] < d["diameter"], source, f"{spec.name}.dims_mm.hole_diameter",
             "must be smaller than diameter")
    inner, outer = d["hole_diameter"] / 2, d["diameter"] / 2
    count = primitives.sectors_for_chord_error(inner, CHORD_ERROR_M)
    mesh = primitives.annulus(inner, outer, d["thickness"])
    return mesh, primitives.annulus_sectors(inner, outer, d["thickness"], count)


def _key_outline(d: Mapping[str, float], m: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Counter-clockwise key outline (head, then blade) and the head and blade polygons, x from 0."""
    length, half_width = d["x"], d["y"] / 2
    head, blade_half, tip_half = m["head_length"], m["blade_width"] / 2, m["tip_width"] / 2
    shoulder = length - m["tip_length"]
    blade = np.array([[head, -blade_half], [shoulder, -blade_half], [length, -tip_half], [length, tip_half],
                      [shoulder, blade_half], [head, blade_half]])
    head_ring = primitives.rounded_rect_ring(head / 2, half_width, m["head_corner_radius"], OUTLINE_CHORD_ERROR_M)
    head_ring = head_ring + np.array([head / 2, 0.0])
    # the head ring starts at its right edge's top end; walk it from there round to the bottom end
    outline = np.vstack((blade, head_ring))
    return outline, head_ring, blade


def _build_key(spec: ObjectSpec, source: str) -> Geometry:
    """A flat pin-tumbler key: a rounded head and a narrower blade with a chamfered tip."""
    d, m = _mm(spec.dims_mm), _mm(spec.model_mm)
    where = f"{spec.name}.model_mm"
    _require(m["head_length"] + m["tip_length"] < d["x"], source, where, "head_length + tip_length must be < x")
    _require(m["tip_width"] <= m["blade_width"] < d["y"], source, where, "need tip_width <= blade_width < y")
    _require(m["head_corner_radius"] < min(m["head_length"] / 2, (d["y"] - m["blade_width"]) / 2), source,
             f"{where}.head_corner_radius", "must fit beside the blade and within the head")
    outline, head_ring, blade = _key_outline(d, m)
    centre = (m["head_length"] / 2, 0.0)
    mesh = primitives.extrude_star(outline, centre, d["z"])
    parts = (primitives.prism_hull(head_ring, d["z"]), primitives.prism_hull(blade, d["z"]))
    return mesh, parts


def _build_cylinder(spec: ObjectSpec, source: str) -> Geometry:
    d = _mm(spec.dims_mm)
    ring = primitives.circle_ring(d["diameter"] / 2)
    return primitives.loft([(0.0, ring), (d["height"], ring)]), None


def _build_frustum(spec: ObjectSpec, source: str) -> Geometry:
    """A truncated cone standing on its bottom face (plant pot)."""
    d = _mm(spec.dims_mm)
    stations = [(0.0, primitives.circle_ring(d["bottom_diameter"] / 2)),
                (d["height"], primitives.circle_ring(d["top_diameter"] / 2))]
    return primitives.loft(stations), None


def _build_bat(spec: ObjectSpec, source: str) -> Geometry:
    """A bat lying on its side, long axis along x: handle (-x), taper, barrel (+x)."""
    d, m = _mm(spec.dims_mm), _mm(spec.model_mm)
    length, handle, taper = d["typical_length"], m["handle_length"], m["taper_length"]
    _require(handle + taper < length, source, f"{spec.name}.model_mm",
             "handle_length + taper_length must be < typical_length")
    _require(d["handle_diameter"] < d["diameter_max"], source, f"{spec.name}.dims_mm.handle_diameter",
             "must be smaller than diameter_max")
    thin, thick = primitives.circle_ring(d["handle_diameter"] / 2), primitives.circle_ring(d["diameter_max"] / 2)
    stations = [(0.0, thin), (handle, thin), (handle + taper, thick), (length, thick)]
    return _lay_along_x(primitives.loft(stations), primitives.loft_convex_parts(stations))


def _lay_along_x(mesh: trimesh.Trimesh, parts: tuple[trimesh.Trimesh, ...]) -> Geometry:
    """Rotate a loft built along z so that its axis runs along +x (rotation +90 deg about y)."""
    rotation = trimesh.transformations.rotation_matrix(math.pi / 2, (0.0, 1.0, 0.0))
    mesh.apply_transform(rotation)
    for part in parts:
        part.apply_transform(rotation)
    return mesh, parts


def _build_jug(spec: ObjectSpec, source: str) -> Geometry:
    """A water jug: rounded-square bottom half (paper section 7.2), round top, shoulder and neck."""
    d, m = _mm(spec.dims_mm), _mm(spec.model_mm)
    heights = [m["square_top"], m["round_bottom"], m["shoulder_bottom"], m["neck_bottom"], d["z"]]
    _require(all(a < b for a, b in zip(heights, heights[1:])), source, f"{spec.name}.model_mm",
             "need square_top < round_bottom < shoulder_bottom < neck_bottom < z")
    _require(2 * m["corner_radius"] <= min(d["x"], d["y"]) and m["neck_diameter"] < min(d["x"], d["y"]),
             source, f"{spec.name}.model_mm", "corner_radius and neck_diameter must fit in x and y")
    sections = 4 * primitives.CIRCLE_SECTIONS
    square = primitives.polar_rounded_rect_ring(d["x"] / 2, d["y"] / 2, m["corner_radius"], sections)
    body = primitives.circle_ring(min(d["x"], d["y"]) / 2, sections)
    neck = primitives.circle_ring(m["neck_diameter"] / 2, sections)
    stations = [(0.0, square), (m["square_top"], square), (m["round_bottom"], body), (m["shoulder_bottom"], body),
                (m["neck_bottom"], neck), (d["z"], neck)]
    return primitives.loft(stations), primitives.loft_convex_parts(stations)


_BUILDERS: dict[str, Callable[[ObjectSpec, str], Geometry]] = {
    "box": _build_box,
    "rounded_box": _build_rounded_box,
    "disc_with_hole": _build_disc_with_hole,
    "key": _build_key,
    "cylinder": _build_cylinder,
    "frustum": _build_frustum,
    "bat": _build_bat,
    "jug": _build_jug,
}


def _build_geometry(spec: ObjectSpec, source: str) -> Geometry:
    return _BUILDERS[spec.shape](spec, source)


def _recentred_model(name: str, mesh: trimesh.Trimesh, parts: tuple[trimesh.Trimesh, ...], mass: float,
                     category: str | None) -> ObjectModel:
    """Move mesh and parts so the bounding-box centre is the origin, freeze them, wrap them."""
    offset = -mesh.bounds.mean(axis=0)
    moved = [mesh.copy(), *(part.copy() for part in parts)]
    for item in moved:
        item.apply_translation(offset)
    frozen = [freeze(item) for item in moved]
    return ObjectModel(name=name, mesh=frozen[0], mass=mass, convex_parts=tuple(frozen[1:]), category=category)


# --------------------------------------------------------------------------------------------
# Library objects


def _normalise(name: str) -> str:
    return re.sub(r"[\s\-.]+", "_", name.strip().lower())


def _aliases() -> dict[str, str]:
    """Canonical names, plus the reference's human names (e.g. '15-cm ruler'), to canonical names."""
    aliases = {_normalise(spec.reference_name): key for key, spec in _library_specs().items()}
    aliases.update({key: key for key in _library_specs()})
    return aliases


def _canonical_name(name: str) -> str:
    canonical = _aliases().get(_normalise(name)) if isinstance(name, str) else None
    if canonical is None:
        known = library_names()
        close = difflib.get_close_matches(_normalise(str(name)), known, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise UnknownObjectError(
            f"unknown object {name!r}: {hint}known objects are {', '.join(known)} (or give --mesh FILE --mass KG)")
    return canonical


@functools.lru_cache(maxsize=None)
def _build_library_object(name: str) -> ObjectModel:
    spec = _library_specs()[name]
    mesh, parts = _build_geometry(spec, LIBRARY_FILE)
    if parts is None:
        parts = (mesh.convex_hull,)
    return _recentred_model(name, mesh, parts, spec.mass_kg, spec.category)


def load_library_object(name: str) -> ObjectModel:
    """A built-in object by name (e.g. 'cd'; case, spaces and the reference's names accepted).

    Cached: repeated loads return the same frozen instance. Raises `UnknownObjectError`.
    """
    return _build_library_object(_canonical_name(name))


# --------------------------------------------------------------------------------------------
# User meshes


def _check_mass(mass: Any) -> float:
    """Mass in kg as a positive finite float, else `PregraspInputError` naming --mass."""
    if isinstance(mass, bool) or not isinstance(mass, numbers.Real):
        raise PregraspInputError(f"--mass must be a number of kilograms, got {mass!r}: give e.g. --mass 0.25")
    value = float(mass)
    if not math.isfinite(value) or value <= 0.0:
        raise PregraspInputError(f"--mass must be a positive, finite number of kilograms, got {mass!r}: "
                                 "give the object's mass, e.g. --mass 0.25")
    return value


def _unit_scale(units: Any, path: Path) -> float:
    if units not in UNITS:
        raise MeshError(f"unknown --units {units!r} for mesh file '{path}': use one of {', '.join(UNITS)}")
    return UNITS[units]


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return text[:160]


def _read_mesh(path: Path) -> trimesh.Trimesh:
    """Read a mesh file into one Trimesh (scenes merged), or raise `MeshError` naming the file."""
    if not path.exists():
        raise MeshError(f"mesh file '{path}' does not exist: check the path given to --mesh")
    if not path.is_file():
        raise MeshError(f"mesh file '{path}' is not a file: give a mesh file (STL, OBJ or PLY) to --mesh")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"mesh file '{path}' has unsupported type '{path.suffix}': give an STL, OBJ or PLY file")
    if path.stat().st_size == 0:
        raise MeshError(f"mesh file '{path}' is empty (0 bytes): export the mesh again")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as error:  # trimesh raises many types for corrupt files
        reason = "" if isinstance(error, ImportError) else f" ({_one_line(error)})"
        raise MeshError(f"mesh file '{path}' is not a valid {path.suffix[1:].upper()} file{reason}: "
                        "re-export it as STL, OBJ or PLY") from None
    if path.suffix.lower() == ".stl" and isinstance(loaded, trimesh.Trimesh) and len(loaded.vertices) == 0:
        # an STL holds only triangles: nothing read is a corrupt file (trimesh with charset_normalizer installed reads it so)
        raise MeshError(f"mesh file '{path}' is not a valid {path.suffix[1:].upper()} file (nothing could be read from it): "
                        "re-export it as STL, OBJ or PLY")
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"mesh file '{path}' has no triangles: export a surface mesh with faces, not only points")
    vertices, faces = np.asarray(loaded.vertices, dtype=float), np.asarray(loaded.faces)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"mesh file '{path}' has faces that index missing vertices: repair or re-export the mesh")
    if not np.isfinite(vertices).all():
        raise MeshError(f"mesh file '{path}' has NaN or infinite vertex coordinates: repair or re-export the mesh")
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _clean(mesh: trimesh.Trimesh, path: Path) -> trimesh.Trimesh:
    """Merge duplicate vertices, drop degenerate and duplicate faces, orient a closed mesh outward."""
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise MeshError(f"mesh file '{path}' has only degenerate (zero-area) triangles: repair or re-export the mesh")
    if mesh.is_watertight:
        mesh.fix_normals()
    return mesh


def _check_size(mesh: trimesh.Trimesh, path: Path, units: str) -> None:
    """Reject implausible sizes, which almost always mean the wrong --units."""
    extents = mesh.extents
    largest, smallest = float(extents.max()), float(extents.min())
    if largest > MAX_EXTENT_M:
        fix = "try --units mm" if units != "mm" else "check the model's scale"
        raise MeshError(f"mesh file '{path}' is {largest:.4g} m across with --units {units}, over {MAX_EXTENT_M:g} m, "
                        f"which suggests wrong units: {fix}")
    if largest < MIN_EXTENT_M:
        fix = "try --units m" if units != "m" else "check the model's scale"
        raise MeshError(f"mesh file '{path}' is only {largest * 1000:.4g} mm across with --units {units}, under "
                        f"{MIN_EXTENT_M * 1000:g} mm, which suggests wrong units: {fix}")
    if smallest < MIN_THICKNESS_M:
        raise MeshError(f"mesh file '{path}' is flat (no thickness along one axis): "
                        "a solid object needs thickness; give it some in the modeller")


def _coacd_parts(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, ...]:
    """Approximate convex decomposition with CoACD (fixed seed, at most COACD_MAX_PARTS parts)."""
    import coacd

    coacd.set_log_level("error")
    result = coacd.run_coacd(coacd.Mesh(np.array(mesh.vertices), np.array(mesh.faces)), threshold=COACD_THRESHOLD,
                             max_convex_hull=COACD_MAX_PARTS, seed=COACD_SEED)
    parts = []
    for vertices, _faces in result:
        if len(vertices) >= 4:
            hull = primitives.convex_hull(np.asarray(vertices))
            if hull.volume > 0.0:
                parts.append(hull)
    if not parts:
        raise RuntimeError("CoACD returned no parts")
    return tuple(parts)


def _user_convex_parts(mesh: trimesh.Trimesh, path: Path) -> tuple[trimesh.Trimesh, ...]:
    """One hull for convex or open meshes; otherwise CoACD, falling back to the hull on failure."""
    try:
        hull = mesh.convex_hull
    except Exception as error:
        raise MeshError(f"mesh file '{path}' has no convex hull ({_one_line(error)}): "
                        "check that it is a solid with thickness") from None
    if not mesh.is_watertight or mesh.volume <= 0.0:
        log.warning("mesh file '%s' is not closed; its collision geometry is its convex hull", path)
        return (hull,)
    if mesh.volume >= (1.0 - CONVEX_REL_TOL) * hull.volume:
        return (hull,)
    try:
        return _coacd_parts(mesh)
    except Exception as error:
        log.warning("convex decomposition of mesh file '%s' failed (%s); using its convex hull", path, _one_line(error))
        return (hull,)


def load_mesh_object(path: str | Path, mass: float, units: str = "m", name: str | None = None) -> ObjectModel:
    """A user mesh (STL, OBJ, PLY) as an object: converted to metres, recentred on its bounding box.

    The mesh's own z is taken as the upright axis. Raises `MeshError` for bad files or sizes
    and `PregraspInputError` for a bad mass; both messages name the input and the fix.
    """
    path = Path(path)
    mass_kg = _check_mass(mass)
    scale = _unit_scale(units, path)
    mesh = _read_mesh(path)
    mesh.apply_scale(scale)
    mesh = _clean(mesh, path)
    _check_size(mesh, path, units)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    parts = _user_convex_parts(mesh, path)
    return _recentred_model(name or path.stem, mesh, parts, mass_kg, category=None)


# --------------------------------------------------------------------------------------------
# Command-line helpers


def resolve_object(name: str | None, mesh: str | None, mass: float | None, units: str = "m") -> ObjectModel:
    """The object a command names: exactly one of a library `name` or a `mesh` file with its `mass`."""
    if name is not None and mesh is not None:
        raise PregraspInputError(f"give either an object name or --mesh, not both (got {name!r} and --mesh {mesh})")
    if name is not None:
        if mass is not None:
            raise PregraspInputError(f"--mass is only for --mesh files; library object {name!r} has its own mass")
        return load_library_object(name)
    if mesh is None:
        raise PregraspInputError(f"no object given: name one of {', '.join(library_names())}, "
                                 "or give --mesh FILE --mass KG")
    if mass is None:
        raise PregraspInputError(f"--mesh {mesh} needs --mass KG (the object's mass in kilograms)")
    return load_mesh_object(mesh, mass, units=units)


def add_object_arguments(parser: argparse.ArgumentParser) -> None:
    """Add `OBJECT` (optional positional) and `--mesh F --mass KG --units m|mm|cm` to a command."""
    parser.add_argument("object", nargs="?", metavar="OBJECT",
                        help="a built-in object (see 'pregrasp objects'), e.g. cd")
    parser.add_argument("--mesh", metavar="F", help="a mesh file (STL, OBJ or PLY) instead of a built-in object")
    parser.add_argument("--mass", metavar="KG", type=float, help="mass of the --mesh object in kilograms")
    parser.add_argument("--units", choices=tuple(UNITS), default="m", help="length unit of the --mesh file (default m)")


def object_from_args(args: argparse.Namespace) -> ObjectModel:
    """`resolve_object` on the arguments added by `add_object_arguments`."""
    return resolve_object(args.object, args.mesh, args.mass, args.units)

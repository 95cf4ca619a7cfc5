"""Adapter to the object library `pregrasp.world.objects`, imported lazily.

The classifier's training examples and the `classify` command's OBJECT argument come from the
library (`load_library_object`, `resolve_object`, `add_object_arguments`). When the module is
not part of this checkout, `--mesh FILE --mass KG` still works through a minimal mesh reader
(`_read_mesh`: trimesh, unit scaling, bounding-box centring) and library names are refused.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
from types import ModuleType
from typing import TYPE_CHECKING, Iterable

from pregrasp.errors import MeshError, PregraspInputError, UnknownObjectError

if TYPE_CHECKING:  # heavy imports happen on use, not when the command line is built
    import trimesh

    from pregrasp.classify.training import TrainingExample

_MODULE = "pregrasp.world.objects"
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def objects_module() -> ModuleType | None:
    """`pregrasp.world.objects`, or None when this checkout does not have it."""
    try:
        if importlib.util.find_spec(_MODULE) is None:
            return None
    except ModuleNotFoundError:
        return None
    return importlib.import_module(_MODULE)


def require_objects() -> ModuleType:
    module = objects_module()
    if module is None:
        raise PregraspInputError(
            f"the object library ({_MODULE}) is not available in this checkout; "
            "give a mesh with --mesh FILE --mass KG instead"
        )
    return module


def library_object(name: str) -> tuple["trimesh.Trimesh", float]:
    """Mesh (object frame) and mass of a library object."""
    obj = require_objects().load_library_object(name)
    return obj.mesh, float(obj.mass)


def training_examples(examples: Iterable[tuple[str, str]]) -> list["TrainingExample"]:
    """Features of the (object name, category) pairs, computed from the library's meshes."""
    from pregrasp.classify.features import compute_features
    from pregrasp.classify.training import TrainingExample

    out = []
    for name, category in examples:
        mesh, mass = library_object(name)
        out.append(TrainingExample(name=name, category=category, features=compute_features(mesh, mass, name)))
    return out


def add_object_arguments(parser: argparse.ArgumentParser) -> None:
    """OBJECT | --mesh FILE --mass KG [--units U], from the library when it exists."""
    module = objects_module()
    if module is not None:
        module.add_object_arguments(parser)
        return
    parser.add_argument("object", nargs="?", metavar="OBJECT", help="name of a library object")
    parser.add_argument("--mesh", metavar="FILE", help="mesh file (STL, OBJ, PLY, ...) in the object frame, z up")
    parser.add_argument("--mass", type=float, metavar="KG", help="mass of the mesh object in kg")
    parser.add_argument("--units", default="m", choices=sorted(_UNITS), help="length unit of the mesh file (default m)")


def resolve(args: argparse.Namespace) -> tuple[str, "trimesh.Trimesh", float]:
    """(name, mesh, mass) for the command-line object arguments."""
    name, mesh_path = getattr(args, "object", None), getattr(args, "mesh", None)
    mass, units = getattr(args, "mass", None), getattr(args, "units", "m")
    module = objects_module()
    if module is not None:
        obj = module.resolve_object(name, mesh_path, mass, units)
        return obj.name, obj.mesh, float(obj.mass)
    if name and mesh_path:
        raise PregraspInputError("give either OBJECT or --mesh FILE, not both")
    if name:
        raise UnknownObjectError(
            f"object {name!r}: the object library ({_MODULE}) is not available in this checkout; "
            "give a mesh with --mesh FILE --mass KG"
        )
    if not mesh_path:
        raise PregraspInputError("no object: give OBJECT or --mesh FILE --mass KG")
    if mass is None:
        raise PregraspInputError(f"--mesh {mesh_path} needs its mass: add --mass KG")
    return str(mesh_path), _read_mesh(mesh_path, units), float(mass)


def _read_mesh(path: str, units: str) -> "trimesh.Trimesh":
    import numpy as np
    import trimesh

    if units not in _UNITS:
        raise PregraspInputError(f"unknown units {units!r} (known: {', '.join(sorted(_UNITS))})")
    try:
        loaded = trimesh.load(path, force="mesh")
    except FileNotFoundError:
        raise MeshError(f"mesh file {path} not found") from None
    except Exception as error:  # trimesh raises many types for corrupt files
        raise MeshError(f"mesh file {path} cannot be read: {error}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"mesh file {path} has no triangles")
    mesh = loaded.copy()
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"mesh file {path} has NaN or infinite vertex coordinates")
    mesh.apply_scale(_UNITS[units])
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2)
    return mesh

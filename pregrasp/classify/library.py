"""The classifier's view of the object library (`pregrasp.world.objects`): training examples."""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

if TYPE_CHECKING:  # heavy imports happen on use, not when the command line is built
    import trimesh

    from pregrasp.classify.training import TrainingExample


def library_object(name: str) -> tuple["trimesh.Trimesh", float]:
    """Mesh (object frame) and mass of a library object."""
    from pregrasp.world.objects import load_library_object

    obj = load_library_object(name)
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

"""Object classification (§5.1, Fig. 2(1)): mesh + mass -> category, with probabilities.

`classify` computes the features (`features.compute_features`) and runs the shipped MLP
(`model.ClassifierWeights`, numpy only). The category names are those of the template
database (`flat`, `light_box`, `heavy_box`, `cylinder`); to get the templates for a result use
`TemplateDatabase.category_for`, which also applies the §7 variants.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import trimesh

from pregrasp.classify.features import ObjectFeatures, compute_features
from pregrasp.classify.model import ClassifierWeights, default_model_path, load_weights


@dataclass(frozen=True)
class Classification:
    """The category with the highest probability, all probabilities, and the features used."""

    category: str
    probabilities: Mapping[str, float]
    features: ObjectFeatures

    def as_dict(self) -> dict:
        return {
            "category": self.category,
            "probabilities": {k: float(v) for k, v in self.probabilities.items()},
            "features": self.features.as_dict(),
        }


@functools.lru_cache(maxsize=4)
def _cached_weights(path: str, mtime_ns: int) -> ClassifierWeights:
    return load_weights(path)


def shipped_weights() -> ClassifierWeights:
    """The package's classifier (re-read when the file changes)."""
    path = default_model_path()
    try:
        stamp = path.stat().st_mtime_ns
    except FileNotFoundError:
        return load_weights(None)  # raises the "not found" error
    return _cached_weights(str(path), stamp)


def classify_features(features: ObjectFeatures, weights: ClassifierWeights | None = None) -> Classification:
    """Classify precomputed features."""
    weights = weights or shipped_weights()
    p = weights.predict_proba(features.as_array())[0]
    best = int(np.argmax(p))
    return Classification(
        category=weights.classes[best],
        probabilities={c: float(v) for c, v in zip(weights.classes, p)},
        features=features,
    )


def category_evidence(probabilities: Mapping[str, float], assignment: Mapping[str, str]) -> dict[str, float]:
    """The classifier's evidence for each database category: P(c) = Σ_{k : a(k) = c} p_k, the
    probabilities of the classes k that the database's assignment a (`TemplateDatabase.assignment`:
    the identity, the §7.2 swap, or all classes to one) maps to c; a class it does not name maps to
    itself. Ordered most probable first (ties in the order of `probabilities`)."""
    evidence: dict[str, float] = {}
    for name, p in probabilities.items():
        category = assignment.get(name, name)
        evidence[category] = evidence.get(category, 0.0) + float(p)
    return dict(sorted(evidence.items(), key=lambda kv: -kv[1]))


def classify(
    mesh: trimesh.Trimesh,
    mass: float,
    weights: ClassifierWeights | str | Path | None = None,
    name: str = "mesh",
) -> Classification:
    """Category of an object given its mesh (object frame, metres, z upright) and mass (kg).

    `weights` is a loaded model, a path to a model file, or None for the shipped one.
    """
    if isinstance(weights, (str, Path)):
        weights = load_weights(weights)
    return classify_features(compute_features(mesh, mass, name), weights)

"""Object classification (paper §5.1): features from the mesh and weight, an MLP over them."""

from pregrasp.classify.classifier import Classification, classify, classify_features, shipped_weights
from pregrasp.classify.features import FEATURE_NAMES, ObjectFeatures, compute_features

__all__ = [
    "Classification",
    "FEATURE_NAMES",
    "ObjectFeatures",
    "classify",
    "classify_features",
    "compute_features",
    "shipped_weights",
]

"""Object classification (paper §5.1): features from the mesh and weight, an MLP over them.

Names are imported on first use, so that `import pregrasp.classify.<module>` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Classification": "pregrasp.classify.classifier",
    "category_evidence": "pregrasp.classify.classifier",
    "classify": "pregrasp.classify.classifier",
    "classify_features": "pregrasp.classify.classifier",
    "shipped_weights": "pregrasp.classify.classifier",
    "FEATURE_NAMES": "pregrasp.classify.features",
    "ObjectFeatures": "pregrasp.classify.features",
    "compute_features": "pregrasp.classify.features",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pregrasp.classify' has no attribute {name!r}")

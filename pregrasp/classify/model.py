"""The category classifier's weights as data (JSON), and its forward pass in numpy (§5.1).

A model file holds a multilayer perceptron trained with scikit-learn (`training.py`): the
feature names and their input transforms, the StandardScaler statistics, the layer weights and
biases, the hidden activation and the class names. It is read with `json` and checked field by
field; no pickle, and no scikit-learn object is needed to classify.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pregrasp.classify.features import FEATURE_NAMES
from pregrasp.errors import ClassifierModelError

MODEL_FORMAT = "pregrasp-mlp-classifier"
MODEL_VERSION = 1
#: Input transforms: `log` (natural log, for lengths and mass) or `identity`.
TRANSFORMS = ("log", "identity")
ACTIVATIONS = ("relu", "tanh", "logistic", "identity")


def default_model_path() -> Path:
    """The classifier shipped with the package (written by `pregrasp templates train-classifier`)."""
    return Path(__file__).resolve().parent / "data" / "classifier.json"


@dataclass(frozen=True)
class ClassifierWeights:
    """An MLP: x -> transform -> (x - mean) / scale -> hidden layers -> softmax over `classes`."""

    feature_names: tuple[str, ...]
    transforms: tuple[str, ...]
    scaler_mean: np.ndarray
    scaler_scale: np.ndarray
    coefs: tuple[np.ndarray, ...]
    intercepts: tuple[np.ndarray, ...]
    activation: str
    classes: tuple[str, ...]
    training: Mapping[str, Any] = field(default_factory=dict)

    def transform(self, features: np.ndarray) -> np.ndarray:
        """Scaled network input for raw feature rows (n, n_features)."""
        x = np.array(features, dtype=float, copy=True)
        for k, kind in enumerate(self.transforms):
            if kind == "log":
                x[..., k] = np.log(x[..., k])
        return (x - self.scaler_mean) / self.scaler_scale

    def predict_proba(self, features: np.ndarray) -> np.ndarray:
        """Class probabilities (n, n_classes) for raw feature rows (n, n_features)."""
        h = self.transform(np.atleast_2d(features))
        last = len(self.coefs) - 1
        for k, (w, b) in enumerate(zip(self.coefs, self.intercepts)):
            h = h @ w + b
            if k < last:
                h = _activate(h, self.activation)
        if h.shape[1] == 1:  # scikit-learn's binary case: one logistic output for classes[1]
            p = 1.0 / (1.0 + np.exp(-h))
            return np.hstack([1.0 - p, p])
        h = h - h.max(axis=1, keepdims=True)
        e = np.exp(h)
        return e / e.sum(axis=1, keepdims=True)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "feature_names": list(self.feature_names),
            "transforms": list(self.transforms),
            "scaler_mean": self.scaler_mean.tolist(),
            "scaler_scale": self.scaler_scale.tolist(),
            "activation": self.activation,
            "classes": list(self.classes),
            "coefs": [w.tolist() for w in self.coefs],
            "intercepts": [b.tolist() for b in self.intercepts],
            "training": dict(self.training),
        }


def _activate(h: np.ndarray, kind: str) -> np.ndarray:
    if kind == "relu":
        return np.maximum(h, 0.0)
    if kind == "tanh":
        return np.tanh(h)
    if kind == "logistic":
        return 1.0 / (1.0 + np.exp(-h))
    return h


class _Reader:
    """Field-by-field checks with messages `FILE: FIELD: problem`."""

    def __init__(self, source: str, data: Mapping[str, Any]):
        self.source, self.data = source, data

    def fail(self, fieldname: str, problem: str) -> ClassifierModelError:
        return ClassifierModelError(
            f"{self.source}: {fieldname}: {problem}; retrain it with `pregrasp templates train-classifier`"
        )

    def get(self, key: str) -> Any:
        if key not in self.data:
            raise self.fail(key, "missing field")
        return self.data[key]

    def strings(self, key: str) -> tuple[str, ...]:
        value = self.get(key)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.fail(key, "must be a non-empty list of strings")
        return tuple(value)

    def array(self, fieldname: str, value: Any, ndim: int) -> np.ndarray:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(fieldname, f"must be a {ndim}-D array of numbers") from None
        if arr.ndim != ndim or arr.size == 0:
            raise self.fail(fieldname, f"must be a {ndim}-D array of numbers, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(fieldname, "contains NaN or infinite values")
        return arr


def weights_from_json(data: Any, source: str = "classifier.json") -> ClassifierWeights:
    """Check a parsed model file and build the weights; `ClassifierModelError` names the field."""
    if not isinstance(data, dict):
        raise ClassifierModelError(f"{source}: not a classifier model (expected a JSON object)")
    r = _Reader(source, data)
    if data.get("format") != MODEL_FORMAT:
        raise r.fail("format", f"expected {MODEL_FORMAT!r}, got {data.get('format')!r}")
    if data.get("version") != MODEL_VERSION:
        raise r.fail("version", f"expected {MODEL_VERSION}, got {data.get('version')!r}")
    known = {"format", "version", "feature_names", "transforms", "scaler_mean", "scaler_scale",
             "activation", "classes", "coefs", "intercepts", "training"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise r.fail(unknown[0], f"unknown field (known: {', '.join(sorted(known))})")
    names = r.strings("feature_names")
    if names != FEATURE_NAMES:
        raise r.fail(
            "feature_names",
            f"the model takes {len(names)} features ({', '.join(names)}) but pregrasp computes "
            f"{len(FEATURE_NAMES)} ({', '.join(FEATURE_NAMES)})",
        )
    n = len(names)
    transforms = r.strings("transforms")
    if len(transforms) != n:
        raise r.fail("transforms", f"has {len(transforms)} entries for {n} features")
    for t in transforms:
        if t not in TRANSFORMS:
            raise r.fail("transforms", f"unknown transform {t!r} (known: {', '.join(TRANSFORMS)})")
    mean = r.array("scaler_mean", r.get("scaler_mean"), 1)
    scale = r.array("scaler_scale", r.get("scaler_scale"), 1)
    for key, arr in (("scaler_mean", mean), ("scaler_scale", scale)):
        if arr.shape != (n,):
            raise r.fail(key, f"has {arr.shape[0]} entries for {n} features")
    if np.any(scale <= 0):
        raise r.fail("scaler_scale", "must be positive")
    activation = r.get("activation")
    if activation not in ACTIVATIONS:
        raise r.fail("activation", f"unknown activation {activation!r} (known: {', '.join(ACTIVATIONS)})")
    classes = r.strings("classes")
    if len(set(classes)) != len(classes) or len(classes) < 2:
        raise r.fail("classes", "must name at least two distinct categories")
    raw_coefs, raw_intercepts = r.get("coefs"), r.get("intercepts")
    if not isinstance(raw_coefs, list) or not raw_coefs:
        raise r.fail("coefs", "must be a non-empty list of weight matrices")
    if not isinstance(raw_intercepts, list) or len(raw_intercepts) != len(raw_coefs):
        raise r.fail("intercepts", f"must list one bias vector per layer ({len(raw_coefs)})")
    coefs, intercepts = [], []
    width = n
    for k, (w_raw, b_raw) in enumerate(zip(raw_coefs, raw_intercepts)):
        w = r.array(f"coefs[{k}]", w_raw, 2)
        b = r.array(f"intercepts[{k}]", b_raw, 1)
        if w.shape[0] != width:
            what = f"{n} features" if k == 0 else f"{width} units of layer {k - 1}"
            raise r.fail(f"coefs[{k}]", f"has {w.shape[0]} input rows but receives {what}")
        if b.shape != (w.shape[1],):
            raise r.fail(f"intercepts[{k}]", f"has {b.shape[0]} entries for {w.shape[1]} units")
        coefs.append(w)
        intercepts.append(b)
        width = w.shape[1]
    outputs = len(classes) if len(classes) > 2 else 1
    if width != outputs:
        raise r.fail(f"coefs[{len(coefs) - 1}]", f"has {width} outputs for {len(classes)} classes")
    training = data.get("training", {})
    if not isinstance(training, dict):
        raise r.fail("training", "must be an object")
    return ClassifierWeights(
        feature_names=names,
        transforms=transforms,
        scaler_mean=mean,
        scaler_scale=scale,
        coefs=tuple(coefs),
        intercepts=tuple(intercepts),
        activation=activation,
        classes=classes,
        training=training,
    )


def load_weights(path: str | Path | None = None) -> ClassifierWeights:
    """Read and check a model file (default: the shipped one)."""
    target = Path(path) if path is not None else default_model_path()
    try:
        text = target.read_text(encoding="utf-8")
    except FileNotFoundError:
        hint = " (build it with `pregrasp templates train-classifier`)" if path is None else ""
        raise ClassifierModelError(f"classifier model {target} not found{hint}") from None
    except OSError as error:
        raise ClassifierModelError(f"classifier model {target} cannot be read: {error.strerror}") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as error:
        raise ClassifierModelError(f"{target.name}: not valid JSON ({error})") from None
    return weights_from_json(data, source=target.name)


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def dumps(weights: ClassifierWeights) -> str:
    """The model as JSON text (deterministic: same weights give the same bytes)."""
    payload = weights.to_json()
    _check_finite(payload)
    return json.dumps(payload, indent=1, sort_keys=False, allow_nan=False) + "\n"


def _check_finite(value: Any) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ClassifierModelError("training produced non-finite weights")
    if isinstance(value, dict):
        for v in value.values():
            _check_finite(v)
    elif isinstance(value, list):
        for v in value:
            _check_finite(v)

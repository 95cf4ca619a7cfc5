"""Offline training of the category classifier (§5.1): an MLP from two examples per category.

The paper trained a multilayer network "offline with two manually-selected object examples for
every object category". Eight points do not define a classifier by themselves, so each example
stands for a cloud of plausible objects of its kind: a *noise model* in network-input units
(natural log of length, width, height and mass; curvature as it is). Per category and feature
it gives a split-normal spread — one standard deviation below the example's value, another
above it — saying how much that feature varies within the category (`DEFAULT_NOISE`):

* what is characteristic varies little, and only on the side where the category ends: flat
  objects are thin (height may shrink freely, grow little); light boxes are narrow across the
  footprint, so the hand spans them (width may shrink freely, grow little); heavy boxes are
  wide; boxes have flat sides (curvature near 0, up to about 0.3 for rounded vertical edges),
  cylinders round ones (curvature near 1, down to about 0.3 for a rounded-square jug);
* what is incidental varies a lot: the outline of a flat object (a card, a disc, a key: its
  curvature is uniform on [0, 1]), the length and height of a box, the mass of anything (an
  empty or a full container).

Training samples (seeded) are the examples, noisy variants drawn from the model (`augment`),
and a broad cover of plausible objects (`cover_samples`, log-uniform lengths from 0.1 mm to
2 m and masses from 1 g to 50 kg). Every sample is labelled with its category posterior under
the noise model (`posterior`, equal priors), given to scikit-learn's `MLPClassifier` as one
weighted row per category (soft targets). So the network learns the noise model's decision
everywhere in the cover, not only near the eight examples, and does not hinge on its random
initialisation. Features are standardised (StandardScaler, statistics stored with the weights).

Training is deterministic: `numpy.random.default_rng(seed)` for the samples, L-BFGS with
`random_state=seed` for the network; the same examples give the same weights on one platform.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Mapping, Sequence, Union

import numpy as np

from pregrasp.classify.features import FEATURE_NAMES, ObjectFeatures
from pregrasp.classify.model import ClassifierWeights
from pregrasp.errors import PregraspInputError

#: Input transform per feature (see model.py): lengths and mass on a log scale.
FEATURE_TRANSFORMS: tuple[str, ...] = ("log", "log", "log", "log", "identity")

#: (std below the example, std above it) in network-input units, or "uniform" (curvature only).
Spread = Union[tuple[float, float], str]

#: Noise model per category (see the module docstring). Log units: 0.15 is about 16 %,
#: 0.6 a factor 1.8, 1.0 a factor 2.7 per standard deviation.
DEFAULT_NOISE: dict[str, dict[str, Spread]] = {
    "flat": {"length": (0.6, 0.6), "width": (0.6, 0.6), "height": (1.0, 0.4),
             "mass": (1.0, 1.5), "curvature": "uniform"},
    "light_box": {"length": (0.6, 0.6), "width": (0.6, 0.15), "height": (0.6, 0.6),
                  "mass": (0.8, 0.6), "curvature": (0.08, 0.2)},
    "heavy_box": {"length": (0.6, 0.6), "width": (0.25, 0.6), "height": (0.6, 0.6),
                  "mass": (0.6, 0.8), "curvature": (0.08, 0.2)},
    "cylinder": {"length": (0.5, 0.5), "width": (0.5, 0.5), "height": (0.5, 0.5),
                 "mass": (0.8, 0.8), "curvature": (0.35, 0.35)},
}
#: Used for a category that the noise model does not name.
FALLBACK_NOISE: dict[str, Spread] = {"length": (0.5, 0.5), "width": (0.5, 0.5), "height": (0.5, 0.5),
                                     "mass": (0.8, 0.8), "curvature": (0.2, 0.2)}

#: Range of the broad cover (raw units): lengths and mass log-uniform, curvature uniform.
COVER_RANGES: dict[str, tuple[float, float]] = {
    "length": (0.005, 2.0),
    "width": (0.001, 1.0),
    "height": (0.0001, 1.0),
    "mass": (0.001, 50.0),
    "curvature": (0.0, 1.0),
}


@dataclass(frozen=True)
class TrainingExample:
    """One manually chosen example object of a category (§5.1) with its computed features."""

    name: str
    category: str
    features: ObjectFeatures


@dataclass(frozen=True)
class TrainingConfig:
    """Hyper-parameters of the sampling and the network (defaults documented in the module)."""

    seed: int = 0
    samples_per_example: int = 300
    cover_samples: int = 6000
    noise: Mapping[str, Mapping[str, Spread]] = field(default_factory=lambda: DEFAULT_NOISE)
    hidden_layer_sizes: tuple[int, ...] = (16,)
    activation: str = "tanh"
    alpha: float = 1e-3
    max_iter: int = 1000

    def noise_for(self, category: str) -> Mapping[str, Spread]:
        return self.noise.get(category, FALLBACK_NOISE)

    def as_record(self) -> dict:
        return {
            "seed": self.seed,
            "samples_per_example": self.samples_per_example,
            "cover_samples": self.cover_samples,
            "noise": {c: {k: (v if isinstance(v, str) else list(v)) for k, v in spec.items()}
                      for c, spec in self.noise.items()},
            "hidden_layer_sizes": list(self.hidden_layer_sizes),
            "activation": self.activation,
            "alpha": self.alpha,
            "max_iter": self.max_iter,
        }


def transform(raw: np.ndarray) -> np.ndarray:
    """Network-input units: natural log of lengths and mass, curvature as it is."""
    z = np.array(raw, dtype=float, copy=True)
    for k, kind in enumerate(FEATURE_TRANSFORMS):
        if kind == "log":
            z[..., k] = np.log(z[..., k])
    return z


def _untransform(z: np.ndarray) -> np.ndarray:
    x = np.array(z, dtype=float, copy=True)
    for k, kind in enumerate(FEATURE_TRANSFORMS):
        if kind == "log":
            x[..., k] = np.exp(x[..., k])
    return x


def _order_length_width(x: np.ndarray) -> np.ndarray:
    lw = x[:, :2].copy()
    x[:, 0], x[:, 1] = lw.max(axis=1), lw.min(axis=1)
    return x


def augment(examples: Sequence[TrainingExample], config: TrainingConfig) -> tuple[np.ndarray, np.ndarray]:
    """Raw feature rows and labels: each example and `samples_per_example` variants drawn from
    its category's split-normal noise (curvature clipped to [0, 1], length kept >= width)."""
    rng = np.random.default_rng(config.seed)
    rows, labels = [], []
    n = config.samples_per_example
    for example in examples:
        noise = config.noise_for(example.category)
        base = transform(example.features.as_array())
        z = np.tile(base, (n + 1, 1))
        for k, name in enumerate(FEATURE_NAMES):
            spread = noise[name]
            if spread == "uniform":
                z[1:, k] = rng.uniform(0.0, 1.0, size=n)
                continue
            below, above = (float(s) for s in spread)
            magnitude = np.abs(rng.normal(size=n))
            down = rng.uniform(size=n) < below / (below + above)
            z[1:, k] += np.where(down, -below, above) * magnitude
        k = FEATURE_NAMES.index("curvature")
        z[:, k] = np.clip(z[:, k], 0.0, 1.0)
        rows.append(_order_length_width(_untransform(z)))
        labels += [example.category] * (n + 1)
    return np.vstack(rows), np.array(labels)


def cover_samples(config: TrainingConfig) -> np.ndarray:
    """Raw feature rows spread over all plausible objects (`COVER_RANGES`), length >= width."""
    rng = np.random.default_rng(config.seed + 1)
    cols = []
    for k, name in enumerate(FEATURE_NAMES):
        lo, hi = COVER_RANGES[name]
        if FEATURE_TRANSFORMS[k] == "log":
            cols.append(np.exp(rng.uniform(np.log(lo), np.log(hi), size=config.cover_samples)))
        else:
            cols.append(rng.uniform(lo, hi, size=config.cover_samples))
    return _order_length_width(np.stack(cols, axis=1))


def posterior(
    examples: Sequence[TrainingExample], classes: Sequence[str], config: TrainingConfig, raw: np.ndarray
) -> np.ndarray:
    """p(category | features) under the noise model, equal priors per category (n, n_classes).

    A category's density is the mean over its examples of the product of per-feature
    split-normal densities (a "uniform" spread contributes 1). Clipping of curvature and the
    length >= width ordering are ignored.
    """
    z = transform(np.atleast_2d(raw))
    logp = np.empty((len(z), len(classes)))
    for ci, category in enumerate(classes):
        noise = config.noise_for(category)
        terms = []
        for example in examples:
            if example.category != category:
                continue
            d = z - transform(example.features.as_array())
            log_density = np.zeros(len(z))
            for k, name in enumerate(FEATURE_NAMES):
                spread = noise[name]
                if spread == "uniform":
                    continue
                below, above = (float(s) for s in spread)
                sigma = np.where(d[:, k] < 0.0, below, above)
                log_density += -0.5 * (d[:, k] / sigma) ** 2 - np.log(below + above)
            terms.append(log_density)
        logp[:, ci] = np.logaddexp.reduce(np.array(terms), axis=0) - np.log(len(terms))
    logp -= logp.max(axis=1, keepdims=True)
    p = np.exp(logp)
    return p / p.sum(axis=1, keepdims=True)


def _check_examples(examples: Sequence[TrainingExample], classes: tuple[str, ...], config: TrainingConfig) -> None:
    missing = [c for c in classes if not any(e.category == c for e in examples)]
    if missing:
        raise PregraspInputError(f"no training example for {', '.join(missing)}: each category needs one")
    stray = sorted({e.category for e in examples} - set(classes))
    if stray:
        raise PregraspInputError(f"training examples of unknown categories: {', '.join(stray)}")
    for category in classes:
        spec = config.noise_for(category)
        for name in FEATURE_NAMES:
            spread = spec.get(name) if isinstance(spec, Mapping) else None
            ok = spread == "uniform" and name == "curvature"
            if not ok and isinstance(spread, (tuple, list)) and len(spread) == 2:
                ok = all(isinstance(s, (int, float)) and s > 0 for s in spread)
            if not ok:
                raise PregraspInputError(
                    f"noise model of {category}.{name}: give (std below, std above) > 0"
                    + (" or \"uniform\"" if name == "curvature" else "")
                )


def train_classifier(
    examples: Sequence[TrainingExample],
    classes: Sequence[str],
    config: TrainingConfig = TrainingConfig(),
) -> ClassifierWeights:
    """Fit the MLP (§5.1) to the examples' noise model; returns weights for numpy inference."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPClassifier
    from sklearn.preprocessing import StandardScaler

    classes = tuple(classes)
    _check_examples(examples, classes, config)
    near, _ = augment(examples, config)
    raw = np.vstack([near, cover_samples(config)])
    targets = posterior(examples, classes, config, raw)
    rows, cls = np.nonzero(targets > 1e-4)
    x = transform(raw)
    scaler = StandardScaler().fit(x)
    net = MLPClassifier(
        hidden_layer_sizes=config.hidden_layer_sizes,
        activation=config.activation,
        solver="lbfgs",
        alpha=config.alpha,
        max_iter=config.max_iter,
        random_state=config.seed,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        net.fit(scaler.transform(x[rows]), cls, sample_weight=targets[rows, cls])
    if list(net.classes_) != list(range(len(classes))):
        raise PregraspInputError("training lost a category: its examples are dominated by others")
    fitted = net.predict_proba(scaler.transform(x))
    record = {
        "paper": "Kappler et al. 2012, section 5.1: MLP on dimensions, weight and curvature, "
                 "trained offline on two examples per category",
        "examples": [{"name": e.name, "category": e.category, "features": e.features.as_dict()} for e in examples],
        "config": config.as_record(),
        "points": int(len(x)),
        "agreement_with_noise_model": round(float(np.mean(fitted.argmax(axis=1) == targets.argmax(axis=1))), 6),
    }
    return ClassifierWeights(
        feature_names=FEATURE_NAMES,
        transforms=FEATURE_TRANSFORMS,
        scaler_mean=np.asarray(scaler.mean_, dtype=float),
        scaler_scale=np.asarray(scaler.scale_, dtype=float),
        coefs=tuple(np.asarray(w, dtype=float) for w in net.coefs_),
        intercepts=tuple(np.asarray(b, dtype=float) for b in net.intercepts_),
        activation=config.activation,
        classes=classes,
        training=record,
    )

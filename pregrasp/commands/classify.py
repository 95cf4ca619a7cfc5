"""`pregrasp classify OBJECT | --mesh FILE --mass KG [--units U]`: the object's category (§5.1)."""

from __future__ import annotations

import argparse

from pregrasp.world.objects import add_object_arguments, resolve_object
from pregrasp.commands import CommandResult


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("classify", help="the object's category, with probabilities and features")
    add_object_arguments(parser)
    parser.add_argument("--model", metavar="JSON", help="classifier weights (default: the shipped model)")
    return parser


def run(args: argparse.Namespace) -> CommandResult:
    from pregrasp.classify.classifier import classify
    from pregrasp.classify.features import FEATURE_NAMES, FEATURE_UNITS

    obj = resolve_object(args.object, args.mesh, args.mass, args.units)
    name, mesh, mass = obj.name, obj.mesh, float(obj.mass)
    result = classify(mesh, mass, weights=args.model, name=name)
    payload = {"object": name, **result.as_dict()}
    probs = ", ".join(f"{c} {p:.3f}" for c, p in sorted(result.probabilities.items(), key=lambda kv: -kv[1]))
    feats = ", ".join(
        f"{k} {getattr(result.features, k):.4g}{(' ' + FEATURE_UNITS[k]) if FEATURE_UNITS[k] else ''}" for k in FEATURE_NAMES
    )
    text = "\n".join([f"{name}: {result.category}", f"  probabilities: {probs}", f"  features: {feats}"])
    return CommandResult(payload=payload, text=text)

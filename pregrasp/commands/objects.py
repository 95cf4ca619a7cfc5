"""`pregrasp objects`: the built-in object library (paper Table 1)."""

from __future__ import annotations

import argparse
from typing import Any

from pregrasp.commands import CommandResult
from pregrasp.world.objects import ObjectModel, library_names, load_library_object


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    return subparsers.add_parser(
        "objects",
        help="the built-in object library (paper Table 1)",
        description="List the built-in objects: name, Table 1 category, mass and bounding-box size.",
    )


def _row(model: ObjectModel) -> dict[str, Any]:
    return {
        "name": model.name,
        "category": model.category,
        "mass_kg": round(model.mass, 6),
        "extents_m": [round(float(value), 6) for value in model.extents],
        "convex_parts": len(model.convex_parts),
    }


def _table(rows: list[dict[str, Any]]) -> str:
    header = f"{'name':<16} {'category':<10} {'mass kg':>8}  {'extents m (x y z)':<26} {'parts':>5}"
    lines = [header, "-" * len(header)]
    for row in rows:
        extents = " ".join(f"{value:.4f}" for value in row["extents_m"])
        lines.append(f"{row['name']:<16} {row['category']:<10} {row['mass_kg']:>8.3f}  {extents:<26} "
                     f"{row['convex_parts']:>5}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> CommandResult:
    rows = [_row(load_library_object(name)) for name in library_names()]
    return CommandResult(payload={"objects": rows}, text=_table(rows))

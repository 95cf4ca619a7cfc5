"""`pregrasp info`: versions of pregrasp and the components it is built on."""

from __future__ import annotations

import argparse
import importlib.metadata
import platform

from pregrasp import __version__
from pregrasp.commands import CommandResult

_COMPONENTS = ("mujoco", "gymnasium-robotics", "mink", "ompl", "trimesh", "scikit-learn", "numpy")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    return subparsers.add_parser("info", help="versions of pregrasp and its components")


def run(args: argparse.Namespace) -> CommandResult:
    versions = {}
    for name in _COMPONENTS:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    payload = {"pregrasp": __version__, "python": platform.python_version(), "components": versions}
    lines = [f"pregrasp {__version__} (Python {payload['python']})"]
    lines += [f"  {name:<20} {version or 'not installed'}" for name, version in versions.items()]
    return CommandResult(payload=payload, text="\n".join(lines))

"""Sub-commands of `pregrasp`; each module has `add_parser(subparsers)` and `run(args)`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class CommandResult:
    """What a command produced: a JSON payload, the human-readable text, and the exit code."""

    payload: dict[str, Any]
    text: str = ""
    exit_code: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


# Registration order is the order in `pregrasp --help`.
from pregrasp.commands import adapt, bench, classify, demo, objects, plan, render, scene, simulate, templates, version_info  # noqa: E402

COMMAND_MODULES = [demo, objects, classify, templates, adapt, plan, render, simulate, scene, bench, version_info]

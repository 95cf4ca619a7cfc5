"""The `pregrasp` command line.

Each sub-command lives in `pregrasp.commands.<name>` and provides `add_parser(subparsers)` and
`run(args) -> CommandResult`. With `--json` a command prints exactly one JSON object on stdout;
logs and progress go to stderr. Bad input (`PregraspInputError`) prints one line on stderr and
exits with code 2; nothing is written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence

# Offscreen rendering on the CPU: MuJoCo picks its GL back-end when it is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from pregrasp import __version__
from pregrasp.commands import COMMAND_MODULES, CommandResult
from pregrasp.errors import PregraspInputError


class _OneLineArgumentParser(argparse.ArgumentParser):
    """argparse prints its usage on errors; we print one line naming the problem and the help."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"pregrasp: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineArgumentParser(
        prog="pregrasp",
        description="Plan pre-grasp sliding and grasping for a humanoid with multi-fingered hands.",
    )
    parser.add_argument("--version", action="version", version=f"pregrasp {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_OneLineArgumentParser)
    subparsers.required = True
    for module in COMMAND_MODULES:
        sub = module.add_parser(subparsers)
        sub.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        sub.set_defaults(run=module.run)
    return parser


def emit(result: CommandResult, as_json: bool) -> None:
    if as_json:
        sys.stdout.write(json.dumps(result.payload, allow_nan=False) + "\n")
    elif result.text:
        sys.stdout.write(result.text.rstrip("\n") + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.run(args)
    except PregraspInputError as error:
        message = str(error).replace("\n", " ")
        sys.stderr.write(f"pregrasp: error: {message}\n")
        if getattr(args, "json", False):
            sys.stdout.write(json.dumps({"error": message, "exit_code": 2}) + "\n")
        return 2
    emit(result, getattr(args, "json", False))
    return result.exit_code


if __name__ == "__main__":
    raise SystemExit(main())

"""`pregrasp bench --table 2|4|5`: the paper's experiments (§6.1 protocol; Tables 2, 4, 5) with
results streamed to a JSONL file, a Markdown + JSON report and Fig. 5/6-like plots beside it."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pregrasp.commands import CommandResult
from pregrasp.commands.common import positive_int, positive_seconds
from pregrasp.errors import OutputPathError, PregraspInputError, UnknownObjectError

DEFAULT_POSES = 36  # §6.1


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from pregrasp.bench.protocol import TABLE2_OBJECTS
    from pregrasp.bench.tables import TABLE4_TIME_CAP_S
    from pregrasp.planner import PlannerConfig

    parser = subparsers.add_parser("bench", help="run the paper's experiments (Tables 2, 4, 5) and report them beside the paper's numbers")
    parser.add_argument("--table", type=int, choices=(2, 4, 5), default=2,
                        help="2: pre-grasp vs direct (§6.3); 4: single-class database (§7.1); 5: misclassified categories (§7.2)")
    parser.add_argument("--objects", metavar="A,B", default=",".join(TABLE2_OBJECTS),
                        help="comma-separated test objects (default: the eight of Table 2)")
    parser.add_argument("--poses", type=positive_int, default=DEFAULT_POSES, metavar="N", help=f"seeded poses per object (default {DEFAULT_POSES}, §6.1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses and the planners (default 0)")
    parser.add_argument("--workers", type=positive_int, metavar="N", help="local worker processes (default: all cores); with --ray: Ray workers")
    parser.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('auto', 'ray://HOST:10001', or 'local' for a private one); needs pregrasp[ray]")
    parser.add_argument("--out", metavar="RESULTS.jsonl", help="results file, one line per trial (default bench-tableN.jsonl); "
                        "the report (.md, .json) and plots (_success.png, _times.png) are written beside it")
    parser.add_argument("--resume", action="store_true", help="keep the trials already in --out and run only the others")
    parser.add_argument("--force", action="store_true", help="overwrite --out and its report files")
    parser.add_argument("--no-physics", action="store_true", help="plan only: do not execute plans in physics (no physics counts)")
    parser.add_argument("--open-loop", action="store_true",
                        help="execute plans as planned (default: closed loop, re-planning after each slide from the object's actual pose, §6.5)")
    parser.add_argument("--kinematic", action="store_true",
                        help="every planner plans by kinematics alone, as the paper's: no slide or grasp checked in physics while planning")
    parser.add_argument("--no-reference", action="store_true", help="Tables 4, 5: skip the categories-database reference runs (no ratios of ours)")
    parser.add_argument("--budget", type=positive_seconds, default=PlannerConfig().time_budget_s, metavar="S",
                        help=f"planner wall-clock safety net per plan, s (default {PlannerConfig().time_budget_s:g})")
    parser.add_argument("--time-cap", type=positive_seconds, default=TABLE4_TIME_CAP_S, metavar="S",
                        help=f"Table 4: the §7.1 per-plan time cap (15 min in the paper), scaled to this planner (default {TABLE4_TIME_CAP_S:g} s)")
    parser.add_argument("--trial-timeout", type=positive_seconds, metavar="S",
                        help="hard wall-clock limit per trial, enforced by killing its worker (default: 2 x budget + 120 s)")
    return parser


@dataclasses.dataclass(frozen=True)
class Outputs:
    results: Path
    markdown: Path
    report: Path
    success_png: Path
    times_png: Path

    @staticmethod
    def beside(results: Path) -> Outputs:
        stem = results.stem
        return Outputs(results, results.with_name(stem + ".md"), results.with_name(stem + ".json"),
                       results.with_name(stem + "_success.png"), results.with_name(stem + "_times.png"))

    def all(self) -> tuple[Path, ...]:
        return (self.results, self.markdown, self.report, self.success_png, self.times_png)


def check_outputs(out: str, resume: bool, force: bool) -> Outputs:
    """Validate --out before any work: .jsonl, existing folder, nothing clobbered unless
    --resume (the report files are rewritten) or --force."""
    path = Path(out)
    if path.suffix.lower() != ".jsonl":
        raise OutputPathError(f"--out {path}: the results file must end in .jsonl")
    if not path.parent.exists() and str(path.parent) not in ("", "."):
        raise OutputPathError(f"--out {path}: folder '{path.parent}' does not exist; create it first")
    if resume and force:
        raise PregraspInputError("--resume and --force contradict each other: --resume keeps the finished trials, --force discards them")
    outputs = Outputs.beside(path)
    if not (resume or force):
        for target in outputs.all():
            if target.exists():
                raise OutputPathError(f"--out {path}: {target} exists; pass --resume to continue that run or --force to overwrite it")
    return outputs


def parse_objects(text: str) -> list[str]:
    from pregrasp.bench.protocol import TABLE2_OBJECTS

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UnknownObjectError(f"--objects '{text}': name at least one of {', '.join(TABLE2_OBJECTS)}")
    for name in names:
        if name not in TABLE2_OBJECTS:
            raise UnknownObjectError(f"--objects: unknown test object '{name}'; the Table 2 objects are {', '.join(TABLE2_OBJECTS)}")
    if len(set(names)) != len(names):
        raise PregraspInputError(f"--objects '{text}': an object is named twice")
    return names


def command_line(args: argparse.Namespace, objects: list[str]) -> str:
    """The command that reproduces this run (defaults left out)."""
    from pregrasp.bench.protocol import TABLE2_OBJECTS

    parts = ["pregrasp", "bench", "--table", str(args.table)]
    if tuple(objects) != TABLE2_OBJECTS:
        parts += ["--objects", ",".join(objects)]
    if args.poses != DEFAULT_POSES:
        parts += ["--poses", str(args.poses)]
    if args.seed:
        parts += ["--seed", str(args.seed)]
    if args.no_physics:
        parts.append("--no-physics")
    if args.open_loop:
        parts.append("--open-loop")
    if args.kinematic:
        parts.append("--kinematic")
    if args.no_reference:
        parts.append("--no-reference")
    parts += ["--out", Path(args.out).name]
    return " ".join(parts)


def machine_info(workers: int, ray: str | None) -> dict[str, Any]:
    import mujoco

    from pregrasp import __version__
    from pregrasp.bench.runner import cpu_count

    return {"cpus": cpu_count(), "runner": f"ray {ray}" if ray else "local", "workers": workers, "platform": f"{platform.system()} {platform.machine()}",
            "python": platform.python_version(), "mujoco": mujoco.__version__, "pregrasp": __version__}


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def execute(args: argparse.Namespace, trial_fn: Callable[..., dict[str, Any]] | None = None) -> CommandResult:
    """The bench command; `trial_fn` (default `pregrasp.bench.trials.run_trial`) is the hook
    that runs one trial: any module-level function (spec, context) -> record."""
    from pregrasp.bench.progress import Progress
    from pregrasp.bench.runner import LocalRunner, RayRunner, cpu_count, default_trial_timeout, run_bench
    from pregrasp.bench.tables import OUR_TABLE2_MEAN_PLAN_S, PAPER_TABLE2_MEAN_PLAN_S, TABLE_SPECS, trial_specs
    from pregrasp.bench.trials import run_trial

    objects = parse_objects(args.objects)
    args.out = args.out or f"bench-table{args.table}.jsonl"
    outputs = check_outputs(args.out, args.resume, args.force)
    table = TABLE_SPECS[args.table]
    if args.no_reference:
        table = table.without_reference()
    if table.time_cap_s is not None:
        table = dataclasses.replace(table, time_cap_s=args.time_cap)
    trial_fn = trial_fn or run_trial
    workers = args.workers or cpu_count()
    timeout = (lambda spec: args.trial_timeout) if args.trial_timeout else default_trial_timeout
    runner = (RayRunner(args.ray, args.workers, trial_fn, timeout) if args.ray
              else LocalRunner(workers, trial_fn, timeout))
    print(f"pregrasp bench: Table {table.number}, {len(objects)} objects x {args.poses} poses x {len(table.arms)} planners; "
          f"sampling poses ...", file=sys.stderr)
    specs = trial_specs(table, objects, args.poses, args.seed, args.budget, physics=not args.no_physics, closed_loop=not args.open_loop,
                        kinematic=args.kinematic)
    progress = Progress(stream=sys.stderr)
    try:
        outcome = run_bench(specs, outputs.results, resume=args.resume, runner=runner, progress=progress)
    except KeyboardInterrupt:
        print(f"\npregrasp bench: interrupted; the finished trials are in {outputs.results}: "
              "run the same command with --resume to go on", file=sys.stderr)
        return CommandResult(payload={"interrupted": True, "results": str(outputs.results)}, exit_code=130)

    from pregrasp.bench.plots import plot_success, plot_times
    from pregrasp.bench.report import build_report, report_markdown

    limit = f"{args.trial_timeout:g} s" if args.trial_timeout else "2 x budget + 120 s"
    notes = [f"planner budget (wall-clock safety net) {args.budget:g} s per plan; hard limit per trial {limit} "
             "(worker killed, trial recorded as a timeout)"]
    if table.time_cap_s is not None:
        notes.append(f"§7.1 time cap: the paper stopped a single-class plan after 15 min; scaled by our/paper mean plan time "
                     f"({OUR_TABLE2_MEAN_PLAN_S:g} s / {PAPER_TABLE2_MEAN_PLAN_S:g} s) to {table.time_cap_s:g} s per plan")
    if args.no_physics:
        notes.append("--no-physics: plans were not executed; physics counts are 0")
    if args.kinematic:
        notes.append("--kinematic: plans by kinematics alone (the paper's planner): no slide or grasp was checked in physics while planning")
    if args.table == 5:
        notes.append("our direct planner uses no classification, so its Table 5 row repeats Table 2's by construction")
    settings = {"command": command_line(args, objects), "budget_s": args.budget, "time_cap_s": table.time_cap_s,
                "physics": not args.no_physics, "closed_loop": not args.open_loop, "kinematic": args.kinematic, "trial_timeout_s": args.trial_timeout, "notes": notes,
                "machine": machine_info(workers if not args.ray else (args.workers or 0), args.ray),
                "results_file": outputs.results.name, "reused_trials": outcome.reused, "ran_trials": outcome.ran,
                "ignored_lines": outcome.ignored}
    report = build_report(table, outcome.records, objects=objects, poses=args.poses, seed=args.seed, settings=settings)
    _write_text(outputs.report, json.dumps(report, indent=1, allow_nan=False) + "\n")
    _write_text(outputs.markdown, report_markdown(report))
    plot_success(report, outputs.success_png)
    plot_times(report, outputs.times_png)
    files = {"results": str(outputs.results), "markdown": str(outputs.markdown), "report": str(outputs.report),
             "success_png": str(outputs.success_png), "times_png": str(outputs.times_png)}
    text = [f"Table {table.number}: {len(specs)} trials ({outcome.reused} from the file, {outcome.ran} run now)"]
    for row in report["rows"]:
        paper = row["paper"]
        text.append(f"  {row['label']:<6} {row['variant']}/{row['strategy']:<9} plans {row['plan_success']}/{row['trials']}, "
                    f"physics {row['physics_success']}/{row['trials']}, + pushes {row['disturbance_success']}/{row['trials']}, "
                    f"mean total {row['mean_s']['total'] or 0:.1f} s"
                    + (f"   paper {paper['successes']}/{paper['out_of']}" if paper else ""))
    text.append("written: " + ", ".join(files.values()))
    return CommandResult(payload={**report, "outputs": files}, text="\n".join(text))


def run(args: argparse.Namespace) -> CommandResult:
    return execute(args)

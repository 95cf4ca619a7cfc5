"""The report of a bench run: rows per category (two objects each, like the paper's tables) and
planner, the paper's numbers beside ours, the ratios the paper discusses, and per-object rows;
as a JSON-able dict and as Markdown.

Counts: `trials`; `plan_success` (a plan was found, kinematically, as the paper counts);
`physics_success` (the plan, executed in MuJoCo, slid the object into its region when it slid,
lifted it and held it); `disturbance_success` (also withstood the 10 x weight pushes);
`category_fallback` (plans found with another category's templates than the classified one's,
the planner's fallback beyond the paper, `plan.stats["category_fallback"]`). Times:
mean and median per phase (pre-grasp, grasp, trajectory, total) over the trials that ran to an
end (not those that raised or were stopped), successes and failures alike.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from pregrasp.bench.paper import CATEGORY_IDS, PHASES, TOTAL, PaperTables, load_paper_tables
from pregrasp.bench.progress import physics_confirmed, plan_found
from pregrasp.bench.tables import TableSpec
from pregrasp.bench.trials import TIMING_PHASES

SWAP = {"flat": "light_box", "light_box": "flat", "heavy_box": "cylinder", "cylinder": "heavy_box"}  # §7.2
STRATEGY_NAMES = {"pregrasp": "Pre-grasp push", "direct": "Direct grasp"}
REPORT_SCHEMA = "pregrasp-bench-report/1"


def _mean(values: Sequence[float]) -> float | None:
    return statistics.fmean(values) if values else None


def _median(values: Sequence[float]) -> float | None:
    return statistics.median(values) if values else None


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b == 0:
        return None
    return a / b


def disturbance_confirmed(record: Mapping[str, Any]) -> bool:
    physics = record.get("physics") or {}
    return bool(physics.get("success")) and physics.get("disturbance_ok") is True


def paper_entry(paper: PaperTables, table: int, categories: Sequence[str], strategy: str) -> dict[str, Any] | None:
    """The paper's numbers for these categories: the printed row (or total), or, for a run over
    some categories only, their rows pooled (equal trial counts, so the mean of the means)."""
    if len(categories) == 1 or set(categories) == set(CATEGORY_IDS):
        row = paper.row(table, categories[0] if len(categories) == 1 else TOTAL, strategy)
        if row is None:
            return None
        entry = row.to_dict()
    else:
        rows = [paper.row(table, c, strategy) for c in categories]
        if any(r is None for r in rows):
            return None
        entry = {"successes": sum(r.successes for r in rows), "out_of": sum(r.out_of for r in rows),
                 "mean_s": {p: (statistics.fmean([r.mean_s[p] for r in rows]) if all(p in r.mean_s for r in rows) else None)
                            for p in PHASES}}
        entry["rate"] = entry["successes"] / entry["out_of"]
    entry["mean_s"]["total"] = sum(v for v in entry["mean_s"].values() if v is not None)  # the paper prints no total: sum of phases
    return entry


def summarize(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts and time statistics of a group of trial records."""
    timed = [r for r in records if r.get("status") == "ok" and r.get("timings_s")]
    executed = [r for r in records if r.get("physics") is not None]
    statuses = {s: sum(1 for r in records if r.get("status") == s) for s in ("error", "timeout", "crash")}
    physics_times = [r["physics_time_s"] for r in executed if r.get("physics_time_s") is not None]
    n = len(records)
    out = {
        "trials": n,
        "plan_success": sum(plan_found(r) for r in records),
        "physics_checked": len(executed),
        "physics_success": sum(physics_confirmed(r) for r in records),
        "disturbance_success": sum(disturbance_confirmed(r) for r in records),
        "slid": sum(1 for r in records if (r.get("plan") or {}).get("slid")),
        "category_fallback": sum(1 for r in records if plan_found(r) and ((r.get("plan") or {}).get("stats") or {}).get("category_fallback")),
        "failed_runs": statuses,
        "timed_trials": len(timed),
        "mean_s": {p: _mean([r["timings_s"][p] for r in timed]) for p in TIMING_PHASES},
        "median_s": {p: _median([r["timings_s"][p] for r in timed]) for p in TIMING_PHASES},
        "physics_mean_s": _mean(physics_times),
        "replan_mean_s": _mean([r["replan_time_s"] for r in executed if r.get("replan_time_s") is not None]),
    }
    out["plan_rate"] = out["plan_success"] / n if n else None
    out["physics_rate"] = out["physics_success"] / n if n else None
    return out


def _category(obj: str, paper: PaperTables) -> str:
    return paper.category_of(obj) or "other"


def build_report(table: TableSpec, records: Sequence[Mapping[str, Any]], *, objects: Sequence[str], poses: int, seed: int,
                 settings: Mapping[str, Any] | None = None, paper: PaperTables | None = None) -> dict[str, Any]:
    """The report of `records` (the trials of one run of `table`)."""
    paper = paper if paper is not None else load_paper_tables()
    groups = [c for c in (*CATEGORY_IDS, "other") if any(_category(o, paper) == c for o in objects)]
    rows: list[dict[str, Any]] = []
    object_rows: list[dict[str, Any]] = []
    for arm in table.arms:
        arm_records = [r for r in records if r["variant"] == arm.variant and r["strategy"] == arm.strategy]
        paper_table = 2 if arm.reference else table.number
        for group in [*groups, TOTAL]:
            members = [o for o in objects if group == TOTAL or _category(o, paper) == group]
            group_records = [r for r in arm_records if r["object"] in members]
            categories = [c for c in groups if c != "other"] if group == TOTAL else ([group] if group != "other" else [])
            row = {
                "category": group,
                "label": paper.categories[group].label if group in paper.categories else ("total" if group == TOTAL else group),
                "objects": members,
                "variant": arm.variant,
                "strategy": arm.strategy,
                "reference": arm.reference,
                **summarize(group_records),
                "paper": paper_entry(paper, paper_table, categories, arm.strategy) if categories else None,
            }
            if arm.variant == "misclassified" and group in SWAP:
                row["assigned_category"] = SWAP[group]
            rows.append(row)
        for obj in objects:
            obj_records = [r for r in arm_records if r["object"] == obj]
            object_rows.append({"object": obj, "category": _category(obj, paper), "variant": arm.variant, "strategy": arm.strategy,
                                "reference": arm.reference, **summarize(obj_records),
                                "failures": _top_failures(obj_records)})
    report = {
        "schema": REPORT_SCHEMA,
        "table": table.number,
        "title": paper.titles.get(table.number, ""),
        "section": paper.sections.get(table.number, ""),
        "description": table.description,
        "objects": list(objects),
        "poses": poses,
        "seed": seed,
        "arms": [{"variant": a.variant, "strategy": a.strategy, "reference": a.reference} for a in table.arms],
        "settings": dict(settings or {}),
        "counts": summarize(records),
        "rows": rows,
        "object_rows": object_rows,
        "ratios": ratios(table, rows, paper),
        "paper_source": paper.source,
    }
    return report


def _top_failures(records: Sequence[Mapping[str, Any]], count: int = 3) -> list[dict[str, Any]]:
    """The most frequent failure reasons (first clause), for the per-object rows."""
    tally: dict[str, int] = {}
    for r in records:
        failure = r.get("failure")
        if failure:
            head = str(failure).split(";")[0][:160]
            tally[head] = tally.get(head, 0) + 1
    return [{"reason": k, "trials": v} for k, v in sorted(tally.items(), key=lambda kv: (-kv[1], kv[0]))[:count]]


def _find(rows: Sequence[Mapping[str, Any]], category: str, variant: str, strategy: str) -> Mapping[str, Any] | None:
    for row in rows:
        if row["category"] == category and row["variant"] == variant and row["strategy"] == strategy:
            return row
    return None


def _ratio_entry(name: str, category: str, num: Mapping[str, Any] | None, den: Mapping[str, Any] | None,
                 paper_num: Mapping[str, Any] | None, paper_den: Mapping[str, Any] | None) -> dict[str, Any]:
    def ours(key: str, phase: str | None = None):
        if num is None or den is None or (phase == "pregrasp" and "direct" in (num["strategy"], den["strategy"])):
            return None  # the direct planner has no pre-grasp phase
        return _ratio(num[key][phase], den[key][phase]) if phase else _ratio(num[key], den[key])

    def theirs(phase: str | None = None):
        if paper_num is None or paper_den is None:
            return None
        return _ratio(paper_num["mean_s"].get(phase), paper_den["mean_s"].get(phase)) if phase else _ratio(paper_num["rate"], paper_den["rate"])

    return {
        "name": name,
        "category": category,
        "plan_rate": {"ours": ours("plan_rate"), "paper": theirs()},
        "physics_rate": {"ours": ours("physics_rate"), "paper": None},
        "mean_s": {p: {"ours": ours("mean_s", p), "paper": theirs(p)} for p in TIMING_PHASES},
    }


def ratios(table: TableSpec, rows: Sequence[Mapping[str, Any]], paper: PaperTables) -> list[dict[str, Any]]:
    """The comparisons the paper discusses: direct vs pre-grasp (§6.3), single-class vs categories
    per phase (§7.1: 11-, 10- and 4-fold), misclassified vs correct (§7.2). Rates and mean times
    of the first over the second; the paper's from its printed numbers."""
    out = []
    categories = sorted({r["category"] for r in rows}, key=lambda c: ([*CATEGORY_IDS, "other", TOTAL].index(c)))
    for category in categories:
        if table.number in (2, 5):
            variant = "categories" if table.number == 2 else "misclassified"
            num, den = _find(rows, category, variant, "direct"), _find(rows, category, variant, "pregrasp")
            if num is not None and den is not None:
                out.append(_ratio_entry(f"direct/pregrasp ({variant})", category, num, den, num["paper"], den["paper"]))
        if table.number in (4, 5):
            variant = "single_class" if table.number == 4 else "misclassified"
            for strategy in ("pregrasp", "direct"):
                num, ref = _find(rows, category, variant, strategy), _find(rows, category, "categories", strategy)
                if num is None:
                    continue
                paper_ref = None
                if num["paper"] is not None:
                    cats = [category] if category != TOTAL else [c for c in CATEGORY_IDS if any(r["category"] == c for r in rows)]
                    paper_ref = paper_entry(paper, 2, cats, strategy) if cats else None
                out.append(_ratio_entry(f"{variant}/categories ({strategy})", category, num, ref, num["paper"], paper_ref))
    return out


# -------------------------------------------------------------------------------------------
# Markdown


def _s(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _x(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}×"


def _count(n: int, of: int) -> str:
    return f"{n}/{of}"


def _paper_count(entry: Mapping[str, Any] | None) -> str:
    return "–" if entry is None else f"{entry['successes']}/{entry['out_of']}"


def _phase_times(mean: Mapping[str, Any], strategy: str) -> list[str]:
    return [("–" if strategy == "direct" and p == "pregrasp" else _s(mean.get(p))) for p in TIMING_PHASES]


def report_markdown(report: Mapping[str, Any]) -> str:
    """The report as Markdown: settings, successes, times, ratios, per object."""
    lines = [f"# Table {report['table']}: {report['title']} (§{report['section']})", "",
             f"{report['description']}. Objects: {', '.join(report['objects'])}; {report['poses']} seeded poses each "
             f"(seed {report['seed']}); every planner sees the same poses.", ""]
    settings = report.get("settings") or {}
    if settings.get("command"):
        lines += [f"Command: `{settings['command']}`", ""]
    for note in settings.get("notes", []):
        lines += [f"- {note}"]
    if settings.get("notes"):
        lines.append("")
    machine = settings.get("machine")
    if machine:
        lines += ["Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items()), ""]
    lines += ["## Successes", "",
              "Plans found (kinematic, as the paper counts), confirmed in physics (slid into the region, lifted and held), "
              "and also withstanding the 10 × weight pushes; the paper's count beside ours (its rows are out of 36). "
              "Other category: plans found with another category's templates than the classified one's (a fallback beyond the paper).", "",
              "| category | objects | planner | database | trials | plans found | physics-confirmed | + pushes | other category | errors | paper |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in report["rows"]:
        failed = sum(row["failed_runs"].values())
        lines.append(f"| {row['label']}{' → ' + row['assigned_category'] if row.get('assigned_category') else ''} | "
                     f"{', '.join(row['objects'])} | {STRATEGY_NAMES[row['strategy']]} | {row['variant']}"
                     f"{' (reference)' if row['reference'] else ''} | {row['trials']} | {_count(row['plan_success'], row['trials'])} | "
                     f"{_count(row['physics_success'], row['trials'])} | {_count(row['disturbance_success'], row['trials'])} | "
                     f"{row.get('category_fallback', 0)} | {failed} | {_paper_count(row['paper'])} |")
    lines += ["", "## Planning times (s)", "",
              "Mean (median) per phase over the trials that ran to an end; the paper's means beside (it prints no total: "
              "the sum of its phases).", "",
              "| category | planner | database | pre-grasp | grasp | trajectory | total | paper pre-grasp | paper grasp | paper trajectory | paper total | physics run | closed-loop re-planning |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in report["rows"]:
        ours = [f"{m} ({_s(row['median_s'][p])})" if m != "–" else m for m, p in zip(_phase_times(row["mean_s"], row["strategy"]), TIMING_PHASES)]
        paper = row["paper"]["mean_s"] if row["paper"] else {}
        theirs = [_s(paper.get(p)) for p in TIMING_PHASES]
        lines.append(f"| {row['label']} | {STRATEGY_NAMES[row['strategy']]} | {row['variant']}{' (ref.)' if row['reference'] else ''} | "
                     + " | ".join(ours) + " | " + " | ".join(theirs) + f" | {_s(row['physics_mean_s'])} | {_s(row.get('replan_mean_s'))} |")
    if report["ratios"]:
        lines += ["", "## Ratios the paper discusses", "",
                  "First over second: success rates and mean times per phase, ours (paper).", "",
                  "| comparison | category | plans found | physics | pre-grasp | grasp | trajectory | total |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in report["ratios"]:
            cells = [f"{_x(r['mean_s'][p]['ours'])} ({_x(r['mean_s'][p]['paper'])})" for p in TIMING_PHASES]
            lines.append(f"| {r['name']} | {r['category']} | {_x(r['plan_rate']['ours'])} ({_x(r['plan_rate']['paper'])}) | "
                         f"{_x(r['physics_rate']['ours'])} | " + " | ".join(cells) + " |")
    lines += ["", "## Per object", "",
              "| object | planner | database | trials | plans found | physics-confirmed | + pushes | mean total (s) | most frequent failure |",
              "|---|---|---|---|---|---|---|---|---|"]
    for row in report["object_rows"]:
        failure = row["failures"][0] if row["failures"] else None
        text = f"{failure['reason'][:90]} ({failure['trials']})" if failure else ""
        lines.append(f"| {row['object']} | {STRATEGY_NAMES[row['strategy']]} | {row['variant']} | {row['trials']} | "
                     f"{row['plan_success']} | {row['physics_success']} | {row['disturbance_success']} | {_s(row['mean_s']['total'])} | "
                     f"{text.replace('|', '/')} |")
    lines += ["", f"Paper: {report['paper_source']}.", ""]
    return "\n".join(lines)

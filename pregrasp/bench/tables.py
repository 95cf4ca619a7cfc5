"""Which planners each of the paper's experiments runs (§6.3 Table 2, §7.1 Table 4, §7.2 Table 5).

An *arm* is one planner setting (template database variant × strategy) run on every pose.
The main arms are what the paper's table reports; the reference arms (categories database)
give our own numbers for the ratios the paper discusses (single-class slowdown per phase,
misclassified vs correct), on the same poses. Their trials are the same trials as Table 2's,
keyed the same way, so a Table 2 results file can be copied and resumed to provide them.

The direct planner (§6.2) uses no classification, only the twelve grasp types (the same in
every database variant), so Table 5's direct row repeats Table 2's by construction; it is run
all the same, as the paper did, and needs no reference arm.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pregrasp.bench.trials import TrialSpec

if TYPE_CHECKING:
    from pregrasp.world.scene import TablePose

# §7.1 stopped each single-class plan after 15 min (900 s) without success. The paper's
# categories planner took 2.1 + 5.6 + 17.0 = 24.7 s per plan on average (Table 2, pre-grasp);
# ours, which also plays its slides and checks its grasps in physics, takes 12.4 s on a shared
# 2-core machine (Table 2, 3 poses per object, docs/benchmarks.md). The cap is scaled by that
# ratio: 900 s × 12.4 / 24.7 ≈ 452 s, rounded to 450 s.
OUR_TABLE2_MEAN_PLAN_S = 12.4
PAPER_TABLE2_MEAN_PLAN_S = 24.7
TABLE4_TIME_CAP_S = 450.0


@dataclass(frozen=True)
class Arm:
    variant: str  # template database variant (pregrasp.knowledge.schema.VARIANTS)
    strategy: str  # "pregrasp" or "direct"
    reference: bool = False  # our categories numbers for the ratios, not a row of the paper's table

    @property
    def name(self) -> str:
        return f"{self.variant}/{self.strategy}"


@dataclass(frozen=True)
class TableSpec:
    number: int
    arms: tuple[Arm, ...]
    description: str
    time_cap_s: float | None = None  # the planner's wall-clock budget for the main arms (Table 4)

    def main_arms(self) -> tuple[Arm, ...]:
        return tuple(a for a in self.arms if not a.reference)

    def without_reference(self) -> TableSpec:
        return TableSpec(self.number, self.main_arms(), self.description, self.time_cap_s)


TABLE_SPECS: dict[int, TableSpec] = {
    2: TableSpec(2, (Arm("categories", "pregrasp"), Arm("categories", "direct")),
                 "pre-grasp sliding vs direct grasping, categories database (§6.3)"),
    4: TableSpec(4, (Arm("single_class", "pregrasp"), Arm("categories", "pregrasp", reference=True)),
                 "single-class template database, pre-grasp only (§7.1)", time_cap_s=TABLE4_TIME_CAP_S),
    5: TableSpec(5, (Arm("misclassified", "pregrasp"), Arm("misclassified", "direct"),
                     Arm("categories", "pregrasp", reference=True)),
                 "misclassified categories O0<->O1, O2<->O3, both planners (§7.2)"),
}


def trial_specs(table: TableSpec, objects: Sequence[str], poses: int, seed: int, budget_s: float, physics: bool = True,
                closed_loop: bool = True, pose_lists: Mapping[str, Sequence[TablePose]] | None = None,
                kinematic: bool = False) -> list[TrialSpec]:
    """Every trial of a run, object by object, pose by pose, arm by arm (§6.1: every planner sees
    the same `poses` seeded poses of each object). The main arms of Table 4 plan under its
    scaled time cap; every other arm under `budget_s`."""
    from pregrasp.bench.protocol import sample_poses
    from pregrasp.world.objects import load_library_object
    from pregrasp.world.scene import scene_for

    specs = []
    for name in objects:
        if pose_lists is not None and name in pose_lists:
            sampled = list(pose_lists[name])[:poses]
        else:
            sampled = sample_poses(scene_for(load_library_object(name)), poses, seed)
        for index, pose in enumerate(sampled):
            for arm in table.arms:
                budget = table.time_cap_s if (table.time_cap_s is not None and not arm.reference) else budget_s
                specs.append(TrialSpec(table.number, arm.variant, arm.strategy, name, index, (pose.x, pose.y, pose.yaw), seed,
                                       float(budget), physics, closed_loop, kinematic))
    return specs

"""The plan: an immutable value with everything needed to execute and judge an acquisition, and
its JSON file (schema version 1).

A plan names the robot and the object, the strategy, what each phase chose (category, preshape,
manipulation, grasp type, epsilon), the object's start pose and planned final pose, the timing
of each planning phase as in the paper's Table 2 (pre-grasp, grasp, trajectory, total), the seed,
and its motion as a list of phases, each a joint trajectory at a fixed dt over the joints it
moves (all other joints hold). On failure it says why.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pregrasp.errors import OutputPathError, PlanError
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.world.scene import TablePose

SCHEMA_VERSION = 1
MAX_JOINT_JUMP = 0.2  # rad between consecutive samples of a phase: more is a broken trajectory


class PlanFileError(PlanError):
    """A plan file that is missing, unreadable, of another schema or inconsistent."""


@dataclass(frozen=True)
class PlanPhase:
    """One phase of the motion: its name, what it does and its joint trajectory."""

    name: str
    kind: str  # one of pregrasp.sim.execute.PHASE_KINDS
    trajectory: JointTrajectory
    object_moves: bool = False  # the object is planned to move with the hand (slide, lift)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "object_moves": self.object_moves, "trajectory": self.trajectory.to_dict()}

    @staticmethod
    def from_dict(data: Mapping[str, Any], where: str) -> PlanPhase:
        try:
            trajectory = JointTrajectory.from_dict(data["trajectory"])
        except (KeyError, TypeError, ValueError) as error:
            raise PlanFileError(f"{where}.trajectory: {error}") from None
        return PlanPhase(name=str(data["name"]), kind=str(data["kind"]), trajectory=trajectory, object_moves=bool(data.get("object_moves", False)))


@dataclass(frozen=True)
class Plan:
    robot: str
    object: str
    object_mass: float
    object_extents: tuple[float, float, float]
    strategy: str
    seed: int
    success: bool
    failure: str
    start_pose: TablePose
    final_pose: TablePose | None  # where the object is planned to be grasped
    category: str | None
    preshape: str | None
    manipulation: str | None
    grasp_type: str | None
    epsilon: float | None
    slid: bool
    final_region: Mapping[str, float] | None  # x_min, x_max, y_min, y_max of object-centre positions
    hands: tuple[str, ...]
    initial_configuration: Mapping[str, float]
    phases: tuple[PlanPhase, ...]
    timings_s: Mapping[str, float]
    stats: Mapping[str, Any] = field(default_factory=dict)
    object_source: Mapping[str, str] | None = None  # {"mesh": path, "units": u} for a user mesh; None: the library
    grasp_object_pose: TablePose | None = None  # where the object lay when its grasp was found (a slide's goal; it is grasped at final_pose)

    # -- views
    def summary(self) -> dict[str, Any]:
        """The fields `pregrasp plan --json` prints."""
        return {
            "success": self.success,
            "strategy": self.strategy,
            "object": self.object,
            "category": self.category,
            "preshape": self.preshape,
            "manipulation": self.manipulation,
            "grasp_type": self.grasp_type,
            "slid": self.slid,
            "epsilon": self.epsilon,
            "start_pose": _pose_dict(self.start_pose),
            "final_pose": _pose_dict(self.final_pose) if self.final_pose else None,
            "timings_s": dict(self.timings_s),
            "failure": self.failure or None,
            "phases": [p.name for p in self.phases],
            "duration_s": sum(p.trajectory.duration for p in self.phases),
            "seed": self.seed,
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": SCHEMA_VERSION,
            **self.summary(),
            "robot": self.robot,
            "object_mass": self.object_mass,
            "object_extents": list(self.object_extents),
            "final_region": dict(self.final_region) if self.final_region else None,
            "hands": list(self.hands),
            "initial_configuration": dict(self.initial_configuration),
            "phases": [p.to_dict() for p in self.phases],
            "stats": dict(self.stats),
            "object_source": dict(self.object_source) if self.object_source else None,
            "grasp_object_pose": _pose_dict(self.grasp_object_pose) if self.grasp_object_pose else None,
        }

    @staticmethod
    def from_dict(data: Mapping[str, Any], source: str = "plan") -> Plan:
        if not isinstance(data, Mapping):
            raise PlanFileError(f"{source}: not a plan (a JSON object is expected)")
        version = data.get("schema_version")
        if version != SCHEMA_VERSION:
            raise PlanFileError(f"{source}: schema_version {version!r} is not {SCHEMA_VERSION}; re-plan with this pregrasp")
        try:
            phases = tuple(PlanPhase.from_dict(p, f"{source}: phases[{i}]") for i, p in enumerate(data["phases"]))
            final = data.get("final_pose")
            plan = Plan(
                robot=str(data["robot"]), object=str(data["object"]), object_mass=float(data["object_mass"]),
                object_extents=tuple(float(v) for v in data["object_extents"]),  # type: ignore[arg-type]
                strategy=str(data["strategy"]), seed=int(data["seed"]), success=bool(data["success"]),
                failure=str(data.get("failure") or ""), start_pose=_pose_from(data["start_pose"]),
                final_pose=_pose_from(final) if final else None, category=data.get("category"), preshape=data.get("preshape"),
                manipulation=data.get("manipulation"), grasp_type=data.get("grasp_type"),
                epsilon=None if data.get("epsilon") is None else float(data["epsilon"]), slid=bool(data["slid"]),
                final_region=data.get("final_region"), hands=tuple(data.get("hands", ())),
                initial_configuration={str(k): float(v) for k, v in data["initial_configuration"].items()},
                phases=phases, timings_s={str(k): float(v) for k, v in data["timings_s"].items()}, stats=dict(data.get("stats", {})),
                object_source=data.get("object_source"),
                grasp_object_pose=_pose_from(data["grasp_object_pose"]) if data.get("grasp_object_pose") else None,
            )
        except KeyError as error:
            raise PlanFileError(f"{source}: field {error.args[0]!r} is missing") from None
        except (TypeError, ValueError) as error:
            raise PlanFileError(f"{source}: {error}") from None
        plan.check(source)
        return plan

    def check(self, source: str = "plan") -> None:
        """Reject NaN values and jumps in trajectories before anything runs."""
        for i, phase in enumerate(self.phases):
            positions = np.asarray(phase.trajectory.positions)
            if not np.all(np.isfinite(positions)):
                raise PlanFileError(f"{source}: phases[{i}] ({phase.name}) has non-finite joint values")
            if len(positions) > 1:
                jump = float(np.max(np.abs(np.diff(positions, axis=0))))
                if jump > MAX_JOINT_JUMP:
                    raise PlanFileError(f"{source}: phases[{i}] ({phase.name}) jumps {jump:.3f} rad between samples (max {MAX_JOINT_JUMP})")
        if not all(math.isfinite(v) for v in self.initial_configuration.values()):
            raise PlanFileError(f"{source}: initial_configuration has non-finite values")

    # -- files
    def save(self, path: str | Path, force: bool = False) -> Path:
        out = Path(path)
        if not out.parent.exists() and str(out.parent) not in ("", "."):
            raise OutputPathError(f"--out {out}: folder '{out.parent}' does not exist; create it first")
        if out.exists() and not force:
            raise OutputPathError(f"--out {out}: file exists; pass --force to overwrite it")
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_text(json.dumps(self.to_dict(), allow_nan=False))
        os.replace(tmp, out)
        return out

    @staticmethod
    def load(path: str | Path) -> Plan:
        source = Path(path)
        if not source.is_file():
            raise PlanFileError(f"plan file {source} does not exist")
        try:
            data = json.loads(source.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise PlanFileError(f"plan file {source} is not valid JSON (truncated?): {error}") from None
        return Plan.from_dict(data, source.name)


def _pose_dict(pose: TablePose) -> dict[str, float]:
    return {"x": pose.x, "y": pose.y, "yaw": pose.yaw}


def _pose_from(data: Mapping[str, Any]) -> TablePose:
    return TablePose(float(data["x"]), float(data["y"]), float(data["yaw"]))

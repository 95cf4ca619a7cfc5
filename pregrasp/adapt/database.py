"""From the template database (`pregrasp.knowledge`) to the inputs of phase 2, in a scene.

The database stores preshapes symbolically; here they meet the robot and the table: final
regions are resolved against the scene's anchors (the near table edge, the shoulders at the
home pose, the torso centre), size(F) of eq. (7) is the sum of the relative sizes of the
regions of M_f = O.M ∩ S.M (eq. 5) — larger regions and more manipulations both rate higher,
as §5.2 asks — and the rating weights and threshold come from the database.
"""

from __future__ import annotations

import functools
import math

from pregrasp.adapt.preshapes import AdaptationConfig, HandInput, PreshapeInput
from pregrasp.adapt.rating import PreshapeWeights
from pregrasp.adapt.starting_poses import StartingPoseTemplate
from pregrasp.knowledge.regions import RegionBounds, SceneAnchors, relative_size, resolve_region
from pregrasp.knowledge.schema import ObjectCategory, Preshape, TemplateDatabase
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.scene import Scene, TablePose


@functools.lru_cache(maxsize=32)
def scene_anchors(scene: Scene) -> SceneAnchors:
    """The numbers final regions are defined against, read off the scene at the robot's home pose
    (cached per scene: planning loops resolve regions many times)."""
    query = SceneQuery(scene)
    shoulders = {side: float(query.shoulder_position(side)[1]) for side in scene.robot.sides}
    torso = scene.robot.description.torso
    centre = float(torso.pos[1]) if torso is not None else sum(shoulders.values()) / len(shoulders)
    return SceneAnchors(
        table_near_edge_x=scene.table.near_edge_x,
        right_shoulder_y=shoulders.get("right", centre),
        left_shoulder_y=shoulders.get("left", centre),
        body_centre_y=centre,
    )


def object_depth(scene: Scene, pose: TablePose) -> float:
    """The object's extent along world x at `pose` (what an edge band is measured in)."""
    ex, ey = float(scene.object.extents[0]), float(scene.object.extents[1])
    return abs(math.cos(pose.yaw)) * ex + abs(math.sin(pose.yaw)) * ey


def region_bounds(db: TemplateDatabase, region: str, scene: Scene, pose: TablePose) -> RegionBounds:
    """A final region resolved to object-centre positions in this scene."""
    return resolve_region(db.regions[region], scene_anchors(scene), object_depth(scene, pose))


def adaptation_config(db: TemplateDatabase, base: AdaptationConfig = AdaptationConfig()) -> AdaptationConfig:
    """The phase-2 configuration with the database's rating weights α1..α4 and Q_p threshold."""
    a1, a2, a3, a4 = db.rating.alpha
    return AdaptationConfig(
        weights=PreshapeWeights(contacts=a1, region=a2, constraints=a3, joint_limits=a4),
        threshold=db.rating.qp_threshold,
        contact_tolerance=base.contact_tolerance,
        reach_radius=base.reach_radius,
        ik_restarts=base.ik_restarts,
        allowed_penetration=base.allowed_penetration,
        new_pose_iterations=base.new_pose_iterations,
        new_pose_candidates=base.new_pose_candidates,
        merge_distance=base.merge_distance,
        reach_in=base.reach_in,
        clearance=base.clearance,
    )


def preshape_input(db: TemplateDatabase, category: ObjectCategory, preshape: Preshape, scene: Scene, pose: TablePose) -> PreshapeInput:
    """One database preshape as phase-2 input, with size(F) over its manipulations M_f."""
    anchors = scene_anchors(scene)
    depth = object_depth(scene, pose)
    size = sum(
        relative_size(db.regions[m.final_region], anchors, db.rating.size_reference_area, depth)
        for m in db.final_manipulations(category, preshape)
    )
    hands = tuple(
        HandInput(
            side=hand.hand,
            hand_config=dict(hand.c),
            template=StartingPoseTemplate(
                surface_position=hand.pose.x_s, offset=hand.pose.f, example_dims=hand.pose.d,
                roll_axis=hand.pose.r, yaw_axis=hand.pose.w,
                modes=tuple(tuple(hand.pose.retarget[axis]) for axis in ("x", "y", "z")),  # type: ignore[arg-type]
            ),
        )
        for hand in preshape.hands
    )
    min_contacts = int(preshape.constraint("fingertip_contact", 2) or 2)
    return PreshapeInput(name=preshape.name, hands=hands, region_size=size, min_contacts=min_contacts)


def category_inputs(db: TemplateDatabase, category: ObjectCategory, scene: Scene, pose: TablePose) -> list[PreshapeInput]:
    """All preshapes of a category whose hands the robot has."""
    sides = set(scene.robot.sides)
    return [preshape_input(db, category, p, scene, pose) for p in category.preshapes if set(p.hand_names) <= sides]

"""Context knowledge of the pre-grasp strategy (paper §4.1): categories, preshapes, manipulations,
grasp types and final regions, stored as TOML (`data/templates.toml`) and validated on load."""

from pregrasp.knowledge.hand_limits import shadow_hand_couplings, shadow_hand_joint_limits
from pregrasp.knowledge.loader import default_database_path, load_database, parse_database, validate_file
from pregrasp.knowledge.regions import FinalRegion, RegionBounds, SceneAnchors, region_area, relative_size, resolve_region
from pregrasp.knowledge.schema import (
    Constraint,
    GraspType,
    HandPreshape,
    Manipulation,
    ObjectCategory,
    Preshape,
    RatingWeights,
    StartingPose,
    TemplateDatabase,
    hand_pose_in_object,
    palm_rotation,
    shoulder_alignment,
)

__all__ = [
    "Constraint", "FinalRegion", "GraspType", "HandPreshape", "Manipulation", "ObjectCategory", "Preshape",
    "RatingWeights", "RegionBounds", "SceneAnchors", "StartingPose", "TemplateDatabase",
    "default_database_path", "hand_pose_in_object", "load_database", "palm_rotation", "parse_database",
    "region_area", "relative_size", "resolve_region", "shadow_hand_couplings", "shadow_hand_joint_limits",
    "shoulder_alignment", "validate_file",
]

"""Deterministic shortcut smoothing of a joint-space path.

Random shortcutting (Geraerts & Overmars 2007, "partial" variant on points of the path, not
only its vertices): draw two arc-length positions s₁ < s₂ on the path with a seeded numpy
Generator, and if the straight segment between the path points p(s₁) and p(s₂) is
collision-free (at the checker's resolution) replace the sub-path between them by it. A
replacement never makes the path longer (triangle inequality). Each such shortcut adds up to
two waypoints, and the timed trajectory stops at every waypoint, so a greedy pass then drops
every waypoint whose neighbours can be joined directly (`reduce_vertices`), and finally the
waypoints where the path goes straight on.
"""

from __future__ import annotations

import numpy as np

from pregrasp.motion.validity import SubspaceChecker

COLLINEAR_TOLERANCE = 1e-6  # rad: waypoints this close to the chord of their neighbours are removed


def path_length(waypoints: np.ndarray) -> float:
    """Euclidean joint-space length Σ ‖q[k+1] − q[k]‖ (rad)."""
    return float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())


def _point_at(waypoints: np.ndarray, cumulative: np.ndarray, s: float) -> tuple[int, np.ndarray]:
    """The segment index k (waypoints[k] → waypoints[k+1]) holding arc length s, and p(s)."""
    k = int(np.clip(np.searchsorted(cumulative, s, side="right") - 1, 0, len(waypoints) - 2))
    span = cumulative[k + 1] - cumulative[k]
    u = 0.0 if span <= 0 else (s - cumulative[k]) / span
    return k, waypoints[k] + u * (waypoints[k + 1] - waypoints[k])


def shortcut(checker: SubspaceChecker, waypoints: np.ndarray, *, attempts: int = 20, seed: int = 0) -> np.ndarray:
    """The path after `attempts` seeded random shortcut attempts and collinear-point removal.

    The end points are kept exactly; the same path, checker state and seed give the same result.
    """
    path = np.asarray(waypoints, dtype=float).copy()
    rng = np.random.default_rng(seed)
    for _ in range(attempts):
        if len(path) < 3:
            break
        cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        s1, s2 = np.sort(rng.uniform(0.0, cumulative[-1], size=2))
        k1, p1 = _point_at(path, cumulative, s1)
        k2, p2 = _point_at(path, cumulative, s2)
        if k1 == k2:
            continue  # both on one segment: nothing to gain
        if not checker.segment_valid(p1, p2):
            continue
        head = path[: k1 + 1] if np.allclose(p1, path[k1], atol=1e-12) else np.vstack([path[: k1 + 1], p1])
        tail = path[k2 + 1 :] if np.allclose(p2, path[k2 + 1], atol=1e-12) else np.vstack([p2, path[k2 + 1 :]])
        path = np.vstack([head, tail])
    return remove_collinear(reduce_vertices(checker, path))


def reduce_vertices(checker: SubspaceChecker, waypoints: np.ndarray) -> np.ndarray:
    """Greedy, in order: skip waypoint k when the segment from the last kept waypoint to
    waypoint k+1 is valid. Every segment of the result was checked (or is one of the input's)."""
    path = np.asarray(waypoints, dtype=float)
    if len(path) <= 2:
        return path.copy()
    kept = [path[0]]
    for k in range(1, len(path) - 1):
        if not checker.segment_valid(kept[-1], path[k + 1]):
            kept.append(path[k])
    kept.append(path[-1])
    return np.array(kept)


def remove_collinear(waypoints: np.ndarray, tolerance: float = COLLINEAR_TOLERANCE) -> np.ndarray:
    """Drop waypoints that lie on the segment between their kept neighbours (within
    `tolerance`, rad) and duplicates. The path as a point set moves by a few × `tolerance` at
    most (µm at the fingertips), far below the collision tolerance, so no re-check is needed."""
    path = np.asarray(waypoints, dtype=float)
    if len(path) <= 2:
        return path.copy()
    kept = [path[0]]
    for k in range(1, len(path) - 1):
        a, b, c = kept[-1], path[k], path[k + 1]
        if _off_chord(a, b, c) > tolerance:
            kept.append(b)
    kept.append(path[-1])
    return np.array(kept)


def _off_chord(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Distance of b from the segment a–c (so b between a and c, on the line, gives 0)."""
    chord = c - a
    length2 = float(chord @ chord)
    if length2 == 0.0:
        return float(np.linalg.norm(b - a))
    u = float(np.clip((b - a) @ chord / length2, 0.0, 1.0))
    return float(np.linalg.norm(b - (a + u * chord)))

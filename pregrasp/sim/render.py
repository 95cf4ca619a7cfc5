"""Offscreen rendering on the CPU (MuJoCo with EGL or OSMesa) of a scene state to images.

`MUJOCO_GL` must be chosen before `mujoco` is imported; `pregrasp.cli` sets it to `egl` unless
the user set it. The camera looks at the point between the object and the acting hand so that
both are in view.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pregrasp.errors import OutputPathError


@dataclass(frozen=True)
class CameraView:
    """A free camera: the point it looks at, its distance (m), azimuth and elevation (deg)."""

    lookat: tuple[float, float, float]
    distance: float = 1.3
    azimuth: float = 25.0
    elevation: float = -42.0

    def to_mjv(self) -> mujoco.MjvCamera:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance = self.distance
        camera.azimuth = self.azimuth
        camera.elevation = self.elevation
        return camera


def view_of(points: Sequence[np.ndarray], margin: float = 0.6, azimuth: float = 25.0, elevation: float = -42.0) -> CameraView:
    """A view that frames the given world points (e.g. the object and the palm)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    span = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    return CameraView(tuple(centre), distance=max(1.2, 1.6 * span + margin), azimuth=azimuth, elevation=elevation)


@contextmanager
def renderer(model: mujoco.MjModel, width: int = 960, height: int = 720) -> Iterator[mujoco.Renderer]:
    """An offscreen renderer, closed on exit (frees the GL context)."""
    try:
        r = mujoco.Renderer(model, height=height, width=width)
    except Exception as error:  # GL back-ends fail with assorted exception types
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        raise RuntimeError(
            f"offscreen rendering failed with MUJOCO_GL={backend}: {error}; install Mesa EGL "
            "(apt-get install libegl1 libegl-mesa0) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or osmesa"
        ) from None
    try:
        yield r
    finally:
        r.close()


def render_frame(r: mujoco.Renderer, data: mujoco.MjData, view: CameraView) -> np.ndarray:
    """One RGB frame (height, width, 3) uint8 of `data` from `view` (its kinematics must be current)."""
    r.update_scene(data, camera=view.to_mjv())
    return r.render().copy()


def check_output_path(path: str | Path, suffixes: Sequence[str], force: bool) -> Path:
    """Validate an output path before any work: known suffix, existing folder, no clobbering."""
    out = Path(path)
    if out.suffix.lower() not in suffixes:
        raise OutputPathError(f"--out {out}: unsupported file type '{out.suffix}'; use one of {', '.join(suffixes)}")
    if not out.parent.exists() and str(out.parent) not in ("", "."):
        raise OutputPathError(f"--out {out}: folder '{out.parent}' does not exist; create it first")
    if out.exists() and not force:
        raise OutputPathError(f"--out {out}: file exists; pass --force to overwrite it")
    return out


def save_png(image: np.ndarray, path: Path) -> None:
    """Write an RGB image atomically (a temporary file renamed into place)."""
    from PIL import Image

    tmp = path.with_name(f".{path.name}.tmp")
    Image.fromarray(image).save(tmp, format="PNG")
    os.replace(tmp, path)

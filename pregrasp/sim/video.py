"""Pictures and videos of plans and executions, offscreen on the CPU: PNG key frames, GIF, MP4."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

from pregrasp.sim.render import CameraView, render_frame, renderer

VIDEO_SUFFIXES = (".png", ".gif", ".mp4")


def write_frames(model: mujoco.MjModel, states: Iterable[mujoco.MjData], view: CameraView, out: Path, fps: float,
                 width: int = 640, height: int = 480) -> int:
    """Render each state and write them: a PNG gets a strip of up to six key frames, a GIF or an
    MP4 every frame. Written to a temporary file, then renamed into place. Returns the frame count."""
    images = []
    with renderer(model, width, height) as r:
        for data in states:
            images.append(render_frame(r, data, view))
    if not images:
        raise ValueError("no frames to write")
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    suffix = out.suffix.lower()
    if suffix == ".png":
        picks = np.linspace(0, len(images) - 1, min(6, len(images))).round().astype(int)
        strip = np.concatenate([images[i] for i in picks], axis=1)
        imageio.imwrite(tmp, strip, format="png")
    elif suffix == ".gif":
        imageio.mimsave(tmp, images, format="gif", duration=1.0 / fps, loop=0)
    else:
        with imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", quality=7, macro_block_size=1) as writer:
            for image in images:
                writer.append_data(image)
    os.replace(tmp, out)
    return len(images)

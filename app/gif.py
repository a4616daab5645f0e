"""Write frames of a policy rollout as an animated GIF."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ddpg.checkpoints.atomic import atomic_write


def write_gif(frames: Iterable[np.ndarray], path: Path, *, fps: int = 30, width: int = 320) -> int:
    """Downscaled to ``width`` pixels, written atomically; returns the frame count."""
    from PIL import Image

    images = []
    for rgb in frames:
        image = Image.fromarray(rgb)
        if image.width > width:
            image = image.resize((width, round(image.height * width / image.width)))
        images.append(image.convert("P", palette=Image.Palette.ADAPTIVE))
    if not images:
        raise ValueError("no frames to write")
    with atomic_write(path) as f:
        images[0].save(f, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
    return len(images)

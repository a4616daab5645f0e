"""Write frames of a policy rollout as an animated GIF."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np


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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return len(images)

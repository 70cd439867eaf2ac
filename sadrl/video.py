"""Writing frames as a video: GIF (Pillow, always there) or MP4 (needs the ``video`` extra: moviepy)."""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np

from sadrl.io import atomic_write_bytes

__all__ = ["write_video", "VIDEO_SUFFIXES"]

VIDEO_SUFFIXES = (".gif", ".mp4")


def write_video(frames: list[np.ndarray], path: str | os.PathLike, fps: float = 10.0) -> Path:
    """Write ``(H, W, 3)`` uint8 frames to ``path`` (``.gif`` or ``.mp4``), atomically.

    Raises:
        ValueError: no frames, or a suffix other than ``.gif``/``.mp4``.
        ImportError: ``.mp4`` without moviepy (``pip install "sadrl[video]"``).
    """
    path = Path(path)
    if not frames:
        raise ValueError(f"{path}: no frames to write")
    suffix = path.suffix.lower()
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        buf = io.BytesIO()
        # An adaptive palette per frame; frame time in ms (GIFs count in hundredths of a second).
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], loop=0,
                       duration=max(20, int(round(1000.0 / fps))), optimize=True)
        return atomic_write_bytes(path, buf.getvalue())
    if suffix == ".mp4":
        try:
            from moviepy import ImageSequenceClip
        except ImportError as e:
            raise ImportError(f"{path}: writing MP4 needs moviepy (pip install 'sadrl[video]'); "
                              "or write a .gif") from e
        with tempfile.TemporaryDirectory(dir=path.parent if path.parent.exists() else None) as tmp:
            part = Path(tmp) / path.name
            clip = ImageSequenceClip([np.asarray(f, dtype=np.uint8) for f in frames], fps=fps)
            clip.write_videofile(str(part), codec="libx264", audio=False, logger=None)
            return atomic_write_bytes(path, part.read_bytes())
    raise ValueError(f"{path}: unknown video format {suffix!r}; expected one of {', '.join(VIDEO_SUFFIXES)}")

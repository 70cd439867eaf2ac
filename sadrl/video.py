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

        arrays = [np.asarray(f, dtype=np.uint8) for f in frames]
        images = _shared_palette(arrays)
        # Frame time in ms (GIFs count in hundredths of a second).
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], loop=0,
                       duration=max(20, int(round(1000.0 / fps))), optimize=images[0].mode != "P")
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


def _shared_palette(frames: list[np.ndarray]):
    """The frames as Pillow images: with one exact palette where they hold 256 colours or fewer
    between them (lossless, and a tenth of the time of a palette fitted per frame), else as RGB
    images that the GIF writer fits a palette to, frame by frame."""
    from PIL import Image

    stacked = np.concatenate([f.reshape(-1, 3) for f in frames])[None]
    colours = Image.fromarray(stacked).getcolors(maxcolors=256)
    if colours is None:
        return [Image.fromarray(f) for f in frames]
    keys = np.sort(_packed(np.array([c for _, c in colours])))
    palette = np.stack([keys >> 16, (keys >> 8) & 255, keys & 255], 1).astype(np.uint8).ravel().tolist()
    images = []
    for f in frames:
        index = np.searchsorted(keys, _packed(f))
        image = Image.frombytes("P", (f.shape[1], f.shape[0]), index.astype(np.uint8).tobytes())
        image.putpalette(palette)
        images.append(image)
    return images


def _packed(rgb: np.ndarray) -> np.ndarray:
    """``(..., 3)`` colours as one int64 each, ``r << 16 | g << 8 | b``."""
    rgb = rgb.astype(np.int64)
    return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]

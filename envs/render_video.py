"""Writing of RGB frames to files (:func:`write_frames`): an animated GIF, an H.264 MP4 video or a
directory of PNG files, through imageio. Re-exported by :mod:`.render`.
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence
from typing import Any

import imageio.v3 as iio
import numpy as np
import torch

__all__ = ["write_frames"]


def _frame_arrays(frames: Any) -> list[np.ndarray]:
    """Validate ``frames`` and return them as a list of uint8 ``(H, W, 3)`` arrays."""
    if isinstance(frames, (torch.Tensor, np.ndarray)):
        arr = frames.detach().cpu().numpy() if isinstance(frames, torch.Tensor) else frames
        if arr.dtype != np.uint8:
            raise ValueError(f"frames must have dtype uint8, got {arr.dtype}")
        if arr.ndim != 4 or arr.shape[-1] != 3:
            raise ValueError(f"frames must have shape (T, H, W, 3), got {tuple(arr.shape)}")
        images = list(arr)
    elif isinstance(frames, (list, tuple)):
        images = []
        for i, frame in enumerate(frames):
            if isinstance(frame, torch.Tensor):
                frame = frame.detach().cpu().numpy()
            if not isinstance(frame, np.ndarray):
                raise ValueError(
                    f"frames[{i}] must be a tensor or array, got {type(frame).__name__}"
                )
            if frame.dtype != np.uint8:
                raise ValueError(f"frames[{i}] must have dtype uint8, got {frame.dtype}")
            if frame.ndim != 3 or frame.shape[-1] != 3:
                raise ValueError(f"frames[{i}] must have shape (H, W, 3), got {tuple(frame.shape)}")
            images.append(frame)
    else:
        raise ValueError(f"frames must be a tensor, array or list, got {type(frames).__name__}")
    if not images:
        raise ValueError("frames is empty")
    return [np.ascontiguousarray(im) for im in images]


def write_frames(
    frames: torch.Tensor | np.ndarray | Sequence[torch.Tensor | np.ndarray],
    path: str | os.PathLike[str],
    fps: float = 4,
) -> list[pathlib.Path]:
    """Write RGB frames as an animated GIF, an MP4 video or a directory of PNG files.

    If ``path`` is an existing directory or has no suffix, the frames are written into it
    (created if needed) as ``frame_000.png``, ``frame_001.png``, ... (more digits when
    there are over 1000 frames).  If it ends with ``.gif``, an animated GIF is written
    that loops forever at ``fps`` frames per second.  Note that GIFs hold at most 256
    colours per frame, and the GIF writer merges identical consecutive frames.  If it ends
    with ``.mp4``, an H.264 video (``yuv420p``, playable in browsers) is written with
    imageio's ffmpeg plugin (the ``imageio-ffmpeg`` package); H.264 needs even sides, so a
    frame of odd height or width gets one more row or column, a copy of its last one.

    Args:
        frames: uint8 ``(T, H, W, 3)`` tensor or array, or a list of uint8 ``(H, W, 3)``
            images (all of one size for a GIF or an MP4).
        path: Output ``.gif`` or ``.mp4`` file, or directory.
        fps: Frames per second of the GIF or video (must be positive).

    Returns:
        ``[path]`` for a GIF or MP4, else the paths of the PNG files in frame order.

    Raises:
        ValueError: If ``frames`` has a wrong dtype or shape, ``fps`` is not positive, or
            ``path`` has a suffix other than ``.gif`` and ``.mp4``.

    Examples:
        >>> import tempfile, torch
        >>> frames = torch.zeros(3, 8, 8, 3, dtype=torch.uint8)
        >>> frames[1] = 128
        >>> frames[2] = 255
        >>> out = tempfile.mkdtemp()
        >>> [p.name for p in write_frames(frames, out + "/run.gif")]
        ['run.gif']
        >>> [p.name for p in write_frames(frames, out + "/run.mp4")]
        ['run.mp4']
        >>> [p.name for p in write_frames(frames, out + "/pngs")]
        ['frame_000.png', 'frame_001.png', 'frame_002.png']
    """
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    if path.is_dir() or suffix == "":
        mode = "png"
    elif suffix in (".gif", ".mp4"):
        mode = suffix[1:]
    else:
        raise ValueError(
            f"unknown suffix {path.suffix!r} in {str(path)!r}: use '.gif', '.mp4' or a directory"
        )
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    images = _frame_arrays(frames)

    if mode in ("gif", "mp4"):
        if len({im.shape for im in images}) > 1:
            raise ValueError(
                f"{mode.upper()} frames must share one shape, "
                f"got {sorted({im.shape for im in images})}"
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        stack = np.stack(images)
        if mode == "gif":
            duration_ms = max(1, round(1000.0 / fps))
            iio.imwrite(path, stack, extension=".gif", duration=duration_ms, loop=0)
        else:
            _, h, w, _ = stack.shape
            stack = np.pad(stack, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            iio.imwrite(
                path, stack, plugin="FFMPEG", fps=fps, codec="libx264", quality=8,
                pixelformat="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
            )  # fmt: skip
        return [path]

    path.mkdir(parents=True, exist_ok=True)
    n_digits = max(3, len(str(len(images) - 1)))
    paths = []
    for i, image in enumerate(images):
        file = path / f"frame_{i:0{n_digits}d}.png"
        iio.imwrite(file, image, extension=".png")
        paths.append(file)
    return paths

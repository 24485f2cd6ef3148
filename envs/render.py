"""Rendering helpers for batched grid worlds: RGB frames, ANSI text and GIF/PNG output.

Grids follow the convention of the environments in this package: a long tensor indexed
``grid[b, x, y]`` whose values ``0 .. n_kinds - 1`` are object kinds and whose value
``n_kinds`` marks an empty cell.  The agent is not stored in the grid; it is given by its
position ``(x, y)`` and its facing direction (0 down / y-1, 1 up / y+1, 2 left / x-1,
3 right / x+1).

Images are drawn with ``y`` increasing upward (image row 0 is ``y = H - 1``) and ``x``
increasing to the right.  Everything on the RGB path is built with tensor indexing, so a
whole batch of environments is rendered without a Python loop over batch rows.

Examples:
    >>> import torch
    >>> grid = torch.full((2, 5, 5), 3)  # 3 kinds, all cells empty
    >>> grid[:, 0, 0] = 1
    >>> img = grid_rgb(grid, torch.tensor([[2, 2], [4, 4]]), torch.tensor([0, 3]), n_kinds=3)
    >>> img.shape, img.dtype
    (torch.Size([2, 60, 60, 3]), torch.uint8)
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import imageio.v3 as iio
import numpy as np
import torch

from .palette import (
    AGENT_COLOR,
    AGENT_GLYPHS,
    BACKGROUND_COLOR,
    KIND_COLORS,
    MARK_COLOR,
    STRIP_COLOR,
    TEXT_COLOR,
    palette,
    rgb_to_ansi256,
)
from .raster import grid_rgb

__all__ = [
    "AGENT_COLOR",
    "AGENT_GLYPHS",
    "BACKGROUND_COLOR",
    "KIND_COLORS",
    "MARK_COLOR",
    "STRIP_COLOR",
    "TEXT_COLOR",
    "grid_ansi",
    "grid_rgb",
    "palette",
    "rgb_to_ansi256",
    "write_frames",
]

# --------------------------------------------------------------------------- grid_ansi


def _to_list(x: Any) -> Any:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().tolist()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def grid_ansi(
    grid: torch.Tensor,
    agent_pos: torch.Tensor | Sequence[int],
    agent_dir: torch.Tensor | int,
    glyphs: str | Mapping[int, str],
    *,
    empty: str = ".",
    inventory: torch.Tensor | Sequence[float] | None = None,
    kind_names: Sequence[str] | None = None,
    color: bool = True,
    n_kinds: int | None = None,
) -> str:
    """Render one grid world as text, optionally coloured with ANSI 256-colour codes.

    One character per cell, no separators; the first line is ``y = H - 1`` and the
    character at column ``x`` of line ``H - 1 - y`` shows cell ``(x, y)``.  The agent is
    drawn as ``'v'``, ``'^'``, ``'<'`` or ``'>'`` (down, up, left, right), in bold when
    ``color`` is true.  With ``color`` true, each kind's glyph is wrapped in the ANSI code
    nearest to its :func:`palette` colour.  Kinds without a glyph are drawn as ``'?'``.

    If ``inventory`` is given, a last line lists ``name:count`` for every non-zero count,
    separated by spaces (``(empty)`` when all are zero); ``name`` is ``kind_names[k]``, or
    the kind's glyph when ``kind_names`` is not given.

    Args:
        grid: Integer ``(W, H)`` grid indexed ``[x, y]``; ``n_kinds`` means empty.
        agent_pos: ``(x, y)`` of the agent.
        agent_dir: Facing direction, 0 down, 1 up, 2 left, 3 right.
        glyphs: One character per kind: a string (``glyphs[k]`` for kind ``k``) or a
            mapping from kind index to character.
        empty: Character for empty cells.
        inventory: Optional counts ``(n_kinds,)``.
        kind_names: Optional names of the kinds, used in the inventory line.
        color: Whether to add ANSI colour codes.
        n_kinds: Number of kinds (the grid value meaning empty).  Defaults to the length
            of ``inventory``, else of ``kind_names``, else of a string ``glyphs``, else the
            largest key of a mapping ``glyphs`` plus one.

    Returns:
        The text, lines joined by ``"\\n"`` without a trailing newline.

    Raises:
        ValueError: If a shape, glyph or value is invalid.

    Examples:
        >>> import torch
        >>> grid = torch.full((3, 2), 2)
        >>> grid[0, 1] = 0
        >>> print(grid_ansi(grid, (2, 0), 3, "#w", color=False))
        #..
        ..>
        >>> print(grid_ansi(grid, (2, 0), 1, {0: "#"}, n_kinds=2, color=False,
        ...                 inventory=[0, 2], kind_names=["wall", "wood"]))
        #..
        ..^
        wood:2
    """
    cells = _to_list(grid)
    if not cells or not isinstance(cells[0], list):
        raise ValueError(f"grid must be a 2-D (W, H) grid, got {grid!r}")
    width, height = len(cells), len(cells[0])
    ax, ay = (int(v) for v in _to_list(agent_pos))
    direction = int(_to_list(agent_dir))
    if not 0 <= direction <= 3:
        raise ValueError(f"agent_dir must lie in 0..3, got {direction}")
    if not (0 <= ax < width and 0 <= ay < height):
        raise ValueError(f"agent_pos {(ax, ay)} outside the {width}x{height} grid")
    glyph_map = dict(enumerate(glyphs)) if isinstance(glyphs, str) else dict(glyphs)
    inv = None if inventory is None else [float(v) for v in _to_list(inventory)]
    if n_kinds is None:
        if inv is not None:
            n_kinds = len(inv)
        elif kind_names is not None:
            n_kinds = len(kind_names)
        elif isinstance(glyphs, str):
            n_kinds = len(glyphs)
        else:
            n_kinds = max(glyph_map, default=-1) + 1
    for ch in [empty, *glyph_map.values()]:
        if len(ch) != 1:
            raise ValueError(f"glyphs must be single characters, got {ch!r}")
    if inv is not None and len(inv) != n_kinds:
        raise ValueError(f"inventory must have {n_kinds} entries, got {len(inv)}")

    codes = [rgb_to_ansi256(rgb) for rgb in palette(n_kinds).tolist()]
    reset = "\x1b[0m"

    def paint(text: str, kind: int) -> str:
        return f"\x1b[38;5;{codes[kind]}m{text}{reset}" if color else text

    lines = []
    for y in range(height - 1, -1, -1):
        row = []
        for x in range(width):
            value = int(cells[x][y])
            if x == ax and y == ay:
                glyph = AGENT_GLYPHS[direction]
                row.append(f"\x1b[1m{glyph}{reset}" if color else glyph)
            elif value == n_kinds:
                row.append(empty)
            elif 0 <= value < n_kinds:
                row.append(paint(glyph_map.get(value, "?"), value))
            else:
                raise ValueError(f"grid value {value} at {(x, y)} outside 0..{n_kinds}")
        lines.append("".join(row))

    if inv is not None:
        entries = []
        for k, count in enumerate(inv):
            if count != 0:
                name = kind_names[k] if kind_names is not None else glyph_map.get(k, "?")
                entries.append(f"{paint(name, k)}:{count:g}")
        lines.append(" ".join(entries) if entries else "(empty)")
    return "\n".join(lines)


# --------------------------------------------------------------------------- write_frames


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
    """Write RGB frames as an animated GIF or as a directory of PNG files.

    If ``path`` is an existing directory or has no suffix, the frames are written into it
    (created if needed) as ``frame_000.png``, ``frame_001.png``, ... (more digits when
    there are over 1000 frames).  If it ends with ``.gif``, an animated GIF is written
    that loops forever at ``fps`` frames per second.  Note that GIFs hold at most 256
    colours per frame, and the GIF writer merges identical consecutive frames.

    Args:
        frames: uint8 ``(T, H, W, 3)`` tensor or array, or a list of uint8 ``(H, W, 3)``
            images (all of one size for a GIF).
        path: Output ``.gif`` file or directory.
        fps: Frames per second of the GIF (must be positive).

    Returns:
        ``[path]`` for a GIF, else the paths of the PNG files in frame order.

    Raises:
        ValueError: If ``frames`` has a wrong dtype or shape, ``fps`` is not positive, or
            ``path`` has a suffix other than ``.gif``.

    Examples:
        >>> import tempfile, torch
        >>> frames = torch.zeros(3, 8, 8, 3, dtype=torch.uint8)
        >>> frames[1] = 128
        >>> frames[2] = 255
        >>> out = tempfile.mkdtemp()
        >>> [p.name for p in write_frames(frames, out + "/run.gif")]
        ['run.gif']
        >>> [p.name for p in write_frames(frames, out + "/pngs")]
        ['frame_000.png', 'frame_001.png', 'frame_002.png']
    """
    path = pathlib.Path(path)
    if path.is_dir() or path.suffix == "":
        mode = "png"
    elif path.suffix.lower() == ".gif":
        mode = "gif"
    else:
        raise ValueError(
            f"unknown suffix {path.suffix!r} in {str(path)!r}: use '.gif' or a directory"
        )
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    images = _frame_arrays(frames)

    if mode == "gif":
        if len({im.shape for im in images}) > 1:
            raise ValueError(
                f"GIF frames must share one shape, got {sorted({im.shape for im in images})}"
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        duration_ms = max(1, round(1000.0 / fps))
        iio.imwrite(path, np.stack(images), extension=".gif", duration=duration_ms, loop=0)
        return [path]

    path.mkdir(parents=True, exist_ok=True)
    n_digits = max(3, len(str(len(images) - 1)))
    paths = []
    for i, image in enumerate(images):
        file = path / f"frame_{i:0{n_digits}d}.png"
        iio.imwrite(file, image, extension=".png")
        paths.append(file)
    return paths

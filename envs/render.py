"""Rendering helpers for batched task worlds: RGB frames, annotated frames, ANSI text and
GIF/MP4/PNG output.

Grids follow the convention of the environments in this package: a long tensor indexed
``grid[b, x, y]`` whose values ``0 .. n_kinds - 1`` are object kinds and whose value
``n_kinds`` marks an empty cell.  The agent is not stored in the grid; it is given by its
position ``(x, y)`` and its facing direction (0 down / y-1, 1 up / y+1, 2 left / x-1,
3 right / x+1).

Images are drawn with ``y`` increasing upward (image row 0 is ``y = H - 1``) and ``x``
increasing to the right.  Everything on the RGB path is built with tensor indexing, so a
whole batch of environments is rendered without a Python loop over batch rows.

:func:`annotate_frames` puts a board image beside what a person needs to read it: the task, the
sketch with the current subtask highlighted (paper §3), the inventory as counts and a legend of
the board's icons.  Only the text is laid out per row; the pixels of each panel line are drawn
for the whole batch at once.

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
    DONE_COLOR,
    HIGHLIGHT_COLOR,
    KIND_COLORS,
    MARK_COLOR,
    PANEL_COLOR,
    RULE_COLOR,
    STRIP_COLOR,
    TEXT_COLOR,
    palette,
    rgb_to_ansi256,
)
from .raster import draw_text, grid_rgb, kind_icons, text_width

__all__ = [
    "AGENT_COLOR",
    "AGENT_GLYPHS",
    "BACKGROUND_COLOR",
    "KIND_COLORS",
    "MARK_COLOR",
    "STRIP_COLOR",
    "TEXT_COLOR",
    "ICON_PX",
    "annotate_frames",
    "grid_ansi",
    "grid_rgb",
    "kind_icons",
    "palette",
    "rgb_to_ansi256",
    "sketch_view",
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


# --------------------------------------------------------------------------- annotate_frames

_MARGIN = 14  # px around the board, the panel and the legend
ICON_PX = 22  # side of the inventory and legend icons
_PITCH = 28  # px per panel line
_HEAD_PX, _TITLE_PX, _LINE_PX = 13, 20, 16  # font sizes: headings, the task name, the rest


def _fill(canvas: torch.Tensor, rows: torch.Tensor, y: int, x: int, h: int, w: int, rgb) -> None:
    """Paint the box ``[y, y + h) x [x, x + w)`` of the images where ``rows`` (bool ``(B,)``)."""
    box = canvas[:, y : y + h, x : x + w]
    color = torch.tensor(rgb, dtype=torch.uint8, device=canvas.device)
    canvas[:, y : y + h, x : x + w] = torch.where(rows[:, None, None, None], color, box)


def _paste(canvas: torch.Tensor, tiles: torch.Tensor, rows: torch.Tensor, y: int, x: int) -> None:
    """Paste ``tiles[b]`` (uint8 ``(B, s, s, 3)``) at ``(y, x)`` of the images where ``rows``."""
    s = tiles.shape[1]
    box = canvas[:, y : y + s, x : x + s]
    canvas[:, y : y + s, x : x + s] = torch.where(rows[:, None, None, None], tiles, box)


def _sketch_lines(
    canvas: torch.Tensor,
    sketches: Sequence[Sequence[str]],
    steps: list[int | None],
    length: int,
    y: int,
    x: int,
    width: int,
) -> None:
    """The sketch, one subtask per line: done ones ticked in grey, the current one on a bar."""
    dev = canvas.device
    for i in range(length):
        names = [f"{i + 1}  {sk[i]}" if i < len(sk) else "" for sk in sketches]
        here = torch.tensor([st is not None and st == i for st in steps], device=dev)
        done = [st is not None and i < min(st, len(sk)) for st, sk in zip(steps, sketches)]
        top = y + i * _PITCH
        _fill(canvas, here, top, x, _PITCH - 4, width, HIGHLIGHT_COLOR)
        text_y = top + 2
        shade = torch.tensor([DONE_COLOR if d else TEXT_COLOR for d in done], dtype=torch.uint8)
        plain = [n if not h else "" for n, h in zip(names, here.tolist())]
        bold = [n if h else "" for n, h in zip(names, here.tolist())]
        marks = ["▶" if h else ("✓" if d else "") for h, d in zip(here.tolist(), done)]
        draw_text(canvas, marks, text_y, x + 6, _LINE_PX, shade.to(dev), bold=True)
        draw_text(canvas, plain, text_y, x + 28, _LINE_PX, shade.to(dev), max_width=width - 30)
        draw_text(canvas, bold, text_y, x + 28, _LINE_PX, bold=True, max_width=width - 30)


def _inventory_lines(
    canvas: torch.Tensor,
    inventory: torch.Tensor,
    icons: torch.Tensor,
    names: Sequence[str],
    n_lines: int,
    y: int,
    x: int,
    width: int,
) -> None:
    """Held kinds as icon + ``name ×count`` in two columns, ``+n more`` in the last slot."""
    counts = inventory.round().long().cpu()
    held = [[(k, int(c)) for k, c in enumerate(row.tolist()) if c > 0] for row in counts]
    n_slots, col_w = 2 * n_lines, width // 2
    dev = canvas.device
    for j in range(n_slots):
        kinds, texts = [], []
        for items in held:
            if j == n_slots - 1 and len(items) > n_slots:
                kinds.append(-1)
                texts.append(f"+{len(items) - n_slots + 1} more")
            elif j < len(items):
                kinds.append(items[j][0])
                texts.append(f"{names[items[j][0]]} ×{items[j][1]}")
            else:
                kinds.append(-1)
                texts.append("(nothing held)" if j == 0 else "")
        kind = torch.tensor(kinds, device=dev)
        top, left = y + (j // 2) * _PITCH, x + (j % 2) * col_w
        _paste(canvas, icons.to(dev)[kind.clamp(min=0)], kind >= 0, top, left)
        shade = torch.tensor(
            [TEXT_COLOR if k >= 0 else DONE_COLOR for k in kinds], dtype=torch.uint8, device=dev
        )
        draw_text(canvas, texts, top + 2, left + ICON_PX + 6, _LINE_PX, shade,
                  max_width=col_w - ICON_PX - 10)  # fmt: skip


def annotate_frames(
    board: torch.Tensor,
    tasks: Sequence[str],
    sketches: Sequence[Sequence[str]],
    steps: torch.Tensor | Sequence[int | None] | None = None,
    *,
    legend: Sequence[tuple[str, torch.Tensor]] = (),
    inventory: torch.Tensor | None = None,
    item_icons: torch.Tensor | None = None,
    item_names: Sequence[str] | None = None,
    status: Sequence[str] | None = None,
    max_sketch_len: int | None = None,
    panel_px: int = 300,
) -> torch.Tensor:
    """Frames that a person reads at a glance: the board, a panel beside it, a legend below.

    The panel shows the task name, an optional status line, the sketch (paper §3) one subtask
    per line, with the subtasks done ticked and greyed and the current one bold on a yellow bar,
    and the inventory as icons with counts. The legend maps each icon to its name. The frame's
    size depends only on the shapes and on ``max_sketch_len``, ``len(legend)`` and the number of
    item kinds, so the frames of one run stack into a video.

    Args:
        board: uint8 ``(B, Hb, Wb, 3)`` board images (e.g. from :func:`grid_rgb`).
        tasks: ``B`` task names.
        sketches: ``B`` sketches, each a sequence of subtask names.
        steps: ``B`` current subtask indices (an index past the sketch: all done; ``None``, for
            the whole batch or a row: not known, nothing highlighted).
        legend: ``(name, icon)`` pairs, icons uint8 ``(ICON_PX, ICON_PX, 3)``.
        inventory: Optional ``(B, K)`` counts; kinds with a positive (rounded) count are listed.
        item_icons: uint8 ``(K', ICON_PX, ICON_PX, 3)`` icons, ``K' >= K``, needed with
            ``inventory``.
        item_names: ``K`` names, needed with ``inventory``.
        status: Optional ``B`` short texts shown under the task name (``"\\n"`` splits lines).
        max_sketch_len: Sketch lines to make room for (default: the longest of ``sketches``).
        panel_px: Width of the panel in pixels.

    Returns:
        uint8 ``(B, H, W, 3)`` frames on ``board``'s device.

    Raises:
        ValueError: If the lengths or shapes do not match.

    Examples:
        >>> import torch
        >>> board = torch.zeros(2, 100, 100, 3, dtype=torch.uint8)
        >>> icon = torch.full((22, 22, 3), 200, dtype=torch.uint8)
        >>> frames = annotate_frames(board, ["make plank"] * 2, [["get_wood", "use_toolshed"]] * 2,
        ...                          [0, 1], legend=[("wood", icon)])
        >>> frames.shape[0], frames.shape[-1], bool((frames[0] != frames[1]).any())
        (2, 3, True)
    """
    board = torch.as_tensor(board)
    if board.dim() != 4 or board.shape[-1] != 3 or board.dtype != torch.uint8:
        raise ValueError(
            f"board must be uint8 (B, H, W, 3), got {board.dtype} {tuple(board.shape)}"
        )
    batch, bh, bw, _ = board.shape
    dev = board.device
    if len(tasks) != batch or len(sketches) != batch:
        raise ValueError(f"got {len(tasks)} tasks and {len(sketches)} sketches for {batch} boards")
    if steps is None:
        steps = [None] * batch
    steps = [None if s is None else int(s) for s in _to_list(steps)]
    if len(steps) != batch:
        raise ValueError(f"got {len(steps)} sketch steps for {batch} boards")
    if status is not None and len(status) != batch:
        raise ValueError(f"got {len(status)} status lines for {batch} boards")
    if inventory is not None:
        inventory = torch.as_tensor(inventory)
        if item_icons is None or item_names is None:
            raise ValueError("inventory needs item_icons and item_names")
        if inventory.shape != (batch, len(item_names)) or item_icons.shape[0] < len(item_names):
            raise ValueError(
                f"inventory {tuple(inventory.shape)}, {len(item_names)} item names and "
                f"{item_icons.shape[0]} item icons do not match {batch} boards"
            )
    icon_shape = (ICON_PX, ICON_PX, 3)
    bad = [name for name, icon in legend if tuple(icon.shape) != icon_shape]
    if bad or (item_icons is not None and tuple(item_icons.shape[1:]) != icon_shape):
        raise ValueError(f"legend and item icons must have shape {icon_shape}; wrong: {bad}")
    length = max([len(sk) for sk in sketches] + [max_sketch_len or 0])

    m, x0, width = _MARGIN, bw + 2 * _MARGIN, panel_px
    y_task = m + 18
    status_lines = [line.split("\n") for line in status] if status is not None else []
    n_status = max([0] + [len(lines) for lines in status_lines])
    y_sketch = y_task + 32 + n_status * 22
    y_inv = y_sketch + 20 + length * _PITCH + 10
    n_inv = 0
    top_h = max(bh + 2 * m, y_inv)
    if inventory is not None:
        n_inv = max(2, (bh + m - y_inv - 20) // _PITCH)
        top_h = max(bh + 2 * m, y_inv + 20 + n_inv * _PITCH + m)

    names = [name for name, _ in legend]
    col_w = max([0] + [text_width(n, _LINE_PX) for n in names]) + ICON_PX + 24
    total_w = x0 + width + m
    per_row = max(1, (total_w - 2 * m) // max(1, col_w))
    leg_rows = -(-len(names) // per_row)
    leg_h = 20 + leg_rows * _PITCH + m if names else 0
    canvas = torch.tensor(PANEL_COLOR, dtype=torch.uint8, device=dev).repeat(
        batch, top_h + leg_h, total_w, 1
    )
    canvas[:, m : m + bh, m : m + bw] = board
    every = torch.ones(batch, dtype=torch.bool, device=dev)

    draw_text(canvas, ["TASK"] * batch, m, x0, _HEAD_PX, DONE_COLOR, bold=True)
    draw_text(canvas, list(tasks), y_task, x0, _TITLE_PX, bold=True, max_width=width)
    for i in range(n_status):
        lines = [ln[i] if i < len(ln) else "" for ln in status_lines]
        draw_text(canvas, lines, y_task + 28 + 22 * i, x0, _LINE_PX, DONE_COLOR, max_width=width)
    heads = [
        "SKETCH" if st is None else f"SKETCH  (subtask {min(st + 1, len(sk))} of {len(sk)})"
        for st, sk in zip(steps, sketches)
    ]
    draw_text(canvas, heads, y_sketch, x0, _HEAD_PX, DONE_COLOR, bold=True)
    _sketch_lines(canvas, sketches, steps, length, y_sketch + 20, x0, width)
    if inventory is not None:
        draw_text(canvas, ["INVENTORY"] * batch, y_inv, x0, _HEAD_PX, DONE_COLOR, bold=True)
        _inventory_lines(
            canvas, inventory.to(dev), item_icons, item_names, n_inv, y_inv + 20, x0, width
        )
    if names:
        y_leg = top_h
        _fill(canvas, every, y_leg, m, 1, total_w - 2 * m, RULE_COLOR)
        draw_text(canvas, ["LEGEND"] * batch, y_leg + 6, m, _HEAD_PX, DONE_COLOR, bold=True)
        for i, (name, icon) in enumerate(legend):
            top = y_leg + 26 + (i // per_row) * _PITCH
            left = m + (i % per_row) * col_w
            tile = torch.as_tensor(icon, device=dev).expand(batch, -1, -1, -1)
            _paste(canvas, tile, every, top, left)
            draw_text(canvas, [name] * batch, top + 2, left + ICON_PX + 6, _LINE_PX)
    return canvas


def sketch_view(env: Any) -> tuple[Any, list[str], list[list[str]], list[int] | None, int]:
    """What the frames of ``env``'s rows say about the task: the world, then per row the task
    name, its sketch, the sketch pointer, and the longest sketch of the table.

    ``env`` is a world whose ``rules.tasks`` have ``name`` and ``sketch`` (the pointer is then
    ``None``: the world does not know it), or a sketch layer over one (it has ``world``,
    ``task``, ``task_names``, ``sketches``, ``sketch_step`` and ``max_sketch_len``).
    """
    if hasattr(env, "sketch_step"):
        names = [env.task_names[int(t)] for t in env.task.cpu()]
        sketches = [list(env.sketches[n]) for n in names]
        return env.world, names, sketches, env.sketch_step.cpu().tolist(), env.max_sketch_len
    table = env.rules.tasks
    rows = [table[int(t)] for t in env.task.cpu()]
    length = max(len(t.sketch) for t in table)
    return env, [t.name for t in rows], [list(t.sketch) for t in rows], None, length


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

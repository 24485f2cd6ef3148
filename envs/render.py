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

This module holds the annotated frames; the ANSI text views live in :mod:`.render_ansi`, the file
output in :mod:`.render_video` and the pixels in :mod:`.raster`, their public names re-exported
here.

Examples:
    >>> import torch
    >>> grid = torch.full((2, 5, 5), 3)  # 3 kinds, all cells empty
    >>> grid[:, 0, 0] = 1
    >>> img = grid_rgb(grid, torch.tensor([[2, 2], [4, 4]]), torch.tensor([0, 3]), n_kinds=3)
    >>> img.shape, img.dtype
    (torch.Size([2, 60, 60, 3]), torch.uint8)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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
from .render_ansi import _to_list, grid_ansi
from .render_video import write_frames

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

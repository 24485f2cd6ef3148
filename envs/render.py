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

import colorsys
import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import imageio.v3 as iio
import numpy as np
import torch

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

# --------------------------------------------------------------------------- colours

#: Hand-picked, visibly distinct colours for the first 20 kinds (uint8, (20, 3)).  The
#: order loosely follows the crafting world's kinds (boundary, toolshed, workbench,
#: factory, water, stone, iron, grass, wood, gold, gem, plank, stick, axe, rope, bed,
#: shears, cloth, bridge, ladder) but any kind list may use it.
KIND_COLORS: torch.Tensor = torch.tensor(
    [
        (96, 96, 110),  # slate
        (205, 55, 55),  # red
        (235, 145, 30),  # orange
        (125, 45, 150),  # purple
        (40, 110, 225),  # blue
        (165, 165, 165),  # light grey
        (60, 150, 150),  # teal
        (70, 175, 60),  # green
        (125, 75, 35),  # brown
        (245, 205, 20),  # yellow
        (0, 215, 205),  # cyan
        (210, 190, 140),  # tan
        (175, 125, 210),  # lavender
        (235, 95, 175),  # pink
        (185, 185, 70),  # olive
        (150, 20, 80),  # maroon
        (120, 225, 150),  # mint
        (255, 140, 110),  # salmon
        (45, 55, 150),  # navy
        (160, 225, 40),  # lime
    ],
    dtype=torch.uint8,
)

#: Colour of empty cells: a light warm grey, distinct from every kind colour.
BACKGROUND_COLOR: tuple[int, int, int] = (236, 236, 228)
#: Colour of the agent's triangle.
AGENT_COLOR: tuple[int, int, int] = (25, 25, 25)
#: Colour of the highlighted border of marked cells.
MARK_COLOR: tuple[int, int, int] = (255, 0, 255)
#: Background colour of the inventory strip.
STRIP_COLOR: tuple[int, int, int] = (250, 250, 247)
#: Colour of the inventory digits.
TEXT_COLOR: tuple[int, int, int] = (20, 20, 20)

#: Text glyph of the agent for each facing direction (down, up, left, right).
AGENT_GLYPHS: str = "v^<>"

_GRID_LINE_SCALE = 3  # grid lines are the cell colour times 3/5
_GRID_LINE_DIV = 5
_INV_DIGITS = 2  # inventory counts are drawn with at most two digits (capped at 99)
_INV_MAX_COUNT = 10**_INV_DIGITS - 1
_MIN_CELL_PX = 4

# 3x5 bitmap font for the digits 0-9, one string of 5 rows of 3 pixels per digit.
_DIGIT_ROWS: tuple[tuple[str, ...], ...] = (
    ("###", "#.#", "#.#", "#.#", "###"),  # 0
    (".#.", "##.", ".#.", ".#.", "###"),  # 1
    ("###", "..#", "###", "#..", "###"),  # 2
    ("###", "..#", "###", "..#", "###"),  # 3
    ("#.#", "#.#", "###", "..#", "..#"),  # 4
    ("###", "#..", "###", "..#", "###"),  # 5
    ("###", "#..", "###", "#.#", "###"),  # 6
    ("###", "..#", "..#", "..#", "..#"),  # 7
    ("###", "#.#", "###", "#.#", "###"),  # 8
    ("###", "#.#", "###", "..#", "###"),  # 9
)


def palette(n_kinds: int) -> torch.Tensor:
    """Return a fixed colour per kind.

    The first 20 colours are the hand-picked :data:`KIND_COLORS`; further colours are
    spread over the hue circle by golden-ratio steps with alternating saturation and
    value, so they stay saturated and never approach :data:`BACKGROUND_COLOR`.

    Args:
        n_kinds: Number of kinds (``>= 0``).

    Returns:
        A new uint8 tensor of shape ``(n_kinds, 3)``; the same ``n_kinds`` always gives
        the same colours, and ``palette(n)`` is a prefix of ``palette(m)`` for ``n <= m``.

    Raises:
        ValueError: If ``n_kinds`` is negative.

    Examples:
        >>> palette(3).shape
        torch.Size([3, 3])
        >>> bool((palette(25)[:20] == KIND_COLORS).all())
        True
    """
    if n_kinds < 0:
        raise ValueError(f"n_kinds must be >= 0, got {n_kinds}")
    n_base = KIND_COLORS.shape[0]
    if n_kinds <= n_base:
        return KIND_COLORS[:n_kinds].clone()
    extra = []
    golden = 0.618033988749895
    for i in range(n_kinds - n_base):
        hue = (0.07 + i * golden) % 1.0
        sat = (0.85, 0.6)[i % 2]
        val = (0.9, 0.7, 0.55)[i % 3]
        r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
        extra.append((round(r * 255), round(g * 255), round(b * 255)))
    return torch.cat([KIND_COLORS, torch.tensor(extra, dtype=torch.uint8)])


def rgb_to_ansi256(rgb: Sequence[int] | torch.Tensor) -> int:
    """Map an RGB colour to the nearest colour of the xterm 256-colour palette.

    Both the 6x6x6 colour cube (codes 16-231) and the grey ramp (232-255) are tried and
    the closer one (in RGB distance) is returned.

    Args:
        rgb: Three integers in ``0..255``.

    Returns:
        An ANSI 256-colour code, usable as ``"\\x1b[38;5;{code}m"``.

    Examples:
        >>> rgb_to_ansi256((255, 0, 0))
        196
        >>> rgb_to_ansi256((128, 128, 128))
        244
    """
    r, g, b = (int(v) for v in (rgb.tolist() if isinstance(rgb, torch.Tensor) else rgb))
    levels = (0, 95, 135, 175, 215, 255)

    def nearest_level(v: int) -> int:
        return min(range(6), key=lambda i: abs(levels[i] - v))

    ir, ig, ib = nearest_level(r), nearest_level(g), nearest_level(b)
    cube = (levels[ir], levels[ig], levels[ib])
    cube_code = 16 + 36 * ir + 6 * ig + ib
    grey_idx = min(23, max(0, round(((r + g + b) / 3 - 8) / 10)))
    grey = 8 + 10 * grey_idx

    def dist2(c: Sequence[int]) -> int:
        return (c[0] - r) ** 2 + (c[1] - g) ** 2 + (c[2] - b) ** 2

    return cube_code if dist2(cube) <= dist2((grey, grey, grey)) else 232 + grey_idx


# --------------------------------------------------------------------------- templates


def _triangle_masks(cell_px: int, device: torch.device) -> torch.Tensor:
    """Agent triangles for the four directions, as bool ``(4, cell_px, cell_px)``.

    Indexed by direction (down, up, left, right) in image space: "up" points to image
    row 0, i.e. towards higher ``y``.
    """
    centers = (torch.arange(cell_px, device=device, dtype=torch.float32) + 0.5) / cell_px
    v = centers[:, None]  # row coordinate in [0, 1], 0 = top
    u = centers[None, :]  # column coordinate in [0, 1], 0 = left
    margin = 0.15
    half_width = (0.5 - margin) * (v - margin) / (1.0 - 2.0 * margin)
    up = (v >= margin) & (v <= 1.0 - margin) & ((u - 0.5).abs() <= half_width + 1e-6)
    down = up.flip(0)
    left = up.transpose(0, 1)
    right = left.flip(1)
    return torch.stack([down, up, left, right])


def _digit_font(scale: int, device: torch.device) -> torch.Tensor:
    """Digit bitmaps scaled by ``scale``, bool ``(11, 5 * scale, 3 * scale)``.

    Index 10 is a blank glyph, used for suppressed leading zeros.
    """
    font = torch.tensor(
        [[[ch == "#" for ch in row] for row in digit] for digit in _DIGIT_ROWS],
        dtype=torch.bool,
        device=device,
    )
    font = torch.cat([font, torch.zeros_like(font[:1])])
    return font.repeat_interleave(scale, 1).repeat_interleave(scale, 2)


def _color(rgb: tuple[int, int, int], device: torch.device) -> torch.Tensor:
    return torch.tensor(rgb, dtype=torch.uint8, device=device)


def _darken(img: torch.Tensor) -> torch.Tensor:
    return (img.to(torch.int16) * _GRID_LINE_SCALE // _GRID_LINE_DIV).to(torch.uint8)


# --------------------------------------------------------------------------- grid_rgb


def _inventory_strip(
    inventory: torch.Tensor, colors: torch.Tensor, width: int, cell_px: int
) -> torch.Tensor:
    """Draw the inventory strip, uint8 ``(B, strip_h, width, 3)``.

    Every kind with a positive (rounded) count gets a fixed-width slot: a swatch of its
    colour followed by its count (capped at 99).  Slots are packed left to right in kind
    order over one row, or two rows when ``n_kinds`` slots do not fit in one; slots that
    do not fit in two rows are dropped.  The strip's size depends only on the shapes, so
    frames of one run always have the same size.
    """
    batch, n_kinds = inventory.shape
    device = inventory.device
    scale = max(1, cell_px // 8)
    row_h = 5 * scale + 4
    swatch = row_h - 2
    digit_adv = 4 * scale
    text_x = 1 + swatch + scale
    slot_w = text_x + _INV_DIGITS * digit_adv + scale
    per_row = max(1, width // slot_w)
    n_rows = 1 if n_kinds <= per_row else 2
    n_slots = n_rows * per_row

    # Slot contents that depend on the kind only: a bordered swatch, (K, row_h, slot_w, 3).
    base = _color(STRIP_COLOR, device).expand(n_kinds, row_h, slot_w, 3).clone()
    sw = colors[:n_kinds, None, None, :].expand(n_kinds, swatch, swatch, 3).clone()
    if swatch >= 3:
        border = torch.ones(swatch, swatch, dtype=torch.bool, device=device)
        border[1:-1, 1:-1] = False
        sw = torch.where(border[None, :, :, None], _darken(sw), sw)
    base[:, 1 : 1 + swatch, 1 : 1 + swatch] = sw

    # Digits, (B, K, D) glyph indices with leading zeros blanked.
    counts = inventory.round().long() if inventory.is_floating_point() else inventory.long()
    present = counts > 0
    shown = counts.clamp(0, _INV_MAX_COUNT)
    powers = 10 ** torch.arange(_INV_DIGITS - 1, -1, -1, device=device)
    digits = shown[..., None] // powers % 10
    n_digits = 1 + sum((shown >= 10**i).long() for i in range(1, _INV_DIGITS))
    # Left-align: digit slot i shows digit (D - n_digits + i) of the zero-padded number.
    pos = torch.arange(_INV_DIGITS, device=device)
    src = (_INV_DIGITS - n_digits)[..., None] + pos
    glyph_idx = torch.where(
        src < _INV_DIGITS,
        digits.gather(-1, src.clamp(max=_INV_DIGITS - 1)),
        torch.full_like(digits, 10),
    )
    glyphs = _digit_font(scale, device)[glyph_idx]  # (B, K, D, 5s, 3s)

    text = torch.zeros(batch, n_kinds, row_h, slot_w, dtype=torch.bool, device=device)
    text_y = (row_h - 5 * scale) // 2
    for i in range(_INV_DIGITS):
        x0 = text_x + i * digit_adv
        text[:, :, text_y : text_y + 5 * scale, x0 : x0 + 3 * scale] = glyphs[:, :, i]
    patches = torch.where(text[..., None], _color(TEXT_COLOR, device), base[None])

    # Pack the present kinds into slots and scatter them into the canvas.
    slot_of = present.long().cumsum(-1) - 1
    visible = present & (slot_of < n_slots)
    b_idx, k_idx = visible.nonzero(as_tuple=True)
    slots = _color(STRIP_COLOR, device).expand(batch, n_slots, row_h, slot_w, 3).clone()
    slots[b_idx, slot_of[b_idx, k_idx]] = patches[b_idx, k_idx]
    canvas = (
        slots.view(batch, n_rows, per_row, row_h, slot_w, 3)
        .permute(0, 1, 3, 2, 4, 5)
        .reshape(batch, n_rows * row_h, per_row * slot_w, 3)
    )
    if canvas.shape[2] >= width:
        return canvas[:, :, :width]
    pad = _color(STRIP_COLOR, device).expand(batch, canvas.shape[1], width - canvas.shape[2], 3)
    return torch.cat([canvas, pad], dim=2)


def grid_rgb(
    grid: torch.Tensor,
    agent_pos: torch.Tensor,
    agent_dir: torch.Tensor | int,
    inventory: torch.Tensor | None = None,
    *,
    n_kinds: int,
    cell_px: int = 12,
    mark: torch.Tensor | None = None,
) -> torch.Tensor:
    """Render a batch of grid worlds as RGB images.

    Each cell is a ``cell_px`` x ``cell_px`` square filled with its kind's colour from
    :func:`palette` (empty cells in :data:`BACKGROUND_COLOR`), with a 1-px grid line in a
    darker shade of the cell colour along its top and left edges (and along the image's
    bottom and right edges).  Marked cells get a :data:`MARK_COLOR` ring just inside the
    grid line.  The agent is a dark triangle pointing in its facing direction.  Row 0 of
    the image is ``y = H - 1``; ``x`` increases to the right.

    With ``inventory``, a strip is appended under the grid: for each kind with a positive
    count, a swatch of its colour followed by the count in a 3x5 pixel font (counts are
    rounded to integers and shown capped at 99).  The strip has one row of slots, or two
    when ``n_kinds`` slots do not fit in one; kinds that do not fit are left out.  Its
    height depends only on ``n_kinds``, ``W`` and ``cell_px``.

    Args:
        grid: Integer tensor ``(B, W, H)`` indexed ``[b, x, y]`` (or a single ``(W, H)``
            grid); values ``0..n_kinds-1`` are kinds, ``n_kinds`` is empty.
        agent_pos: Integer tensor ``(B, 2)`` of ``(x, y)`` positions (``(2,)`` for a single
            grid).
        agent_dir: Integer tensor ``(B,)`` of directions, 0 down (y-1), 1 up (y+1),
            2 left (x-1), 3 right (x+1) (a scalar for a single grid).
        inventory: Optional counts ``(B, n_kinds)`` (``(n_kinds,)`` for a single grid),
            float or integer.
        n_kinds: Number of kinds; the value ``n_kinds`` in ``grid`` means empty.
        cell_px: Side of a cell in pixels (at least 4).
        mark: Optional bool ``(B, W, H)`` (``(W, H)`` for a single grid) of cells to draw
            with a highlighted border.

    Returns:
        A contiguous uint8 tensor ``(B, H_img, W_img, 3)`` on ``grid``'s device, or
        ``(H_img, W_img, 3)`` for a single grid, with ``W_img = W * cell_px`` and
        ``H_img = H * cell_px`` plus the strip height when ``inventory`` is given.

    Raises:
        ValueError: If a shape, dtype or value is out of range.

    Examples:
        >>> import torch
        >>> grid = torch.full((10, 10), 20)
        >>> grid[3, 4] = 8
        >>> img = grid_rgb(grid, torch.tensor([1, 1]), 3, n_kinds=20)
        >>> img.shape
        torch.Size([120, 120, 3])
        >>> img[(9 - 4) * 12 + 6, 3 * 12 + 6].tolist() == palette(20)[8].tolist()
        True
        >>> inv = torch.zeros(2, 20)
        >>> inv[:, 8] = 3
        >>> grids = torch.full((2, 10, 10), 20)
        >>> grid_rgb(grids, torch.ones(2, 2, dtype=torch.long), torch.zeros(2, dtype=torch.long),
        ...          inv, n_kinds=20).shape
        torch.Size([2, 138, 120, 3])
    """
    grid = torch.as_tensor(grid)
    device = grid.device
    agent_pos = torch.as_tensor(agent_pos, device=device)
    agent_dir = torch.as_tensor(agent_dir, device=device)
    if grid.dtype.is_floating_point or grid.dtype.is_complex or grid.dtype == torch.bool:
        raise ValueError(f"grid must be an integer tensor, got dtype {grid.dtype}")
    if n_kinds < 1:
        raise ValueError(f"n_kinds must be >= 1, got {n_kinds}")
    if cell_px < _MIN_CELL_PX:
        raise ValueError(f"cell_px must be >= {_MIN_CELL_PX}, got {cell_px}")

    single = grid.dim() == 2
    if single:
        grid = grid[None]
        agent_pos = agent_pos[None]
        agent_dir = agent_dir.reshape(1)
        inventory = None if inventory is None else torch.as_tensor(inventory)[None]
        mark = None if mark is None else torch.as_tensor(mark)[None]
    if grid.dim() != 3:
        raise ValueError(f"grid must have shape (B, W, H) or (W, H), got {tuple(grid.shape)}")
    batch, width, height = grid.shape
    if agent_pos.shape != (batch, 2):
        raise ValueError(f"agent_pos must have shape {(batch, 2)}, got {tuple(agent_pos.shape)}")
    if agent_dir.shape != (batch,):
        raise ValueError(f"agent_dir must have shape {(batch,)}, got {tuple(agent_dir.shape)}")
    grid = grid.long()
    agent_pos = agent_pos.long()
    agent_dir = agent_dir.long()
    if batch and (grid.min() < 0 or grid.max() > n_kinds):
        raise ValueError(
            f"grid values must lie in 0..{n_kinds} (n_kinds means empty), "
            f"got range {int(grid.min())}..{int(grid.max())}"
        )
    if batch and (agent_dir.min() < 0 or agent_dir.max() > 3):
        raise ValueError(f"agent_dir values must lie in 0..3, got {agent_dir.tolist()}")
    if batch and (
        (agent_pos < 0).any()
        or (agent_pos[:, 0] >= width).any()
        or (agent_pos[:, 1] >= height).any()
    ):
        raise ValueError(f"agent_pos outside the {width}x{height} grid: {agent_pos.tolist()}")

    c = cell_px
    colors = torch.cat([palette(n_kinds).to(device), _color(BACKGROUND_COLOR, device)[None]])
    cells = grid.flip(-1).transpose(1, 2)  # [b, row, col], row 0 = highest y
    img = colors[cells].repeat_interleave(c, 1).repeat_interleave(c, 2)  # (B, H*c, W*c, 3)

    rows = torch.arange(height * c, device=device)
    cols = torch.arange(width * c, device=device)
    local_r, local_c = rows % c, cols % c
    if mark is not None:
        mark = torch.as_tensor(mark, device=device)
        if mark.shape != grid.shape:
            raise ValueError(f"mark must have shape {tuple(grid.shape)}, got {tuple(mark.shape)}")
        ring_w = max(1, c // 6)
        edge_r = ((local_r >= 1) & (local_r <= ring_w)) | (local_r >= c - ring_w)
        edge_c = ((local_c >= 1) & (local_c <= ring_w)) | (local_c >= c - ring_w)
        ring = (edge_r[:, None] & (local_c >= 1)[None, :]) | (
            edge_c[None, :] & (local_r >= 1)[:, None]
        )
        marked = mark.bool().flip(-1).transpose(1, 2)
        marked = marked.repeat_interleave(c, 1).repeat_interleave(c, 2) & ring
        img = torch.where(marked[..., None], _color(MARK_COLOR, device), img)

    line_r = (local_r == 0) | (rows == height * c - 1)
    line_c = (local_c == 0) | (cols == width * c - 1)
    lines = line_r[:, None] | line_c[None, :]
    img = torch.where(lines[None, :, :, None], _darken(img), img)

    # Agent: gather its cell's pixels, paint the triangle, scatter back.
    if batch:
        offs = torch.arange(c, device=device)
        pr = (height - 1 - agent_pos[:, 1])[:, None] * c + offs  # (B, c)
        pc = agent_pos[:, 0][:, None] * c + offs  # (B, c)
        bi = torch.arange(batch, device=device)[:, None, None]
        idx = (bi, pr[:, :, None], pc[:, None, :])
        tri = _triangle_masks(c, device)[agent_dir]  # (B, c, c)
        img[idx] = torch.where(tri[..., None], _color(AGENT_COLOR, device), img[idx])

    if inventory is not None:
        inventory = torch.as_tensor(inventory, device=device)
        if inventory.shape != (batch, n_kinds):
            raise ValueError(
                f"inventory must have shape {(batch, n_kinds)}, got {tuple(inventory.shape)}"
            )
        strip = _inventory_strip(inventory, colors, width * c, c)
        img = torch.cat([img, strip], dim=1)

    img = img.contiguous()
    return img[0] if single else img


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

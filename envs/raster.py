"""RGB frames of batched grid worlds, drawn with tensor indexing (no loop over rows).

Three kinds of pixels: the grid itself (:func:`grid_rgb`, here: flat colour squares or per-kind
icons from :func:`kind_icons`, with its agent and inventory strip), the icons and agent sprites
(:mod:`.raster_icons`), and text (:func:`text_alpha`, :func:`draw_text`, in :mod:`.raster_text`)
from a glyph atlas of matplotlib's bundled DejaVu Sans, rasterised once per size and then drawn
for a whole batch of strings with one gather; the public names of both are re-exported here. See
:mod:`.render` for the grid conventions; :func:`grid_rgb` is re-exported there.
"""

from __future__ import annotations

import torch

from .palette import (
    AGENT_COLOR,
    BACKGROUND_COLOR,
    MARK_COLOR,
    STRIP_COLOR,
    TEXT_COLOR,
    palette,
)
from .raster_icons import _MIN_CELL_PX, ICON_SHAPES, _agent_sprites, _darken, kind_icons
from .raster_text import FONT_CHARS, _blend, draw_text, text_alpha, text_width

__all__ = [
    "FONT_CHARS",
    "ICON_SHAPES",
    "draw_text",
    "grid_rgb",
    "kind_icons",
    "text_alpha",
    "text_width",
]

_INV_DIGITS = 2  # inventory counts are drawn with at most two digits (capped at 99)
_INV_MAX_COUNT = 10**_INV_DIGITS - 1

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
    icons: torch.Tensor | None = None,
    agent: str = "triangle",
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
        icons: Optional uint8 ``(n_kinds + 1, cell_px, cell_px, 3)`` cell images (the last is
            the empty cell, see :func:`kind_icons`) that replace the flat colour squares; the
            agent is then drawn anti-aliased with a white outline.
        agent: ``"triangle"`` (pointing in the facing direction) or ``"dot"`` (a world
            without facing).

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
    if agent not in ("triangle", "dot"):
        raise ValueError(f"agent must be 'triangle' or 'dot', got {agent!r}")
    if icons is not None and tuple(icons.shape) != (n_kinds + 1, cell_px, cell_px, 3):
        raise ValueError(
            f"icons must have shape {(n_kinds + 1, cell_px, cell_px, 3)} (one per kind and the "
            f"empty cell), got {tuple(icons.shape)}"
        )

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
    if icons is None:
        img = colors[cells].repeat_interleave(c, 1).repeat_interleave(c, 2)  # (B, H*c, W*c, 3)
    else:
        tiles = icons.to(device)[cells]  # (B, H, W, c, c, 3)
        img = tiles.permute(0, 1, 3, 2, 4, 5).reshape(batch, height * c, width * c, 3)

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
        if icons is None and agent == "triangle":
            tri = _triangle_masks(c, device)[agent_dir]  # (B, c, c)
            img[idx] = torch.where(tri[..., None], _color(AGENT_COLOR, device), img[idx])
        else:
            body, halo = (m[agent_dir] for m in _agent_sprites(c, agent, device))
            white = _color((255, 255, 255), device)
            img[idx] = _blend(_blend(img[idx], halo, white), body, _color(AGENT_COLOR, device))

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

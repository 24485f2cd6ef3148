"""Anti-aliased cell images of the raster modules: the per-kind icons of :func:`kind_icons` (one of
:data:`ICON_SHAPES`, optionally lettered) and the agent sprites that :func:`.raster.grid_rgb`
lays over them, each a shape supersampled to its coverage. Re-exported by :mod:`.raster`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from .palette import (
    BACKGROUND_COLOR,
    contrast_text,
    palette,  # noqa: F401  (the Examples of kind_icons use it)
)
from .raster_text import _blend, text_alpha

__all__ = [
    "ICON_SHAPES",
    "kind_icons",
]

_GRID_LINE_SCALE = 3  # grid lines are the cell colour times 3/5
_GRID_LINE_DIV = 5
_MIN_CELL_PX = 4
_SUPERSAMPLE = 4  # sub-pixels per side when anti-aliasing icon and sprite shapes

#: Cell shapes of :func:`kind_icons`: the whole cell, a tile with a dark rim, a round token on
#: the floor colour, or a doorway (a coloured rim around floor).
ICON_SHAPES = ("full", "block", "disc", "frame")


def _darken(img: torch.Tensor) -> torch.Tensor:
    return (img.to(torch.int16) * _GRID_LINE_SCALE // _GRID_LINE_DIV).to(torch.uint8)


def _coverage(cell_px: int, inside, device: torch.device) -> torch.Tensor:
    """Anti-aliased coverage ``(..., cell_px, cell_px)`` of ``inside(u, v)`` (cell coords in 0..1).

    ``inside`` gets sub-pixel centres ``u`` (columns, ``(1, n)``) and ``v`` (rows, ``(n, 1)``),
    ``v = 0`` at the top, and returns a bool mask ``(..., n, n)``.
    """
    n = cell_px * _SUPERSAMPLE
    t = (torch.arange(n, device=device, dtype=torch.float32) + 0.5) / n
    mask = inside(t[None, :], t[:, None]).float()
    shape = (*mask.shape[:-2], cell_px, _SUPERSAMPLE, cell_px, _SUPERSAMPLE)
    return mask.reshape(shape).mean((-3, -1))


def _up_triangle(margin: float):
    def inside(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        half = (0.5 - margin) * (v - margin) / (1.0 - 2.0 * margin)
        return (v >= margin) & (v <= 1.0 - margin) & ((u - 0.5).abs() <= half)

    return inside


def _disc(radius: float):
    return lambda u, v: (u - 0.5) ** 2 + (v - 0.5) ** 2 <= radius**2


def _agent_sprites(cell_px: int, style: str, device: torch.device) -> tuple[torch.Tensor, ...]:
    """Anti-aliased agent body and white outline, each float ``(4, c, c)`` by direction."""
    if style == "triangle":
        body = _coverage(cell_px, _up_triangle(0.2), device)
        halo = _coverage(cell_px, _up_triangle(0.08), device)
        bodies = torch.stack([body.flip(0), body, body.t(), body.t().flip(1)])
        halos = torch.stack([halo.flip(0), halo, halo.t(), halo.t().flip(1)])
        return bodies, halos
    body = _coverage(cell_px, _disc(0.3), device).expand(4, -1, -1)
    return body, _coverage(cell_px, _disc(0.4), device).expand(4, -1, -1)


def kind_icons(
    colors: torch.Tensor,
    cell_px: int,
    shapes: Sequence[str],
    letters: Sequence[str] | None = None,
    *,
    background: tuple[int, int, int] | torch.Tensor = BACKGROUND_COLOR,
) -> torch.Tensor:
    """One ``cell_px``-pixel icon per kind, plus the empty cell, for :func:`grid_rgb`'s ``icons``.

    Each kind gets its colour in one of :data:`ICON_SHAPES` and, optionally, a character drawn
    bold in the middle, in black or white (whichever reads better on the colour). Shapes and
    letters tell kinds apart where colours alone would not (and in print).

    Args:
        colors: uint8 ``(K, 3)`` kind colours.
        cell_px: Side of an icon in pixels (at least 4).
        shapes: ``K`` entries of :data:`ICON_SHAPES`.
        letters: ``K`` strings of at most one character (``""``: none), or ``None``.
        background: Floor colour: the empty icon and the ground around ``disc`` and ``frame``;
            one RGB colour, or uint8 ``(K + 1, 3)``, one per icon.

    Returns:
        uint8 ``(K + 1, cell_px, cell_px, 3)``; the last icon is the empty cell.

    Raises:
        ValueError: If the lengths, a shape or a letter are invalid.

    Examples:
        >>> import torch
        >>> icons = kind_icons(palette(2), 24, ["full", "disc"], ["", "w"])
        >>> icons.shape, icons[0, 12, 12].tolist() == palette(2)[0].tolist()
        (torch.Size([3, 24, 24, 3]), True)
    """
    colors = torch.as_tensor(colors)
    device, k = colors.device, colors.shape[0]
    if cell_px < _MIN_CELL_PX:
        raise ValueError(f"cell_px must be >= {_MIN_CELL_PX}, got {cell_px}")
    letters = [""] * k if letters is None else list(letters)
    if len(shapes) != k or len(letters) != k:
        raise ValueError(f"got {len(shapes)} shapes and {len(letters)} letters for {k} colours")
    bad = [s for s in shapes if s not in ICON_SHAPES]
    if bad:
        raise ValueError(f"unknown icon shapes {bad}; expected one of {ICON_SHAPES}")
    if any(len(ch) > 1 for ch in letters):
        raise ValueError(f"letters must be single characters or empty, got {letters}")
    c = cell_px
    ground = torch.as_tensor(background, dtype=torch.uint8, device=device)
    floor = ground.expand(k + 1, 3)[:, None, None, :].expand(-1, c, c, -1).clone()
    rim = max(1, round(c / 10))
    idx = torch.arange(c, device=device)
    edge = (idx < rim) | (idx >= c - rim)
    border = (edge[:, None] | edge[None, :]).float()
    cover = {
        "full": torch.ones(c, c, device=device),
        "block": torch.ones(c, c, device=device),
        "disc": _coverage(c, _disc(0.4), device),
        "frame": border,
    }
    ring = _coverage(c, _disc(0.4), device) - _coverage(c, _disc(0.4 - 1.5 / c), device)
    for i, shape in enumerate(shapes):
        col = colors[i]
        icon = _blend(floor[i], cover[shape], col)
        if shape == "block":
            icon = _blend(icon, border, _darken(col))
        elif shape == "disc":
            icon = _blend(icon, ring.clamp(min=0), _darken(col))
        floor[i] = icon
    if any(letters):
        alpha = text_alpha(letters, max(6, round(0.6 * c)), bold=True, device=device)
        floor[:k] = _blend(floor[:k], _centred(alpha, c), contrast_text(colors)[:, None, None])
    return floor


def _centred(alpha: torch.Tensor, size: int) -> torch.Tensor:
    """Each coverage map of ``alpha`` (``(N, h, w)``) moved so its ink box is centred in a
    ``size`` x ``size`` square, ``(N, size, size)``."""
    n, h, w = alpha.shape
    dev = alpha.device

    def span(ink: torch.Tensor, length: int) -> tuple[torch.Tensor, torch.Tensor]:
        pos = torch.arange(length, device=dev)
        first = torch.where(ink, pos, length).min(-1).values
        last = torch.where(ink, pos, -1).max(-1).values
        return first.clamp(max=last), last - first.clamp(max=last) + 1

    y0, hy = span(alpha.amax(2) > 0.05, h)
    x0, wx = span(alpha.amax(1) > 0.05, w)
    grid = torch.arange(size, device=dev)
    src_r = grid[None] - (size - hy[:, None]) // 2 + y0[:, None]  # (N, size)
    src_c = grid[None] - (size - wx[:, None]) // 2 + x0[:, None]
    ok = ((src_r >= 0) & (src_r < h))[:, :, None] & ((src_c >= 0) & (src_c < w))[:, None, :]
    out = alpha[
        torch.arange(n, device=dev)[:, None, None],
        src_r.clamp(0, h - 1)[:, :, None],
        src_c.clamp(0, w - 1)[:, None, :],
    ]
    return out * ok

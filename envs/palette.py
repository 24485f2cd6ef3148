"""Colours of the worlds' drawings: the kind palette and its ANSI-256 approximation."""

from __future__ import annotations

import colorsys
from collections.abc import Sequence

import torch

__all__ = [
    "AGENT_COLOR",
    "AGENT_GLYPHS",
    "BACKGROUND_COLOR",
    "DONE_COLOR",
    "HIGHLIGHT_COLOR",
    "KIND_COLORS",
    "MARK_COLOR",
    "MARGIN_COLOR",
    "PANEL_COLOR",
    "RULE_COLOR",
    "STRIP_COLOR",
    "TEXT_COLOR",
    "contrast_text",
    "palette",
    "rgb_to_ansi256",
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
#: Colour of the inventory digits and of the frames' text.
TEXT_COLOR: tuple[int, int, int] = (20, 20, 20)
#: Background of an annotated frame's text panel and legend.
PANEL_COLOR: tuple[int, int, int] = (255, 255, 255)
#: Bar behind the current subtask of the sketch.
HIGHLIGHT_COLOR: tuple[int, int, int] = (255, 214, 80)
#: Text of headings and of the subtasks already done.
DONE_COLOR: tuple[int, int, int] = (120, 120, 128)
#: Thin lines between a frame's sections.
RULE_COLOR: tuple[int, int, int] = (215, 215, 220)
#: Frame area around a board that is smaller than its box.
MARGIN_COLOR: tuple[int, int, int] = (255, 255, 255)

#: Text glyph of the agent for each facing direction (down, up, left, right).
AGENT_GLYPHS: str = "v^<>"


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


def contrast_text(rgb: torch.Tensor) -> torch.Tensor:
    """Black or white, whichever reads better on each colour of ``rgb`` (uint8 ``(..., 3)``).

    Examples:
        >>> contrast_text(torch.tensor([[255, 255, 0], [0, 0, 128]], dtype=torch.uint8)).tolist()
        [[20, 20, 20], [255, 255, 255]]
    """
    luma = rgb.float() @ torch.tensor([0.299, 0.587, 0.114], device=rgb.device)
    dark = torch.tensor(TEXT_COLOR, dtype=torch.uint8, device=rgb.device)
    light = torch.full((3,), 255, dtype=torch.uint8, device=rgb.device)
    return torch.where((luma > 150)[..., None], dark, light)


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

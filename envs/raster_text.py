"""Text pixels of the raster modules: a glyph atlas of matplotlib's bundled DejaVu Sans, rasterised
once per size, from which :func:`text_alpha` draws a whole batch of strings with one gather and
:func:`draw_text` lays them onto images; also :func:`_blend`, the coverage blend that the icons
and the grid share. Re-exported by :mod:`.raster`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import torch

from .palette import TEXT_COLOR

__all__ = [
    "FONT_CHARS",
    "draw_text",
    "text_alpha",
    "text_width",
]

#: Characters of the glyph atlas (printable ASCII and a few symbols); others draw as ``?``.
FONT_CHARS = "".join(chr(c) for c in range(32, 127)) + "✓▶×…★→"


def _blend(img: torch.Tensor, alpha: torch.Tensor, rgb: torch.Tensor) -> torch.Tensor:
    """``img`` (uint8 ``(..., 3)``) with ``rgb`` laid over it at coverage ``alpha`` (``(...)``)."""
    a = alpha[..., None]
    return (img.float() * (1 - a) + rgb.float() * a).round().to(torch.uint8)


@functools.lru_cache(maxsize=32)
def _font(px: int, bold: bool) -> tuple[torch.Tensor, tuple[float, ...], int]:
    """Glyph atlas of DejaVu Sans at ``px`` pixels per em: coverage ``(n, h, cell)``, advances.

    Glyph ``i`` of :data:`FONT_CHARS` has its origin at column ``pad`` of its cell and its
    baseline a descent above the cell's bottom; rasterised once with matplotlib's Agg
    (imported here, so that only drawing text pays for importing matplotlib).
    """
    import numpy as np
    from matplotlib import font_manager, ft2font
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.transforms import IdentityTransform

    path = font_manager.findfont(
        font_manager.FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal"),
        fallback_to_default=True,
    )
    face = ft2font.FT2Font(path)
    face.set_size(px, 72)
    advances = tuple(face.load_char(ord(ch)).linearHoriAdvance / 65536 for ch in FONT_CHARS)
    em = face.units_per_EM
    ascent, descent = math.ceil(face.ascender / em * px), math.ceil(-face.descender / em * px)
    pad = 1 + px // 8
    cell = math.ceil(max(advances)) + 2 * pad
    h = ascent + descent + 1
    width = cell * len(FONT_CHARS)
    fig = Figure(figsize=(width / 72, h / 72), dpi=72)
    canvas = FigureCanvasAgg(fig)
    prop = font_manager.FontProperties(fname=path, size=px)
    for i, ch in enumerate(FONT_CHARS):
        fig.text(i * cell + pad, descent, ch, fontproperties=prop, transform=IdentityTransform())
    canvas.draw()
    ink = 1.0 - np.asarray(canvas.buffer_rgba())[..., 0].astype(np.float32) / 255.0
    atlas = torch.zeros(h, width)
    rows, cols = min(h, ink.shape[0]), min(width, ink.shape[1])
    atlas[:rows, :cols] = torch.from_numpy(ink[:rows, :cols].copy())
    return atlas.reshape(h, len(FONT_CHARS), cell).permute(1, 0, 2).contiguous(), advances, pad


_CHAR_INDEX = {ch: i for i, ch in enumerate(FONT_CHARS)}


def _layout(text: str, px: int, bold: bool, max_width: int | None) -> tuple[list[int], list[int]]:
    """Atlas indices and pen positions of ``text``, cut with an ellipsis to fit ``max_width``."""
    advances = _font(px, bold)[1]
    idx = [_CHAR_INDEX.get(ch, _CHAR_INDEX["?"]) for ch in text]
    pens, x = [], 0.0
    for i in idx:
        pens.append(round(x))
        x += advances[i]
    if max_width is not None and x > max_width:
        dots = _CHAR_INDEX["…"]
        while idx and pens[-1] + advances[idx[-1]] + advances[dots] > max_width:
            idx.pop()
            pens.pop()
        pens.append(round(pens[-1] + advances[idx[-1]]) if idx else 0)
        idx.append(dots)
    return idx, pens


def text_width(text: str, px: int, *, bold: bool = False) -> int:
    """Width in pixels of ``text`` drawn at ``px`` pixels per em (see :func:`text_alpha`)."""
    advances = _font(px, bold)[1]
    return math.ceil(sum(advances[_CHAR_INDEX.get(ch, _CHAR_INDEX["?"])] for ch in text))


def text_alpha(
    strings: Sequence[str],
    px: int,
    *,
    bold: bool = False,
    max_width: int | None = None,
    device: torch.device | str | None = None,
) -> torch.Tensor:
    """Coverage of each string drawn from ``x = 0``, float ``(N, h, W)`` in ``0..1``.

    All strings are drawn with one gather from the glyph atlas (DejaVu Sans, bundled with
    matplotlib). ``h`` is the font's line height (ascent + descent); ``W`` is the width of the
    widest string, at most ``max_width``: strings wider than that end in an ellipsis.

    Args:
        strings: The texts; characters outside :data:`FONT_CHARS` draw as ``?``.
        px: Font size in pixels per em (at least 6).
        bold: Use the bold face.
        max_width: Width to cut the strings to, in pixels.
        device: Device of the result (default CPU).

    Returns:
        A float tensor ``(len(strings), h, W)``.

    Examples:
        >>> a = text_alpha(["Hi", ""], 16)
        >>> a.shape[0], bool(a[0].max() > 0.9), bool(a[1].max() == 0)
        (2, True, True)
    """
    if px < 6:
        raise ValueError(f"font size px must be >= 6, got {px}")
    atlas, advances, pad = _font(px, bold)
    atlas = atlas.to(device)
    _, h, cell = atlas.shape
    laid = [_layout(s, px, bold, max_width) for s in strings]
    width = max([0] + [p[-1] + math.ceil(advances[i[-1]]) for i, p in laid if i])
    width = width if max_width is None else min(width, max_width)
    n, length = len(laid), max([1] + [len(i) for i, _ in laid])
    idx = torch.full((n, length), _CHAR_INDEX[" "], dtype=torch.long)
    pen = torch.zeros(n, length, dtype=torch.long)
    for r, (i, p) in enumerate(laid):
        idx[r, : len(i)], pen[r, : len(p)] = torch.tensor(i, dtype=torch.long), torch.tensor(p)
    idx, pen = idx.to(atlas.device), pen.to(atlas.device)
    # Glyph column j of a character at pen x lands on column x - pad + j; shifted by pad here.
    cols = pen[..., None] + torch.arange(cell, device=atlas.device)  # (N, L, cell)
    rows = torch.arange(n, device=atlas.device)[:, None, None].expand_as(cols)
    out = torch.zeros(n, width + cell + pad, h, device=atlas.device)
    out.index_put_((rows, cols), atlas[idx].transpose(-1, -2), accumulate=True)
    return out[:, pad : pad + width].transpose(1, 2).clamp(max=1.0)


def draw_text(
    canvas: torch.Tensor,
    strings: Sequence[str],
    y: int,
    x: int,
    px: int,
    color: tuple[int, int, int] | torch.Tensor = TEXT_COLOR,
    *,
    bold: bool = False,
    max_width: int | None = None,
) -> torch.Tensor:
    """Draw ``strings[b]`` on ``canvas[b]`` (uint8 ``(B, H, W, 3)``, in place) with its top at row
    ``y`` and its pen starting at column ``x``, clipped to the canvas.

    Args:
        canvas: The images, modified in place.
        strings: One text per image (``""`` draws nothing).
        y: Top row of the text line (its height is the font's line height).
        x: Left column.
        px: Font size in pixels per em.
        color: One RGB colour, or uint8 ``(B, 3)`` colours, one per image.
        bold: Use the bold face.
        max_width: Cut the texts (with an ellipsis) to this many pixels; default the canvas edge.

    Returns:
        ``canvas``.
    """
    if len(strings) != canvas.shape[0]:
        raise ValueError(f"got {len(strings)} strings for {canvas.shape[0]} images")
    room = canvas.shape[2] - x
    width = room if max_width is None else min(max_width, room)
    if width <= 0 or not any(strings):
        return canvas
    alpha = text_alpha(strings, px, bold=bold, max_width=width, device=canvas.device)
    h, width = min(alpha.shape[1], canvas.shape[1] - y), alpha.shape[2]
    rgb = torch.as_tensor(color, dtype=torch.uint8, device=canvas.device)
    rgb = rgb[:, None, None, :] if rgb.dim() == 2 else rgb
    region = canvas[:, y : y + h, x : x + width]
    canvas[:, y : y + h, x : x + width] = _blend(region, alpha[:, :h], rgb)
    return canvas

"""ANSI text views of one grid world (:func:`grid_ansi`): a character per cell, coloured with the
ANSI 256-colour code nearest to each kind's palette colour, and an optional inventory line. See
:mod:`.render` for the grid conventions; :func:`grid_ansi` is re-exported there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from .palette import AGENT_GLYPHS, palette, rgb_to_ansi256

__all__ = ["grid_ansi"]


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

"""Text maps and layout arrays of the crafting world.

A text map is 10 lines of 10 glyphs, the first line ``y = 9`` (up is up): ``.`` is empty, the
agent is one of ``v ^ < >`` (facing down, up, left, right) on an empty cell, every other glyph
is a kind (``CraftRules.glyphs``). Layout arrays (the reset input ``"layout"``) are ``grid``
long ``(n, 10, 10)`` indexed ``[x, y]`` (kind index, -1 empty), ``agent_pos`` ``(n, 2)``,
``agent_dir`` ``(n,)`` and optionally ``inventory`` ``(n, K)``.
"""

from __future__ import annotations

import torch

from .rules import AGENT_GLYPHS, EMPTY_GLYPH, N_DIRS, SIZE, CraftRules, load_craft_rules

__all__ = ["parse_craft_map", "check_layout"]


def parse_craft_map(text: str, rules: CraftRules | None = None) -> dict[str, torch.Tensor]:
    """Parses a text map into layout arrays.

    Args:
        text: 10 lines of 10 glyphs (first line ``y = 9``); ``.`` empty; the agent ``v ^ < >``.
        rules: whose glyphs to read (default rules if ``None``).

    Returns:
        ``{"grid": long (10, 10) [x, y], kind index or -1 for empty, "agent_pos": long (2,)
        (x, y), "agent_dir": long ()}``.

    Raises:
        ValueError: wrong size, unknown glyph, no agent or several agents, a border that is not
            boundary.

    Examples:
        >>> m = parse_craft_map("\\n".join(["#" * 10] + ["#" + "." * 8 + "#"] * 8 + ["#" * 10]).replace("#.", "#v", 1))
        >>> m["agent_pos"].tolist()
        [1, 8]
    """
    rules = load_craft_rules() if rules is None else rules
    by_glyph = {g: rules.kind(k) for k, g in rules.glyphs.items()}
    lines = [ln.rstrip() for ln in text.strip("\n").split("\n")]
    if len(lines) != SIZE or any(len(ln) != SIZE for ln in lines):
        raise ValueError(
            f"text map must be {SIZE} lines of {SIZE} glyphs, got {len(lines)} lines of lengths "
            f"{[len(ln) for ln in lines]}"
        )
    grid = torch.full((SIZE, SIZE), -1, dtype=torch.long)
    agents = []
    for row, line in enumerate(lines):
        y = SIZE - 1 - row
        for x, ch in enumerate(line):
            if ch in AGENT_GLYPHS:
                agents.append((x, y, AGENT_GLYPHS.index(ch)))
            elif ch != EMPTY_GLYPH:
                if ch not in by_glyph:
                    raise ValueError(
                        f"unknown glyph {ch!r} at line {row + 1}, column {x + 1}; expected one of "
                        f"{EMPTY_GLYPH + AGENT_GLYPHS + ''.join(sorted(by_glyph))!r}"
                    )
                grid[x, y] = by_glyph[ch]
    if len(agents) != 1:
        where = [(x, y) for x, y, _ in agents]
        raise ValueError(
            f"text map must hold exactly one agent ({AGENT_GLYPHS}), found {len(agents)} at {where}"
        )
    x, y, d = agents[0]
    layout = {"grid": grid, "agent_pos": torch.tensor([x, y]), "agent_dir": torch.tensor(d)}
    check_layout(layout["grid"][None], layout["agent_pos"][None], layout["agent_dir"][None], rules)
    return layout


def check_layout(grid: torch.Tensor, pos: torch.Tensor, d: torch.Tensor, rules: CraftRules) -> None:
    """Validates batched layout arrays (grid (n, 10, 10) with -1 empty, pos (n, 2), dir (n,))."""
    n = grid.shape[0]
    if grid.shape[1:] != (SIZE, SIZE) or pos.shape != (n, 2) or d.shape != (n,):
        raise ValueError(
            f"layout arrays must be grid (n, {SIZE}, {SIZE}), agent_pos (n, 2), agent_dir (n,); got "
            f"{tuple(grid.shape)}, {tuple(pos.shape)}, {tuple(d.shape)}"
        )
    bad = (grid < -1) | (grid >= rules.n_kinds)
    if bad.any():
        raise ValueError(f"layout grid value {grid[bad][0].item()} outside -1..{rules.n_kinds - 1}")
    border = torch.ones(SIZE, SIZE, dtype=torch.bool)
    border[1:-1, 1:-1] = False
    b = rules.kind(rules.boundary)
    wrong = (grid[:, border] != b).any(1)
    if wrong.any():
        raise ValueError(
            f"layout {wrong.nonzero()[0].item()}: the border ring must be {rules.boundary!r}"
        )
    if ((pos < 1) | (pos > SIZE - 2)).any() or ((d < 0) | (d >= N_DIRS)).any():
        raise ValueError(
            f"agent_pos {pos.tolist()} / agent_dir {d.tolist()}: expected interior cells, dirs 0..3"
        )
    under = grid[torch.arange(n), pos[:, 0], pos[:, 1]]
    if (under != -1).any():
        i = (under != -1).nonzero()[0].item()
        raise ValueError(
            f"layout {i}: the agent at {pos[i].tolist()} stands on an object ({rules.kinds[under[i]]})"
        )

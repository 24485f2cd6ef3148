"""Drawing of the crafting world: ANSI text views and RGB frames of its rows."""

from __future__ import annotations

import torch

from ..render import grid_ansi, grid_rgb

__all__ = ["render_text", "render_rgb"]


def render_text(env, index: int = 0, color: bool = False) -> str:
    """ANSI text view of row ``index`` of ``env`` (first line ``y = 9``), with its inventory."""
    lay = env.layout()[index].cpu()
    glyphs = {env.rules.kind(k): g for k, g in env.rules.glyphs.items()}
    grid = torch.where(lay["grid"] < 0, env.n_kinds, lay["grid"])
    return grid_ansi(
        grid, lay["agent_pos"], lay["agent_dir"], glyphs, inventory=lay["inventory"],
        kind_names=list(env.rules.kinds), color=color,
    )  # fmt: skip


def render_rgb(env, cell_px: int = 12) -> torch.Tensor:
    """uint8 frames ``(n, H, W, 3)`` of every row: kinds, the agent and its facing, the inventory."""
    lay = env.layout().cpu()
    grid = torch.where(lay["grid"] < 0, env.n_kinds, lay["grid"])
    return grid_rgb(
        grid, lay["agent_pos"], lay["agent_dir"], lay["inventory"], n_kinds=env.n_kinds,
        cell_px=cell_px,
    )  # fmt: skip

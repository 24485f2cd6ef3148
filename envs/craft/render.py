"""Drawing of the crafting world: ANSI text views, RGB boards and annotated frames of its rows."""

from __future__ import annotations

import torch

from ..render import (
    ICON_PX,
    annotate_frames,
    grid_ansi,
    grid_rgb,
    kind_icons,
    palette,
    sketch_view,
)

__all__ = ["render_text", "render_rgb", "render_frames", "icons"]

FRAME_CELL_PX = 40  # cell side of the annotated frames: room for a readable letter per icon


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


def icons(rules, cell_px: int) -> torch.Tensor:
    """Icons ``(n_kinds + 1, c, c, 3)`` of the kinds: the boundary a plain wall, workshops and
    obstacles tiles, everything that can be picked up a round token; each but the boundary
    carries its text-map glyph."""
    shapes, letters = [], []
    for kind in rules.kinds:
        if kind == rules.boundary:
            shapes.append("full")
            letters.append("")
            continue
        shapes.append("block" if kind in rules.workshops or kind in rules.obstacles else "disc")
        letters.append(rules.glyphs[kind])
    return kind_icons(palette(rules.n_kinds), cell_px, shapes, letters)


def _legend_kinds(rules) -> list[int]:
    """Kinds the legend names: those a generated board holds (a fixed list, so that the frames
    of one episode keep one size; items only crafted show in the inventory, named)."""
    named = {rules.boundary, *rules.workshops, *rules.obstacles, *rules.guarded}
    named |= {kind for kind, _ in rules.place}
    return [k for k, kind in enumerate(rules.kinds) if kind in named]


def render_frames(env, cell_px: int = FRAME_CELL_PX) -> torch.Tensor:
    """Annotated uint8 frames ``(n, H, W, 3)`` of every row, to read at a glance.

    The board with an icon per kind (colour, shape and glyph) and the agent's facing; beside it
    the task, the sketch with the current subtask highlighted and the inventory as counts; under
    them a legend of the icons. ``env`` is a :class:`CraftEnv` or a sketch layer over one
    (:class:`torchrl_sketch.SketchEnv`), which knows the sketch pointer; for a bare world the
    task's default sketch is shown without a current subtask.

    Args:
        env: The crafting world, or a sketch env whose ``world`` is one.
        cell_px: Side of a board cell in pixels.

    Returns:
        A uint8 tensor ``(n, H, W, 3)``; its size depends only on the rules and ``cell_px``.

    Examples:
        >>> from torchrl_sketch import SketchEnv
        >>> from torchrl_sketch.envs import CraftEnv
        >>> env = SketchEnv(CraftEnv(batch_size=[2], seed=0))
        >>> _ = env.reset()
        >>> render_frames(env).shape
        torch.Size([2, 546, 742, 3])
    """
    world, tasks, sketches, steps, length = sketch_view(env)
    rules = world.rules
    lay = world.layout().cpu()
    grid = torch.where(lay["grid"] < 0, world.n_kinds, lay["grid"])
    board = grid_rgb(
        grid, lay["agent_pos"], lay["agent_dir"], n_kinds=world.n_kinds, cell_px=cell_px,
        icons=icons(rules, cell_px),
    )  # fmt: skip
    small = icons(rules, ICON_PX)
    you = grid_rgb(
        torch.full((1, 1), world.n_kinds), torch.zeros(2, dtype=torch.long), 1,
        n_kinds=world.n_kinds, cell_px=ICON_PX, icons=small,
    )  # fmt: skip
    legend = [(rules.kinds[k], small[k]) for k in _legend_kinds(rules)]
    status = [f"step {int(s)}" for s in env.steps.cpu()]
    return annotate_frames(
        board, tasks, sketches, steps, legend=[("you (facing)", you), *legend],
        inventory=lay["inventory"], item_icons=small[:-1], item_names=list(rules.kinds),
        status=status, max_sketch_len=length,
    )  # fmt: skip

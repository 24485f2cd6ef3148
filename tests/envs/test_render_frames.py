"""Tests for the annotated frames of envs/render.py: the panel beside the board (task, sketch
pointer, inventory, legend), and the frames of the three worlds (envs/<world>/render.py)."""

from __future__ import annotations

import pytest
import torch
from render_helpers import color_rows, has_color
from tensordict import TensorDict
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv
from torchrl_sketch.envs import render as render_mod
from torchrl_sketch.envs.cliff import render as cliff_render
from torchrl_sketch.envs.craft import render as craft_render
from torchrl_sketch.envs.maze import render as maze_render
from torchrl_sketch.envs.palette import DONE_COLOR, HIGHLIGHT_COLOR, MARGIN_COLOR, PANEL_COLOR
from torchrl_sketch.envs.raster import kind_icons
from torchrl_sketch.envs.render import ICON_PX, annotate_frames, grid_rgb, palette

from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv

# --------------------------------------------------------------------------- annotate_frames


def tiny_frames(steps, inventory=None, **kwargs) -> torch.Tensor:
    board = torch.zeros(len(steps), 120, 120, 3, dtype=torch.uint8)
    icons = kind_icons(palette(3), ICON_PX, ["disc"] * 3, ["a", "b", "c"])
    extra = {}
    if inventory is not None:
        extra = dict(inventory=inventory, item_icons=icons[:3], item_names=["ant", "bee", "cat"])
    return annotate_frames(
        board, ["task"] * len(steps), [["one", "two", "three"]] * len(steps), steps,
        legend=[("ant", icons[0]), ("bee", icons[1])], **extra, **kwargs,
    )  # fmt: skip


def test_annotate_frames_highlight_follows_the_step() -> None:
    frames = tiny_frames([0, 1, 2, 3, None])
    bars = [color_rows(f, HIGHLIGHT_COLOR) for f in frames]
    assert all(len(b) > 0 for b in bars[:3])
    heights = {len(b) for b in bars[:3]}
    assert len(heights) == 1  # one bar, moving down one line per step
    assert bars[0].min() < bars[1].min() < bars[2].min()
    assert bars[1].min() - bars[0].min() == bars[2].min() - bars[1].min()
    assert len(bars[3]) == 0 and len(bars[4]) == 0  # sketch passed / pointer unknown
    assert has_color(frames[3], DONE_COLOR)  # all ticked, greyed
    # the board is pasted unchanged, the rest of the frame is the panel colour or text
    m = render_mod._MARGIN
    assert (frames[:, m : m + 120, m : m + 120] == 0).all()
    assert torch.equal(frames[0, 0, 0], torch.tensor(PANEL_COLOR, dtype=torch.uint8))


def test_annotate_frames_inventory_and_legend() -> None:
    inv = torch.tensor([[0, 0, 0], [2, 0, 0], [3, 0, 0], [2, 0, 5]])
    frames = tiny_frames([0, 0, 0, 0], inventory=inv)
    assert frames.shape[0] == 4
    assert frames.shape == tiny_frames([1, 2, 3, None], inventory=inv * 7).shape
    colors = palette(3)
    legend = frames[:, -60:]  # the legend strip at the bottom
    assert all(has_color(legend[0], c) for c in colors[:2].tolist())
    assert not has_color(legend[0], colors[2].tolist())
    panel = frames[:, : frames.shape[1] - 60, 150:]
    assert not has_color(panel[0], colors[0].tolist())  # nothing held
    assert has_color(panel[1], colors[0].tolist()) and not has_color(panel[1], colors[2].tolist())
    assert has_color(panel[3], colors[2].tolist())
    assert not torch.equal(panel[1], panel[2])  # counts 2 and 3 draw differently
    assert torch.equal(frames[1, :, :150], frames[2, :, :150])  # ... only in the panel


def test_annotate_frames_rejects_bad_input() -> None:
    board = torch.zeros(2, 50, 50, 3, dtype=torch.uint8)
    with pytest.raises(ValueError, match="2 boards"):
        annotate_frames(board, ["t"], [["a"]] * 2)
    with pytest.raises(ValueError, match="sketch steps"):
        annotate_frames(board, ["t"] * 2, [["a"]] * 2, [0])
    with pytest.raises(ValueError, match="icons must have shape"):
        annotate_frames(board, ["t"] * 2, [["a"]] * 2, legend=[("x", torch.zeros(8, 8, 3))])
    with pytest.raises(ValueError, match="item_icons"):
        annotate_frames(board, ["t"] * 2, [["a"]] * 2, inventory=torch.zeros(2, 3))
    with pytest.raises(ValueError, match="uint8"):
        annotate_frames(board.float(), ["t"] * 2, [["a"]] * 2)


# --------------------------------------------------------------------------- world frames


def craft_sketch_env(batch: int, task: str = "get gem") -> SketchEnv:
    env = SketchEnv(CraftEnv(batch_size=[batch], seed=0))
    env.task_probs = [float(n == task) for n in env.task_names]
    env.reset()
    return env


def act(env, actions) -> None:
    env.step(TensorDict({"action": torch.tensor(actions)}, batch_size=env.batch_size))


def test_craft_frames_show_board_sketch_step_and_legend() -> None:
    env = craft_sketch_env(2)
    world, rules = env.world, env.world.rules
    before = craft_render.render_frames(env)
    assert before.dtype == torch.uint8 and before.shape[0] == 2
    m, side = render_mod._MARGIN, 10 * craft_render.FRAME_CELL_PX
    lay = world.layout()
    board = grid_rgb(
        torch.where(lay["grid"] < 0, world.n_kinds, lay["grid"]), lay["agent_pos"],
        lay["agent_dir"], n_kinds=world.n_kinds, cell_px=craft_render.FRAME_CELL_PX,
        icons=craft_render.icons(rules, craft_render.FRAME_CELL_PX),
    )  # fmt: skip
    assert torch.equal(before[:, m : m + side, m : m + side], board)
    act(env, [env.stop_action, 0])  # row 0: STOP (next subtask, world unchanged); row 1 moves
    after = craft_render.render_frames(env)
    assert after.shape == before.shape
    b0, a0 = color_rows(before[0], HIGHLIGHT_COLOR), color_rows(after[0], HIGHLIGHT_COLOR)
    assert a0.min() > b0.max() and len(a0) == len(b0)  # the bar moved one line down
    assert torch.equal(after[0, : m + side, : m + side], before[0, : m + side, : m + side])
    assert torch.equal(
        color_rows(after[1], HIGHLIGHT_COLOR), color_rows(before[1], HIGHLIGHT_COLOR)
    )
    # the legend (below board and panel) holds the colour of every kind a board can hold
    legend = after[0, m + side + m :]
    for kind in [rules.boundary, *rules.workshops, "water", "stone", "iron", "grass", "wood",
                 "gold", "gem"]:  # fmt: skip
        assert has_color(legend, palette(world.n_kinds)[rules.kind(kind)].tolist()), kind
    assert not has_color(legend, palette(world.n_kinds)[rules.kind("ladder")].tolist())


def test_craft_frames_show_the_inventory_counts() -> None:
    world = CraftEnv(batch_size=[3], seed=0)
    world.reset()
    lay = world.layout()
    inv = torch.zeros(3, world.n_kinds)
    wood, stick = world.rules.kind("wood"), world.rules.kind("stick")
    inv[1, wood], inv[2, wood], inv[2, stick] = 1, 2, 1
    lay["inventory"] = inv
    same = lay["grid"][:1].expand(3, -1, -1).clone()
    lay["grid"], lay["agent_pos"] = same, lay["agent_pos"][:1].expand(3, -1).clone()
    lay["agent_dir"] = lay["agent_dir"][:1].expand(3).clone()
    world.reset(TensorDict({"layout": lay}, batch_size=[3]))
    frames = craft_render.render_frames(world)  # a bare world: its tasks, no pointer
    assert len(color_rows(frames[0], HIGHLIGHT_COLOR)) == 0
    m, side = render_mod._MARGIN, 10 * craft_render.FRAME_CELL_PX
    panel = frames[:, : m + side, m + side :]
    colors = palette(world.n_kinds)
    assert not has_color(panel[0], colors[wood].tolist())
    assert has_color(panel[1], colors[wood].tolist()) and not has_color(
        panel[1], colors[stick].tolist()
    )
    assert has_color(panel[2], colors[stick].tolist())
    assert torch.equal(frames[0, :, : m + side], frames[1, :, : m + side])  # same board
    assert not torch.equal(panel[0], panel[1]) and not torch.equal(panel[1], panel[2])


def board_box(img: torch.Tensor) -> tuple[int, int, int, int]:
    """top, bottom, left, right (inclusive) of the pixels that are not the margin colour."""
    ink = (img != torch.tensor(MARGIN_COLOR, dtype=torch.uint8)).any(-1)
    rows, cols = ink.any(1).nonzero().squeeze(1), ink.any(0).nonzero().squeeze(1)
    return int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max())


def check_fills(img: torch.Tensor, rx: int, ry: int) -> None:
    """The board (``6 rx + 1`` x ``6 ry + 1`` cells) fills ``img`` along its longer side,
    keeps its aspect and is centred."""
    side = img.shape[0]
    top, bottom, left, right = board_box(img)
    h, w = bottom - top + 1, right - left + 1
    assert max(h, w) >= 0.9 * side, (h, w, side)
    assert h * (6 * rx + 1) == w * (6 * ry + 1)
    assert abs(top - (side - 1 - bottom)) <= 1 and abs(left - (side - 1 - right)) <= 1


def test_maze_boards_fill_their_frames() -> None:
    world = MazeEnv(batch_size=[8], seed=1)
    world.reset()
    rooms = world.layout()["rooms"]
    assert len(rooms.unique(dim=0)) > 1  # boards of several sizes in one batch
    frames = world.render_rgb()
    assert frames.shape == (8, 31 * 12, 31 * 12, 3)
    for b, (rx, ry) in enumerate(rooms.tolist()):
        check_fills(frames[b], rx, ry)
    env = SketchEnv(world)
    env.reset()
    annotated = maze_render.render_frames(env)
    m, box = render_mod._MARGIN, maze_render.FRAME_BOARD_PX
    for b, (rx, ry) in enumerate(env.world.layout()["rooms"].tolist()):
        check_fills(annotated[b, m : m + box, m : m + box], rx, ry)
    assert all(len(color_rows(f, HIGHLIGHT_COLOR)) > 0 for f in annotated)


def test_maze_frames_letter_keys_like_their_doors() -> None:
    icons = maze_render.icons(24)
    locked, keys = maze_render.F_LOCKED, maze_render.F_KEY
    assert not torch.equal(icons[locked], icons[locked + 1])  # A and B differ
    assert not torch.equal(icons[keys], icons[keys + 1])  # a and b differ
    world = MazeEnv(batch_size=[4], seed=0)
    world.reset()
    lay = world.layout()
    shut = lay["keys"][..., 0] >= 0
    grid = maze_render._cells(world, lay, 0, 1, locked, keys, maze_render.F_KINDS, lettered=True)
    for b in range(4):
        for j, slot in enumerate(shut[b].nonzero().squeeze(1).tolist()):
            (dx, dy), (kx, ky) = lay["doors"][b, slot].tolist(), lay["keys"][b, slot].tolist()
            assert grid[b, dx, dy] == locked + j and grid[b, kx, ky] == keys + j


def test_cliff_frames_annotate_the_view(monkeypatch) -> None:
    def fake_view(env, index, width, height):  # no GL needed: a flat view per row
        return torch.full((height, width, 3), 40 + index, dtype=torch.uint8)

    monkeypatch.setattr(cliff_render, "render_rgb", fake_view)
    env = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0))
    name = next(t.name for t in env.world.rules.tasks if len(t.sketch) == 3)
    env.task_probs = [float(n == name) for n in env.task_names]
    env.reset()
    before = cliff_render.render_frames(env, 96, 96)
    m = render_mod._MARGIN
    assert (before[1, m : m + 96, m : m + 96] == 41).all()
    env.step(
        TensorDict({"action": torch.zeros(2, 8), "stop": torch.tensor([1, 0])}, batch_size=[2])
    )
    after = cliff_render.render_frames(env, 96, 96)
    assert (
        color_rows(after[0], HIGHLIGHT_COLOR).min() > color_rows(before[0], HIGHLIGHT_COLOR).max()
    )
    assert torch.equal(
        color_rows(after[1], HIGHLIGHT_COLOR), color_rows(before[1], HIGHLIGHT_COLOR)
    )

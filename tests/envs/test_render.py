"""Tests for envs/render.py and envs/raster.py: RGB frames, icons, text, annotated frames of
the three worlds, ANSI text, GIF/MP4/PNG writing, and the early GL-backend check (envs/gl.py)."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv
from torchrl_sketch.envs import render as render_mod
from torchrl_sketch.envs.cliff import render as cliff_render
from torchrl_sketch.envs.craft import render as craft_render
from torchrl_sketch.envs.gl import check_gl_backend, find_gl_library
from torchrl_sketch.envs.maze import render as maze_render
from torchrl_sketch.envs.palette import DONE_COLOR, HIGHLIGHT_COLOR, MARGIN_COLOR, PANEL_COLOR
from torchrl_sketch.envs.raster import draw_text, kind_icons, text_alpha, text_width
from torchrl_sketch.envs.render import (
    AGENT_GLYPHS,
    BACKGROUND_COLOR,
    ICON_PX,
    KIND_COLORS,
    annotate_frames,
    grid_ansi,
    grid_rgb,
    palette,
    rgb_to_ansi256,
    write_frames,
)

from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv

N_KINDS = 20
SIZE = 10
CELL = 12
EMPTY = N_KINDS
GLYPHS = "#TWFsSiGwgdpkarbhcBL"


def cell_patch(
    img: torch.Tensor, x: int, y: int, height: int = SIZE, c: int = CELL
) -> torch.Tensor:
    """Pixels of cell (x, y) of one image (row 0 of the image is y = height - 1)."""
    r = (height - 1 - y) * c
    return img[r : r + c, x * c : (x + 1) * c]


def cell_center(img: torch.Tensor, x: int, y: int) -> tuple[int, ...]:
    return tuple(cell_patch(img, x, y)[CELL // 2, CELL // 2].tolist())


def random_batch(batch: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    gen = torch.Generator().manual_seed(seed)
    grid = torch.randint(0, N_KINDS + 1, (batch, SIZE, SIZE), generator=gen)
    pos = torch.randint(0, SIZE, (batch, 2), generator=gen)
    direction = torch.randint(0, 4, (batch,), generator=gen)
    inv = torch.randint(0, 5, (batch, N_KINDS), generator=gen).float()
    mark = torch.rand(batch, SIZE, SIZE, generator=gen) < 0.1
    return grid, pos, direction, inv, mark


# --------------------------------------------------------------------------- palette


def test_palette_distinct_and_fixed() -> None:
    colors = palette(N_KINDS).int()
    assert colors.dtype == torch.int32 and colors.shape == (N_KINDS, 3)
    assert palette(N_KINDS).dtype == torch.uint8
    assert torch.equal(palette(N_KINDS), KIND_COLORS)
    background = torch.tensor(BACKGROUND_COLOR)
    for a, b in itertools.combinations(list(colors) + [background], 2):
        assert (a - b).float().norm() > 40, (a, b)
    many = palette(40)
    assert many.shape == (40, 3) and many.dtype == torch.uint8
    assert torch.equal(many[:N_KINDS], KIND_COLORS)
    assert len({tuple(c) for c in many.tolist()} | {BACKGROUND_COLOR}) == 41
    assert torch.equal(palette(40), many)


def test_ansi256_codes() -> None:
    assert rgb_to_ansi256((255, 0, 0)) == 196
    assert rgb_to_ansi256((0, 0, 0)) == 16
    assert 232 <= rgb_to_ansi256((128, 128, 128)) <= 255
    assert len({rgb_to_ansi256(c) for c in KIND_COLORS.tolist()}) == N_KINDS


# --------------------------------------------------------------------------- grid_rgb


def test_grid_rgb_shape_dtype() -> None:
    grid, pos, direction, _, _ = random_batch(3)
    img = grid_rgb(grid, pos, direction, n_kinds=N_KINDS)
    assert img.shape == (3, SIZE * CELL, SIZE * CELL, 3)
    assert img.dtype == torch.uint8
    assert img.is_contiguous()
    small = grid_rgb(grid, pos, direction, n_kinds=N_KINDS, cell_px=6)
    assert small.shape == (3, SIZE * 6, SIZE * 6, 3)


def test_grid_rgb_non_square_orientation() -> None:
    grid = torch.full((1, 4, 3), EMPTY)  # W = 4, H = 3
    grid[0, 3, 2] = 5  # top-right cell
    grid[0, 0, 0] = 7  # bottom-left cell
    img = grid_rgb(grid, torch.tensor([[1, 1]]), torch.tensor([0]), n_kinds=N_KINDS)[0]
    assert img.shape == (3 * CELL, 4 * CELL, 3)
    mid = CELL // 2
    assert img[mid, 3 * CELL + mid].tolist() == palette(N_KINDS)[5].tolist()
    assert img[2 * CELL + mid, mid].tolist() == palette(N_KINDS)[7].tolist()
    assert img[mid, mid].tolist() == list(BACKGROUND_COLOR)


def test_grid_rgb_kinds_give_different_colours() -> None:
    grid = torch.full((N_KINDS + 1, SIZE, SIZE), EMPTY)
    grid[:, 6, 7] = torch.arange(N_KINDS + 1)  # every kind, plus empty, at cell (6, 7)
    pos = torch.zeros(N_KINDS + 1, 2, dtype=torch.long)
    img = grid_rgb(grid, pos, torch.zeros(N_KINDS + 1, dtype=torch.long), n_kinds=N_KINDS)
    centers = [cell_center(img[k], 6, 7) for k in range(N_KINDS + 1)]
    assert len(set(centers)) == N_KINDS + 1
    assert centers[3] == tuple(palette(N_KINDS)[3].tolist())
    assert centers[EMPTY] == BACKGROUND_COLOR
    # The rest of the grid is unaffected by the kind at (6, 7).
    assert torch.equal(cell_patch(img[0], 2, 2), cell_patch(img[5], 2, 2))


def test_grid_rgb_grid_lines_are_darker() -> None:
    grid = torch.full((SIZE, SIZE), EMPTY)
    grid[4, 4] = 9
    img = grid_rgb(grid, torch.tensor([0, 0]), 0, n_kinds=N_KINDS).int()
    patch = cell_patch(img, 4, 4)
    assert (patch[0, CELL // 2] < patch[CELL // 2, CELL // 2]).all()
    assert (patch[CELL // 2, 0] < patch[CELL // 2, CELL // 2]).all()


def test_grid_rgb_four_directions_differ() -> None:
    grid = torch.full((4, SIZE, SIZE), EMPTY)
    pos = torch.tensor([[4, 5]] * 4)
    img = grid_rgb(grid, pos, torch.arange(4), n_kinds=N_KINDS)
    patches = [cell_patch(img[d], 4, 5) for d in range(4)]
    for a, b in itertools.combinations(patches, 2):
        assert not torch.equal(a, b)
    # The agent is visible: its cell differs from an empty cell.
    empty = cell_patch(img[0], 0, 0)
    assert all(not torch.equal(p, empty) for p in patches)
    # The up-pointing triangle (dir 1) is wider towards the bottom of the image.
    dark = (patches[1].int().sum(-1) < 200).sum(1)
    assert dark[CELL // 4] < dark[3 * CELL // 4]
    # Everything outside the agent's cell is identical across directions.
    outside = torch.ones(SIZE * CELL, SIZE * CELL, dtype=torch.bool)
    r0 = (SIZE - 1 - 5) * CELL
    outside[r0 : r0 + CELL, 4 * CELL : 5 * CELL] = False
    assert torch.equal(img[0][outside], img[3][outside])


def test_grid_rgb_inventory_strip() -> None:
    grid, pos, direction, _, _ = random_batch(2)
    inv = torch.zeros(2, N_KINDS)
    inv[0, 8] = 3
    inv[1, 8] = 7
    plain = grid_rgb(grid, pos, direction, n_kinds=N_KINDS)
    with_inv = grid_rgb(grid, pos, direction, inv, n_kinds=N_KINDS)
    assert with_inv.shape[0] == 2 and with_inv.shape[2] == plain.shape[2]
    assert with_inv.shape[1] > plain.shape[1]
    assert with_inv.is_contiguous()
    # The grid part is unchanged; the strips differ because the counts differ.
    assert torch.equal(with_inv[:, : plain.shape[1]], plain)
    strip = with_inv[:, plain.shape[1] :]
    assert not torch.equal(strip[0], strip[1])
    # The swatch shows the kind's colour.
    colour = palette(N_KINDS)[8]
    assert (strip[0] == colour).all(-1).any()
    # Same count, other kind: a different swatch colour; zero counts: an empty strip.
    inv2 = torch.zeros(2, N_KINDS)
    inv2[0, 8] = 3
    inv2[1, 2] = 3
    strip2 = grid_rgb(grid, pos, direction, inv2, n_kinds=N_KINDS)[:, plain.shape[1] :]
    assert not torch.equal(strip2[0], strip2[1])
    empty = grid_rgb(grid, pos, direction, torch.zeros(2, N_KINDS), n_kinds=N_KINDS)
    empty_strip = empty[:, plain.shape[1] :]
    assert empty.shape == with_inv.shape
    assert (empty_strip == empty_strip[0, 0, 0]).all()
    # Float and integer counts render alike.
    assert torch.equal(grid_rgb(grid, pos, direction, inv.long(), n_kinds=N_KINDS), with_inv)


def test_grid_rgb_inventory_many_kinds_fit_width() -> None:
    grid, pos, direction, _, _ = random_batch(1)
    inv = torch.full((1, N_KINDS), 42.0)
    img = grid_rgb(grid, pos, direction, inv, n_kinds=N_KINDS)
    assert img.shape[2] == SIZE * CELL
    narrow = grid_rgb(
        grid[:, :2, :2], torch.zeros(1, 2, dtype=torch.long), direction, inv, n_kinds=N_KINDS
    )
    assert narrow.shape[2] == 2 * CELL


def test_grid_rgb_mark_highlights_border() -> None:
    grid = torch.full((2, SIZE, SIZE), EMPTY)
    mark = torch.zeros(2, SIZE, SIZE, dtype=torch.bool)
    mark[1, 3, 3] = True
    pos = torch.zeros(2, 2, dtype=torch.long)
    img = grid_rgb(grid, pos, torch.zeros(2, dtype=torch.long), n_kinds=N_KINDS, mark=mark)
    a, b = cell_patch(img[0], 3, 3), cell_patch(img[1], 3, 3)
    assert not torch.equal(a, b)
    assert torch.equal(a[CELL // 2, CELL // 2], b[CELL // 2, CELL // 2])  # centre untouched
    assert torch.equal(img[0][: 6 * CELL], img[1][: 6 * CELL])  # other rows untouched


def test_grid_rgb_batch_rows_independent() -> None:
    grid, pos, direction, inv, mark = random_batch(4, seed=3)
    batch = grid_rgb(grid, pos, direction, inv, n_kinds=N_KINDS, mark=mark)
    for b in range(4):
        alone = grid_rgb(
            grid[b : b + 1],
            pos[b : b + 1],
            direction[b : b + 1],
            inv[b : b + 1],
            n_kinds=N_KINDS,
            mark=mark[b : b + 1],
        )
        assert torch.equal(batch[b], alone[0])
    single = grid_rgb(grid[1], pos[1], direction[1], inv[1], n_kinds=N_KINDS, mark=mark[1])
    assert single.shape == batch.shape[1:]
    assert torch.equal(batch[1], single)
    # Python int direction and numpy inputs are accepted for a single grid.
    single_np = grid_rgb(
        grid[1].numpy(), pos[1].numpy(), int(direction[1]), inv[1], n_kinds=N_KINDS, mark=mark[1]
    )
    assert torch.equal(single_np, single)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"grid": torch.full((1, 3, 3), 21)}, "grid values"),
        ({"grid": torch.zeros(1, 3, 3)}, "dtype"),
        ({"agent_pos": torch.tensor([[3, 0]])}, "agent_pos"),
        ({"agent_dir": torch.tensor([4])}, "agent_dir"),
        ({"inventory": torch.zeros(1, 5)}, "inventory"),
        ({"mark": torch.zeros(1, 2, 3, dtype=torch.bool)}, "mark"),
        ({"cell_px": 2}, "cell_px"),
    ],
)
def test_grid_rgb_rejects_bad_input(kwargs: dict, match: str) -> None:
    args = {
        "grid": torch.full((1, 3, 3), EMPTY),
        "agent_pos": torch.tensor([[0, 0]]),
        "agent_dir": torch.tensor([0]),
        "n_kinds": N_KINDS,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        grid_rgb(**args)


# --------------------------------------------------------------------------- grid_ansi


def ansi_example() -> tuple[torch.Tensor, torch.Tensor]:
    grid = torch.full((6, 4), EMPTY)  # W = 6, H = 4
    grid[1, 3] = 8  # wood 'w' at x=1, top row
    grid[5, 0] = 0  # boundary '#' at x=5, bottom row
    return grid, torch.tensor([2, 1])


@pytest.mark.parametrize("direction", range(4))
def test_grid_ansi_agent_glyph(direction: int) -> None:
    grid, pos = ansi_example()
    text = grid_ansi(grid, pos, direction, GLYPHS, color=False)
    lines = text.split("\n")
    assert lines[4 - 1 - 1][2] == AGENT_GLYPHS[direction] == "v^<>"[direction]
    others = set("v^<>") - {AGENT_GLYPHS[direction]}
    assert not others & set(text)
    colored = grid_ansi(grid, pos, direction, GLYPHS)
    assert AGENT_GLYPHS[direction] in colored


def test_grid_ansi_layout_plain() -> None:
    grid, pos = ansi_example()
    text = grid_ansi(grid, pos, 3, GLYPHS, color=False)
    lines = text.split("\n")
    assert lines == [".w....", "......", "..>...", ".....#"]
    assert lines[4 - 1 - 3][1] == "w"  # (x=1, y=3) is on the first line
    assert lines[4 - 1 - 0][5] == "#"  # (x=5, y=0) is on the last line
    assert "\x1b[" not in text
    custom = grid_ansi(grid, pos, 3, {8: "W"}, n_kinds=N_KINDS, empty=" ", color=False)
    assert custom.split("\n") == [" W    ", "      ", "  >   ", "     ?"]


def test_grid_ansi_color_codes_match_palette() -> None:
    grid, pos = ansi_example()
    text = grid_ansi(grid, pos, 3, GLYPHS, color=True)
    code = rgb_to_ansi256(palette(N_KINDS)[8])
    assert f"\x1b[38;5;{code}mw\x1b[0m" in text
    plain = text
    for seq in {s.split("m")[0] + "m" for s in text.split("\x1b")[1:]}:
        plain = plain.replace("\x1b" + seq, "")
    assert plain == grid_ansi(grid, pos, 3, GLYPHS, color=False)


def test_grid_ansi_inventory_line() -> None:
    grid, pos = ansi_example()
    inv = torch.zeros(N_KINDS)
    inv[8] = 2
    inv[6] = 1
    names = [f"kind{k}" for k in range(N_KINDS)]
    names[6], names[8] = "iron", "wood"
    text = grid_ansi(grid, pos, 0, GLYPHS, inventory=inv, kind_names=names, color=False)
    lines = text.split("\n")
    assert len(lines) == 5
    assert lines[-1] == "iron:1 wood:2"
    by_glyph = grid_ansi(grid, pos, 0, GLYPHS, inventory=inv, color=False)
    assert by_glyph.split("\n")[-1] == "i:1 w:2"
    nothing = grid_ansi(grid, pos, 0, GLYPHS, inventory=torch.zeros(N_KINDS), color=False)
    assert nothing.split("\n")[-1] == "(empty)"
    assert len(grid_ansi(grid, pos, 0, GLYPHS, color=False).split("\n")) == 4


def test_grid_ansi_rejects_bad_input() -> None:
    grid, pos = ansi_example()
    with pytest.raises(ValueError, match="agent_dir"):
        grid_ansi(grid, pos, 5, GLYPHS)
    with pytest.raises(ValueError, match="grid value"):
        grid_ansi(grid + 30, pos, 0, GLYPHS)
    with pytest.raises(ValueError, match="single characters"):
        grid_ansi(grid, pos, 0, {0: "##"}, n_kinds=N_KINDS)


# --------------------------------------------------------------------------- write_frames


def make_frames(t: int = 5) -> torch.Tensor:
    grid, pos, direction, inv, _ = random_batch(t, seed=7)
    return grid_rgb(grid, pos, direction, inv, n_kinds=N_KINDS)


def test_write_frames_gif_round_trip(tmp_path: Path) -> None:
    frames = make_frames(5)
    out = write_frames(frames, tmp_path / "sub" / "run.gif", fps=5)
    assert out == [tmp_path / "sub" / "run.gif"]
    back = iio.imread(out[0], index=None)
    assert back.shape[0] == 5
    assert back.shape[1:3] == frames.shape[1:3]
    # A list of numpy images works as well.
    out2 = write_frames([f.numpy() for f in frames[:3]], tmp_path / "list.GIF")
    assert iio.imread(out2[0], index=None).shape[0] == 3


def test_write_frames_png_directory(tmp_path: Path) -> None:
    frames = make_frames(4)
    out = write_frames(frames, tmp_path / "frames")
    assert [p.name for p in out] == [f"frame_{i:03d}.png" for i in range(4)]
    assert sorted((tmp_path / "frames").iterdir()) == out
    for path, frame in zip(out, frames):
        assert np.array_equal(iio.imread(path), frame.numpy())
    # An existing directory is used as is, even with a dot in its name.
    existing = tmp_path / "run.v1"
    existing.mkdir()
    assert len(write_frames(frames.numpy(), existing)) == 4


def test_write_frames_rejects_bad_input(tmp_path: Path) -> None:
    frames = make_frames(2)
    with pytest.raises(ValueError, match=r"unknown suffix '\.avi'.*'\.mp4'"):
        write_frames(frames, tmp_path / "run.avi")
    with pytest.raises(ValueError, match="float32"):
        write_frames(frames.float(), tmp_path / "run.gif")
    with pytest.raises(ValueError, match=r"\(2, 138, 120\)"):
        write_frames(frames[..., 0].contiguous(), tmp_path / "x.gif")
    with pytest.raises(ValueError, match="frames\\[1\\]"):
        write_frames([frames[0], frames[1, :, :, :2]], tmp_path / "d")
    with pytest.raises(ValueError, match="empty"):
        write_frames([], tmp_path / "d")
    with pytest.raises(ValueError, match="fps"):
        write_frames(frames, tmp_path / "run.gif", fps=0)


def test_write_frames_mp4_round_trip(tmp_path: Path) -> None:
    frames = make_frames(5)  # (5, 138, 120, 3): even sides
    out = write_frames(frames, tmp_path / "sub" / "run.mp4", fps=5)
    assert out == [tmp_path / "sub" / "run.mp4"]
    back = iio.imread(out[0], plugin="FFMPEG", index=None)
    assert back.shape == tuple(frames.shape) and back.dtype == np.uint8
    # H.264 is lossy, but each frame comes back close to its own and unlike the others
    err = np.abs(back.astype(int) - frames.numpy().astype(int)).mean((1, 2, 3))
    assert (err < 12).all(), err
    other = np.abs(back[0].astype(int) - frames[1].numpy().astype(int)).mean()
    assert other > 3 * err[0]
    # odd sides get one more row / column (H.264 needs even sides); lists work too
    odd = [f.numpy()[:137, :119] for f in frames[:3]]
    back = iio.imread(write_frames(odd, tmp_path / "odd.MP4")[0], plugin="FFMPEG", index=None)
    assert back.shape == (3, 138, 120, 3)
    with pytest.raises(ValueError, match="MP4 frames must share one shape"):
        write_frames([frames[0], frames[1, :100]], tmp_path / "bad.mp4")


# --------------------------------------------------------------------------- text and icons


def has_color(img: torch.Tensor, rgb) -> bool:
    return bool((img == torch.tensor(rgb, dtype=torch.uint8)).all(-1).any())


def color_rows(img: torch.Tensor, rgb) -> torch.Tensor:
    """Indices of the image rows holding at least one pixel of colour ``rgb``."""
    return (img == torch.tensor(rgb, dtype=torch.uint8)).all(-1).any(-1).nonzero().squeeze(1)


def test_text_alpha_widths_ellipsis_and_faces() -> None:
    a = text_alpha(["", "i", "iii", "WWW"], 16)
    assert a.shape[0] == 4 and a.dtype == torch.float32
    assert a[0].max() == 0 and a[1].max() > 0.9
    ink_cols = [(row.amax(0) > 0.05).nonzero().max().item() for row in a[1:]]
    assert ink_cols[0] < ink_cols[1] < ink_cols[2]  # wider strings reach further right
    assert text_width("WWW", 16) > text_width("iii", 16) > 0
    assert not torch.equal(text_alpha(["Ab"], 16, bold=True), text_alpha(["Ab"], 16))
    assert torch.equal(text_alpha(["€"], 16), text_alpha(["?"], 16))  # unknown: '?'
    long = "get_wood then use_workbench then get_iron"
    cut = text_alpha([long], 16, max_width=120)
    assert cut.shape[2] <= 120 < text_width(long, 16)
    assert torch.equal(cut[..., :40], text_alpha([long], 16)[..., :40])  # same start
    with pytest.raises(ValueError, match="px"):
        text_alpha(["x"], 3)


def test_draw_text_per_row_colours_and_clipping() -> None:
    canvas = torch.full((2, 30, 60, 3), 255, dtype=torch.uint8)
    colors = torch.tensor([[200, 0, 0], [0, 0, 200]], dtype=torch.uint8)
    draw_text(canvas, ["Hi", ""], 2, 2, 16, colors)
    assert has_color(canvas[0], (200, 0, 0)) and (canvas[1] == 255).all()
    before = canvas.clone()
    draw_text(canvas, ["a very long line that runs off"] * 2, 25, 50, 16)  # clipped, no error
    assert torch.equal(canvas[:, :25], before[:, :25]) and torch.equal(
        canvas[:, :, :50], before[:, :, :50]
    )


def test_kind_icons_shapes_and_letters() -> None:
    colors = torch.tensor([[40, 40, 60], [240, 200, 20], [200, 40, 40], [60, 160, 60]])
    icons = kind_icons(colors.to(torch.uint8), 30, ["full", "disc", "block", "frame"],
                       ["", "w", "T", ""])  # fmt: skip
    assert icons.shape == (5, 30, 30, 3) and icons.dtype == torch.uint8
    floor = torch.tensor(BACKGROUND_COLOR, dtype=torch.uint8)
    assert (icons[4] == floor).all()  # the empty cell
    assert (icons[0] == colors[0].to(torch.uint8)).all()  # full, no letter
    assert torch.equal(icons[1, 0, 0], floor) and torch.equal(icons[3, 15, 15], floor)
    assert torch.equal(icons[3, 0, 15], colors[3].to(torch.uint8))  # frame: rim in colour
    rim, middle = icons[2, 0, 0].int(), icons[2, 4, 4].int()
    assert (rim < middle).all()  # block: a darker rim
    # letters: dark on the light token, white on the dark tile
    assert (icons[1].int().sum(-1) < 100).any() and has_color(icons[2], (255, 255, 255))
    plain = kind_icons(colors.to(torch.uint8), 30, ["full", "disc", "block", "frame"])
    assert not torch.equal(plain[1], icons[1]) and torch.equal(plain[0], icons[0])
    with pytest.raises(ValueError, match="unknown icon shapes"):
        kind_icons(colors.to(torch.uint8), 30, ["full", "star", "disc", "disc"])
    with pytest.raises(ValueError, match="4 colours"):
        kind_icons(colors.to(torch.uint8), 30, ["full"])


def test_grid_rgb_with_icons_and_agent_styles() -> None:
    n = 3
    icons = kind_icons(palette(n), 24, ["full", "disc", "block"], ["", "a", "B"])
    grid = torch.full((4, 5, 5), n)
    grid[:, 1, 2], grid[:, 3, 3] = 1, 2
    pos = torch.tensor([[0, 0]] * 4)
    img = grid_rgb(grid, pos, torch.arange(4), n_kinds=n, cell_px=24, icons=icons)
    assert img.shape == (4, 120, 120, 3)
    for x, y, k in [(1, 2, 1), (3, 3, 2), (4, 4, n)]:
        patch = cell_patch(img[0], x, y, height=5, c=24)
        assert torch.equal(patch[1:-1, 1:-1], icons[k, 1:-1, 1:-1])  # all but the grid lines
    agent = [cell_patch(img[d], 0, 0, height=5, c=24) for d in range(4)]
    assert all(not torch.equal(a, b) for a, b in itertools.combinations(agent, 2))
    dots = grid_rgb(grid, pos, torch.arange(4), n_kinds=n, cell_px=24, icons=icons, agent="dot")
    assert all(torch.equal(dots[0], dots[d]) for d in range(4))  # a dot has no facing
    assert not torch.equal(dots[0], img[0])
    with pytest.raises(ValueError, match="icons must have shape"):
        grid_rgb(grid, pos, torch.arange(4), n_kinds=n, cell_px=12, icons=icons)
    with pytest.raises(ValueError, match="agent"):
        grid_rgb(grid, pos, torch.arange(4), n_kinds=n, agent="arrow")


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


# --------------------------------------------------------------------------- GL backend check


def test_gl_check_names_the_variable_and_the_fix() -> None:
    with pytest.raises(ImportError, match=r"MUJOCO_GL='osmesa' asks MuJoCo for OSMesa") as err:
        check_gl_backend({"MUJOCO_GL": "osmesa"}, find=lambda name: None)
    text = str(err.value)
    assert "libOSMesa is not installed" in text and "apt-get install libosmesa6" in text
    assert "Unset MUJOCO_GL" in text and "MUJOCO_GL=egl" in text
    with pytest.raises(ImportError, match=r"PYOPENGL_PLATFORM='osmesa'"):
        check_gl_backend({"MUJOCO_GL": "OSMesa", "PYOPENGL_PLATFORM": "osmesa"}, lambda n: None)
    with pytest.raises(ImportError, match="libEGL is not installed.*libegl1"):
        check_gl_backend({"MUJOCO_GL": "egl"}, find=lambda name: None)
    asked = []
    check_gl_backend(
        {"MUJOCO_GL": "osmesa"}, find=lambda name: asked.append(name) or "libOSMesa.so"
    )
    assert asked == ["OSMesa"]

    def never(name: str) -> None:
        pytest.fail(f"looked up {name} where MuJoCo loads no GL library")

    for env in ({}, {"MUJOCO_GL": "glfw"}, {"PYOPENGL_PLATFORM": "osmesa"},
                {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}):  # fmt: skip
        check_gl_backend(env, find=never)


IMPORT = """
import sys
{patch}
try:
    import torchrl_sketch
except ImportError as e:
    print("ERROR", e)
print("torchrl.envs loaded:", "torchrl.envs" in sys.modules)
"""
# Loads envs/gl.py under its package name with a finder that finds nothing, so that the
# package's import picks it up: OSMesa then counts as missing even where it is installed.
PATCH = """
import importlib.util
spec = importlib.util.spec_from_file_location("torchrl_sketch.envs.gl", {path!r})
gl = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gl)
gl.find_gl_library = lambda name: None
sys.modules["torchrl_sketch.envs.gl"] = gl
"""


def import_with_osmesa(patch: str) -> tuple[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = "osmesa"
    run = subprocess.run([sys.executable, "-c", IMPORT.format(patch=patch)], env=env,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    return run.stdout, run.stderr


@pytest.mark.skipif(find_gl_library("OSMesa") is not None, reason="OSMesa is installed here")
def test_missing_osmesa_fails_first_with_the_fix() -> None:
    out, err = import_with_osmesa("")
    assert "ERROR MUJOCO_GL='osmesa'" in out and "apt-get install libosmesa6" in out, out + err
    assert "torchrl.envs loaded: False" in out  # reported before TorchRL loads mujoco
    assert "glGetError" not in out + err


def test_missing_osmesa_fails_first_with_a_patched_finder() -> None:
    gl_path = Path(render_mod.__file__).with_name("gl.py")
    out, err = import_with_osmesa(PATCH.format(path=str(gl_path)))
    assert "ERROR MUJOCO_GL='osmesa'" in out and "torchrl.envs loaded: False" in out, out + err

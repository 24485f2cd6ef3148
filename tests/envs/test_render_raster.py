"""Tests for envs/raster.py, envs/raster_icons.py, envs/raster_text.py and the palette: RGB
frames of grid worlds, the kind icons and agent styles, and text."""

from __future__ import annotations

import itertools

import pytest
import torch
from render_helpers import CELL, EMPTY, N_KINDS, SIZE, cell_patch, has_color, random_batch
from torchrl_sketch.envs.raster import draw_text, kind_icons, text_alpha, text_width
from torchrl_sketch.envs.render import (
    BACKGROUND_COLOR,
    KIND_COLORS,
    grid_rgb,
    palette,
    rgb_to_ansi256,
)


def cell_center(img: torch.Tensor, x: int, y: int) -> tuple[int, ...]:
    return tuple(cell_patch(img, x, y)[CELL // 2, CELL // 2].tolist())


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


# --------------------------------------------------------------------------- text and icons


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

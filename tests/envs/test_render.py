"""Tests for envs/render.py: RGB frames, ANSI text and GIF/PNG writing."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
import torch

try:
    from torchrl_sketch.envs.render import (
        AGENT_GLYPHS,
        BACKGROUND_COLOR,
        KIND_COLORS,
        grid_ansi,
        grid_rgb,
        palette,
        rgb_to_ansi256,
        write_frames,
    )
except ImportError:  # not installed: import from the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from envs.render import (
        AGENT_GLYPHS,
        BACKGROUND_COLOR,
        KIND_COLORS,
        grid_ansi,
        grid_rgb,
        palette,
        rgb_to_ansi256,
        write_frames,
    )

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
    with pytest.raises(ValueError, match=r"\.mp4"):
        write_frames(frames, tmp_path / "run.mp4")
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

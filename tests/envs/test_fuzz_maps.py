"""Fuzzing the text maps of the crafting world and the maze: random and mutated maps are
either refused with a ``ValueError`` naming the bad part or parse into a valid layout.
``pytest -s`` prints the inputs tried.
"""

from __future__ import annotations

import collections
import functools
import re

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from strategies import craft_layout, maze_board, maze_layout
from tensordict import TensorDict
from torchrl_sketch.envs import (
    CraftEnv,
    MazeEnv,
    load_craft_rules,
)
from torchrl_sketch.envs.craft.maps import parse_craft_map
from torchrl_sketch.envs.craft.rules import AGENT_GLYPHS, EMPTY_GLYPH, SIZE
from torchrl_sketch.envs.maze.maps import parse_maze_map
from torchrl_sketch.envs.maze.rules import ROOM

B = 3
TRIED: collections.Counter = collections.Counter()


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    yield
    print("\nfuzz inputs tried:", dict(sorted(TRIED.items())))


# ---------------------------------------------------------------------------- text maps
CRAFT = load_craft_rules()
CRAFT_KIND = {g: CRAFT.kind(k) for k, g in CRAFT.glyphs.items()}
CRAFT_ALPHABET = EMPTY_GLYPH + AGENT_GLYPHS + "".join(CRAFT.glyphs.values())
MAZE_ALPHABET = "#./@&*ABCabc"
OTHER = " \t\r\x0b\u00e9\u2028\U0001f600"


def craft_text(layout: dict) -> str:
    x0, y0 = layout["agent_pos"].tolist()
    inv = {v: g for g, v in CRAFT_KIND.items()}

    def glyph(x, y):
        if (x, y) == (x0, y0):
            return AGENT_GLYPHS[int(layout["agent_dir"])]
        k = int(layout["grid"][x, y])
        return EMPTY_GLYPH if k < 0 else inv[k]

    return "\n".join("".join(glyph(x, y) for x in range(SIZE)) for y in range(SIZE - 1, -1, -1))


@st.composite
def mutations(draw, text: str, alphabet: str) -> str:
    """``text`` with 0-3 edits: a character replaced, inserted or deleted, a line dropped or
    doubled, or padding added."""
    chars = st.one_of(st.sampled_from(alphabet), st.sampled_from(OTHER), st.characters())
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["replace", "replace", "insert", "delete", "line", "pad"]))
        i = draw(st.integers(0, max(0, len(text) - 1)))
        if op == "replace" and text:
            text = text[:i] + draw(chars) + text[i + 1 :]
        elif op == "insert":
            text = text[:i] + draw(chars) + text[i:]
        elif op == "delete":
            text = text[:i] + text[i + 1 :]
        elif op == "line":
            lines = text.split("\n")
            j = draw(st.integers(0, len(lines) - 1))
            lines[j : j + 1] = [] if draw(st.booleans()) else [lines[j]] * 2
            text = "\n".join(lines)
        else:
            text = (
                draw(st.sampled_from(["\n", "  ", "\n\n", " \n"]))
                + text
                + draw(st.sampled_from(["", "\n", "   ", "\t\n"]))
            )
    return text


def random_text(alphabet: str, sizes: list[int]) -> st.SearchStrategy[str]:
    chars = st.one_of(st.sampled_from(alphabet), st.sampled_from(OTHER), st.characters())
    n = st.one_of(st.sampled_from(sizes), st.integers(0, max(sizes) + 2))
    return n.flatmap(lambda h: n.flatmap(lambda w: st.lists(
        st.text(chars, min_size=w, max_size=w), min_size=h, max_size=h
    ))).map("\n".join)  # fmt: skip


def lines_of(text: str) -> list[str]:
    return [ln.rstrip() for ln in text.strip("\n").split("\n")]


def craft_expectation(text: str):
    """``(None, grid)`` for a valid map, or ``(strings, None)``: a refusal must name them all."""
    lines = lines_of(text)
    if len(lines) != SIZE or any(len(ln) != SIZE for ln in lines):
        return [f"got {len(lines)} lines"], None
    grid = torch.full((SIZE, SIZE), -1, dtype=torch.long)
    agents = []
    for row, line in enumerate(lines):
        for x, ch in enumerate(line):
            y = SIZE - 1 - row
            if ch in AGENT_GLYPHS:
                agents.append((x, y))
            elif ch in CRAFT_KIND:
                grid[x, y] = CRAFT_KIND[ch]
            elif ch != EMPTY_GLYPH:
                return [repr(ch), f"line {row + 1}, column {x + 1}"], None
    if len(agents) != 1:
        return ["agent", f"found {len(agents)}"], None
    border = torch.ones(SIZE, SIZE, dtype=torch.bool)
    border[1:-1, 1:-1] = False
    if (grid[border] != CRAFT.kind(CRAFT.boundary)).any():
        return ["border"], None
    return None, grid


@functools.cache
def craft_env() -> CraftEnv:
    return CraftEnv(batch_size=[1], seed=0)


@given(
    text=st.one_of(
        random_text(CRAFT_ALPHABET, [SIZE]),
        craft_layout(CRAFT).map(craft_text).flatmap(lambda t: mutations(t, CRAFT_ALPHABET)),
    )
)
def test_fuzzed_craft_maps(text):
    TRIED["maps/craft"] += 1
    want, grid = craft_expectation(text)
    try:
        layout = parse_craft_map(text, CRAFT)
    except ValueError as e:
        assert want is not None, f"a valid map refused: {e}\n{text}"
        assert all(s in str(e) for s in want), f"{str(e)!r} does not name {want}"
        return
    assert want is None, f"an invalid map accepted (expected an error naming {want}):\n{text}"
    assert torch.equal(layout["grid"], grid)
    env = craft_env()
    env.reset(TensorDict({"layout": env.layouts_from_maps(text)}, [1]))
    lay = env.layout()[0]
    assert torch.equal(lay["grid"], grid) and torch.equal(lay["agent_pos"], layout["agent_pos"])
    back = parse_craft_map("\n".join(env.render_text(0).split("\n")[:SIZE]), CRAFT)
    assert all(torch.equal(back[k], layout[k]) for k in layout), "render_text does not parse back"


@functools.cache
def maze_env() -> MazeEnv:
    return MazeEnv(batch_size=[1], seed=0)


def maze_text(board) -> str:
    env = maze_env()
    lay = maze_layout([board], env.max_doors)
    env.reset(TensorDict({"layout": lay, "task": torch.zeros(1, dtype=torch.long)}, [1]))
    return "\n".join(env.render_text(0).split("\n")[:-1])


def first_misplaced(lines: list[str]) -> tuple[int, int] | None:
    """The first cell, in reading order, the scan of ``parse_maze_map`` must refuse: a glyph
    out of place (walls and doors off the wall lines, floor, agent, goal and keys on them), an
    unknown glyph, a door letter or a key letter again."""
    h, seen = len(lines), set()
    for row, line in enumerate(lines):
        y = h - 1 - row
        for x, ch in enumerate(line):
            wall_line = x % ROOM == 0 or y % ROOM == 0
            if ch in "#/" or ch.isascii() and ch.isupper():
                ok = wall_line
            elif ch in ".@&*" or ch.isascii() and ch.islower():
                ok = not wall_line
            else:
                ok = False
            if ch.isascii() and ch.isalpha():
                ok, _ = ok and ch not in seen, seen.add(ch)
            if not ok:
                return x, y
    return None


INFORMATIVE = re.compile(r"\(\d+, \d+\)|'[^']+'|text map|lines|door|key|agent|goal")


@given(
    text=st.one_of(
        random_text(MAZE_ALPHABET, [7, 13, 19]),
        maze_board(max_doors=7).map(maze_text).flatmap(lambda t: mutations(t, MAZE_ALPHABET)),
    )
)
def test_fuzzed_maze_maps(text):
    TRIED["maps/maze"] += 1
    lines = lines_of(text)
    h, w = len(lines), len(lines[0])
    shape_ok = h > ROOM and w > ROOM and (h - 1) % ROOM == 0 and (w - 1) % ROOM == 0
    shape_ok = shape_ok and all(len(ln) == w for ln in lines)
    cell = first_misplaced(lines) if shape_ok else None
    try:
        layout = parse_maze_map(text)
    except ValueError as e:
        msg = str(e)
        if not shape_ok:
            assert "lines" in msg, msg
        elif cell is not None:
            assert f"({cell[0]}, {cell[1]})" in msg, f"{msg!r} does not name {cell}"
        assert INFORMATIVE.search(msg), msg
        return
    assert shape_ok and cell is None, f"an invalid map accepted:\n{text}"
    env = maze_env()
    try:
        td = TensorDict({"layout": env.layouts_from_maps(text)}, [1])
        env.reset(td.set("task", torch.zeros(1, dtype=torch.long)))
    except ValueError as e:  # a board or door count past the env's padding, a goal off the board
        assert re.search(r"does not fit|max_doors|off the", str(e)), str(e)
        return
    lay = env.layout()[0]
    assert lay["rooms"].tolist() == layout["rooms"].tolist()
    assert lay["agent_pos"].tolist() == layout["agent_pos"].tolist()
    doors = {tuple(d): tuple(k) for d, k in zip(lay["doors"].tolist(), lay["keys"].tolist())}
    doors.pop((-1, -1), None)
    want = {tuple(d): tuple(k) for d, k in zip(layout["doors"].tolist(), layout["keys"].tolist())}
    assert doors == want, "doors and keys differ after the reset"
    back = parse_maze_map("\n".join(env.render_text(0).split("\n")[:-1]))
    for k in ("rooms", "agent_pos", "doors", "keys"):
        assert sorted(back[k].tolist()) == sorted(layout[k].tolist()), f"render_text: {k}"

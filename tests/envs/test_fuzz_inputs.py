"""Fuzzing the boundaries: actions, text maps and data files.

The property at each boundary: the input is either refused with a ``ValueError``/``TypeError``
(for data files also ``FileNotFoundError``) whose message names the bad part, or accepted with
a valid result; never another exception, and never a silently accepted invalid action (a
refused action leaves the env's state as it was; an accepted one acts as its exact integer or
float value). Every test counts the inputs it tried; ``pytest -s`` prints the counts.
"""

from __future__ import annotations

import collections
import copy
import functools
import math
import re
import tempfile
from pathlib import Path

import pytest
import torch
import yaml
from hypothesis import given
from hypothesis import strategies as st
from strategies import craft_layout, maze_board, maze_layout
from tensordict import TensorDict
from torchrl_sketch.envs import (
    CliffEnv,
    CraftEnv,
    MazeEnv,
    load_cliff_rules,
    load_craft_rules,
    load_maze_rules,
)
from torchrl_sketch.envs.craft.maps import parse_craft_map
from torchrl_sketch.envs.craft.rules import AGENT_GLYPHS, EMPTY_GLYPH, SIZE
from torchrl_sketch.envs.maze.maps import parse_maze_map
from torchrl_sketch.envs.maze.rules import ROOM
from torchrl_sketch.envs.rules import default_rules_path

from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv

B = 3
TRIED: collections.Counter = collections.Counter()


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    yield
    print("\nfuzz inputs tried:", dict(sorted(TRIED.items())))


# ---------------------------------------------------------------------------- actions
MAKERS = {
    "craft-torch": lambda: CraftEnv(batch_size=[B], seed=0, backend="torch"),
    "craft-numba": lambda: CraftEnv(batch_size=[B], seed=0, backend="numba"),
    "maze": lambda: MazeEnv(batch_size=[B], seed=0),
    "cliff": lambda: CliffEnv(batch_size=[B], seed=0, n_threads=1),
    "sketch-craft": lambda: SketchEnv(CraftEnv(batch_size=[B], seed=0), max_subtask_steps=2),
    "sketch-maze": lambda: SketchEnv(MazeEnv(batch_size=[B], seed=0)),
    "sketch-cliff": lambda: ContinuousSketchEnv(CliffEnv(batch_size=[B], seed=0, n_threads=1)),
}
DTYPES = [
    torch.bool, torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64, torch.float16,
    torch.bfloat16, torch.float32, torch.float64, torch.complex64, torch.complex128,
]  # fmt: skip
SPECIAL = [math.nan, math.inf, -math.inf, 0.5, -0.0, 1e30, -1e-30]


@functools.cache
def prepared(name: str):
    """The env and its state after a reset and one step (every fuzzed step starts there)."""
    env = MAKERS[name]()
    td = env.reset()
    td.update(env.full_action_spec.zero())
    env.step(td)
    return env, env.runtime_state()


@st.composite
def tensors(draw, tail: tuple[int, ...], lo: int, hi: int) -> torch.Tensor:
    """A tensor of batch ``B`` (its leading dimension, as a TensorDict entry needs) of any
    dtype, with ``tail`` or another trailing shape, holding in-range values, values just out
    of range, fractions, NaN and infinities, or anything the dtype holds."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = (B, *draw(st.one_of(st.just(tail), st.lists(st.integers(0, 9), max_size=2))))
    near = st.integers(lo - 2, hi + 2)
    if dtype == torch.bool:
        values = st.booleans()
    elif dtype.is_floating_point:
        values = st.one_of(near.map(float), st.sampled_from(SPECIAL), st.floats())
    elif dtype.is_complex:
        values = st.one_of(near.map(complex), st.complex_numbers())
    else:
        info = torch.iinfo(dtype)
        values = st.one_of(
            near.filter(lambda v: info.min <= v <= info.max), st.integers(info.min, info.max)
        )
    flat = draw(st.lists(values, min_size=math.prod(shape), max_size=math.prod(shape)))
    wide = (
        torch.float64
        if dtype.is_floating_point
        else torch.complex128
        if dtype.is_complex
        else dtype
    )
    return torch.tensor(flat, dtype=wide).to(dtype).reshape(shape)


def bad_parts(a: torch.Tensor, n: int | None) -> list[list[str]]:
    """What is wrong with action ``a`` (``n`` actions, or ``None``: 8 torques per row), each as
    the strings of which a message must hold all to name it; ``[]``: a valid action."""
    per_row = 1 if n is not None else 8
    if a.numel() != B * per_row:
        return [[str(tuple(a.shape))]]
    parts = []
    if a.dtype == torch.bool or a.is_complex():
        return [[str(a.dtype)]]
    v = a.reshape(B, per_row)
    bad = ~torch.isfinite(v) if v.is_floating_point() else torch.zeros_like(v, dtype=torch.bool)
    if n is not None:
        if v.is_floating_point():
            bad |= v != v.round()
        for r in bad.any(1).nonzero().flatten().tolist():
            parts.append([f"row {r}", f"{v[r, 0].item():g}"])
        if not parts:
            out = (v < 0) | (v >= n)
            for r in out.any(1).nonzero().flatten().tolist():
                parts.append([f"row {r}", str(int(v[r, 0].item()))])
    else:
        for r, c in bad.nonzero().tolist():
            parts.append([f"row {r}", str(v[r, c].item())])
    return parts


def step_from_start(name: str, inputs: dict):
    env, start = prepared(name)
    td = env.reset(restore=start)
    td.update(inputs)
    return env, start, env.step(td)


def assert_state_is(env, state: dict, where: str) -> None:
    now = env.runtime_state()
    for k, v in state.items():
        assert torch.equal(now[k], v), f"{where}: a refused action changed {k!r}"


def check_action(name: str, key: str, value: torch.Tensor, n: int | None, canonical) -> None:
    """Steps ``name`` from its start with ``value`` at ``key`` (the other action entries
    valid): a refusal names a bad part and leaves the state, an acceptance equals the step
    with ``canonical(value)``."""
    env, start = prepared(name)
    others = {k: v for k, v in env.full_action_spec.zero().items() if k != key}
    parts = bad_parts(value, n)
    try:
        _, _, out = step_from_start(name, {**others, key: value})
    except (ValueError, TypeError) as e:
        msg = str(e)
        assert parts, f"{name}: a valid {key} {value.dtype} {tuple(value.shape)} refused: {msg}"
        assert key in msg, f"{name}: the message does not name {key!r}: {msg}"
        assert any(all(s in msg for s in p) for p in parts), (
            f"{name}: {msg!r} names none of {parts}"
        )
        assert_state_is(env, start, name)
        return
    assert not parts, f"{name}: the invalid {key} {value.tolist()} ({value.dtype}) was accepted"
    _, _, want = step_from_start(name, {**others, key: canonical(value)})
    for k in want["next"].keys(True, True):
        assert torch.equal(out["next", k], want["next", k]), (
            f"{name}: {key} acted differently ({k})"
        )


DISCRETE = [
    ("craft-torch", 5),
    ("craft-numba", 5),
    ("maze", 5),
    ("sketch-craft", 6),
    ("sketch-maze", 6),
]


@pytest.mark.parametrize("name, n", DISCRETE, ids=[d[0] for d in DISCRETE])
@given(data=st.data())
def test_fuzzed_discrete_actions(name, n, data):
    value = data.draw(tensors((), 0, n - 1))
    TRIED[f"actions/{name}"] += 1
    check_action(name, "action", value, n, lambda v: v.reshape(B).long())


@pytest.mark.parametrize("name", ["cliff", "sketch-cliff"])
@given(data=st.data())
def test_fuzzed_torques(name, data):
    value = data.draw(tensors((8,), -3, 3))
    TRIED[f"torques/{name}"] += 1
    check_action(name, "action", value, None, lambda v: v.reshape(B, 8).double())


@given(value=tensors((), 0, 1))
def test_fuzzed_stop_flags(value):
    TRIED["stop/sketch-cliff"] += 1
    if value.numel() != B:
        parts = [[str(tuple(value.shape))]]
    else:
        v = value.reshape(B)
        bad = ((v != 0) & (v != 1)).nonzero().flatten().tolist()
        parts = [[f"row {r}"] for r in bad]
    env, start = prepared("sketch-cliff")
    try:
        _, _, out = step_from_start("sketch-cliff", {"action": torch.zeros(B, 8), "stop": value})
    except (ValueError, TypeError) as e:
        assert parts, f"valid stop flags {value.tolist()} refused: {e}"
        assert "stop" in str(e) and any(all(s in str(e) for s in p) for p in parts), str(e)
        assert_state_is(env, start, "stop")
        return
    assert not parts, f"invalid stop flags {value.tolist()} ({value.dtype}) accepted"
    stop = (value.reshape(B) != 0).long()
    _, _, want = step_from_start("sketch-cliff", {"action": torch.zeros(B, 8), "stop": stop})
    assert torch.equal(out["next", "sketch_step"], want["next", "sketch_step"])
    assert torch.equal(out["next", "observation"], want["next", "observation"])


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


# ---------------------------------------------------------------------------- data files
LOADERS = {"craft": load_craft_rules, "maze": load_maze_rules, "cliff": load_cliff_rules}
TEXTS = {name: default_rules_path(name).read_text() for name in LOADERS}
DATA = {name: yaml.safe_load(text) for name, text in TEXTS.items()}
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6),
    st.sampled_from(["wood", "north", "L", "LL", "plank", "left", "boundary", "get_wood"]),
)  # fmt: skip
values = st.recursive(
    scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
    max_leaves=6,
)  # fmt: skip


@st.composite
def mutated(draw, data):
    """``data`` with 1-3 edits at random depths: an entry dropped, a key renamed, a value
    replaced by a random one (any type), an entry added."""
    data = copy.deepcopy(data)
    for _ in range(draw(st.integers(1, 3))):
        node = data
        while draw(st.booleans()):
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            children = [k for k in keys if isinstance(node[k], (dict, list)) and node[k]]
            if not children:
                break
            node = node[draw(st.sampled_from(children))]
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        op = draw(st.sampled_from(["drop", "rename", "replace", "replace", "add"]))
        if not keys or op == "add":
            if isinstance(node, dict):
                node[draw(st.text(max_size=6))] = draw(values)
            else:
                node.append(draw(values))
            continue
        key = draw(st.sampled_from(keys))
        if op == "drop":
            del node[key]
        elif op == "rename" and isinstance(node, dict):
            new = draw(st.one_of(st.text(max_size=6), st.just(f"{key}s"), st.just(str(key)[:-1])))
            node[new] = node.pop(key)
        else:
            node[key] = draw(values)
    return data


def broken(text: str) -> st.SearchStrategy[bytes]:
    """``text`` with 1-4 edits: YAML punctuation, any character or any byte inserted, a
    slice deleted."""
    punct = st.sampled_from(list(":-[]{}#&*!|>'\"%@`,?\t\n ") + ["\n  - ", ": [", "!!python/"])

    @st.composite
    def edit(draw):
        raw = text.encode()
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(raw)))
            op = draw(st.sampled_from(["punct", "char", "byte", "delete"]))
            if op == "punct":
                raw = raw[:i] + draw(punct).encode() + raw[i:]
            elif op == "char":
                raw = raw[:i] + draw(st.characters(exclude_categories=["Cs"])).encode() + raw[i:]
            elif op == "byte":
                raw = raw[:i] + draw(st.binary(min_size=1, max_size=2)) + raw[i:]
            else:
                raw = raw[:i] + raw[i + draw(st.integers(1, 40)) :]
        return raw

    return edit()


def usable(name: str, rules) -> None:
    """A world built from accepted rules resets and steps (where its size stays small)."""
    if name == "craft":
        env = CraftEnv(batch_size=[2], rules=rules, seed=0)
    elif name == "maze":
        if max(rules.board_rooms()) > 7:  # huge boards build huge tables: not stepped here
            TRIED["data/maze: large boards, not built"] += 1
            return
        env = MazeEnv(batch_size=[2], rules=rules, seed=0)
    else:
        if rules.max_tiles > 40 or not 0.1 <= rules.tile_size <= 100:
            TRIED["data/cliff: extreme paths or tiles, not built"] += 1
            return
        env = CliffEnv(batch_size=[2], rules=rules, seed=0, n_threads=1)
    td = env.reset()
    td.update(env.full_action_spec.zero())
    env.step(td)
    TRIED[f"data/{name}: accepted and stepped"] += 1


def check_load(name: str, source, label: str) -> None:
    try:
        rules = LOADERS[name](source)
    except (ValueError, TypeError, FileNotFoundError) as e:
        assert label in str(e), f"{type(e).__name__} {str(e)!r} does not name {label!r}"
        return
    usable(name, rules)


@pytest.mark.parametrize("name", list(LOADERS))
@given(data=st.data())
def test_fuzzed_rule_mappings(name, data):
    """Mutated data passed as a mapping: errors name ``<dict>``."""
    mapping = data.draw(st.one_of(mutated(DATA[name]), values))
    TRIED[f"data/{name}: mapping"] += 1
    if isinstance(mapping, dict) or mapping is None:
        check_load(name, mapping, "<dict>")
    elif isinstance(mapping, str):  # a path: no such file (or not a rules file)
        check_load(name, mapping, repr(str(Path(mapping))))
    else:  # neither a mapping nor a path: a TypeError naming the type
        check_load(name, mapping, type(mapping).__name__)


@pytest.mark.parametrize("name", list(LOADERS))
@given(data=st.data())
def test_fuzzed_rule_files(name, data):
    """Mutated data written as YAML, and broken YAML text or bytes: errors name the file."""
    raw = data.draw(
        st.one_of(
            mutated(DATA[name]).map(lambda d: yaml.safe_dump(d).encode()), broken(TEXTS[name])
        )
    )
    TRIED[f"data/{name}: file"] += 1
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.yaml"
        path.write_bytes(raw)
        check_load(name, path, str(path))


@pytest.mark.parametrize("name", list(LOADERS))
def test_a_missing_rules_file_is_named(name, tmp_path):
    path = tmp_path / "nowhere" / f"{name}.yaml"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        LOADERS[name](path)

"""Hypothesis strategies and checks shared by the property and fuzz tests.

Strategies: layouts of the crafting world (layout arrays, the reset input ``"layout"``), boards
of the maze world (:class:`~torchrl_sketch.envs.reference.maze.ScalarMaze`, turned into layout
arrays by :func:`maze_layout`), action sequences, partial-reset masks and sketch tables.
Checks: the rows of a world's :meth:`runtime_state` and of a TensorDict, compared row by row.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from hypothesis import strategies as st
from tensordict import TensorDict, TensorDictBase
from torchrl_sketch.envs.craft.rules import SIZE, CraftRules
from torchrl_sketch.envs.reference.maze import ROOM, ScalarMaze

# entries of runtime_state() that are not per row (the generator, the task distribution)
GLOBAL_STATE = ("rng", "task_probs", "world.rng", "world.task_probs")


# ---------------------------------------------------------------------------- crafting world
@st.composite
def craft_layout(draw, rules: CraftRules, max_count: int = 3) -> dict[str, torch.Tensor]:
    """One crafting layout: boundary border, a random interior (every kind, crafted items
    included, workshops, obstacles and raw materials more often), a random inventory."""
    K = rules.n_kinds
    common = [rules.kind(k) for k in (*rules.workshops, *rules.obstacles, *rules.grabbable)]
    cell = st.sampled_from([-1, -1, -1, -1, *range(K), *common])
    interior = draw(st.lists(cell, min_size=(SIZE - 2) ** 2, max_size=(SIZE - 2) ** 2))
    grid = torch.full((SIZE, SIZE), rules.kind(rules.boundary), dtype=torch.long)
    grid[1:-1, 1:-1] = torch.tensor(interior).view(SIZE - 2, SIZE - 2)
    x, y = draw(st.integers(1, SIZE - 2)), draw(st.integers(1, SIZE - 2))
    grid[x, y] = -1
    counts = st.sampled_from([0, 0, *range(max_count + 1)])
    inventory = draw(st.lists(counts, min_size=K, max_size=K))
    return {
        "grid": grid,
        "agent_pos": torch.tensor([x, y]),
        "agent_dir": torch.tensor(draw(st.integers(0, 3))),
        "inventory": torch.tensor(inventory, dtype=torch.float32),
    }


def craft_layouts(rules: CraftRules, n: int) -> st.SearchStrategy[TensorDict]:
    """Layout arrays of ``n`` rows (a TensorDict of batch ``[n]``)."""
    return st.lists(craft_layout(rules), min_size=n, max_size=n).map(
        lambda rows: TensorDict({k: torch.stack([r[k] for r in rows]) for k in rows[0]}, [n])
    )


# ---------------------------------------------------------------------------- maze world
@st.composite
def maze_board(draw, max_rooms: tuple[int, int] = (3, 3), max_doors: int = 7) -> ScalarMaze:
    """A random maze board: doors anywhere on the inner walls, some locked with their key
    anywhere inside a room, the agent on any floor cell (a key's included) or open door."""
    rx, ry = draw(st.integers(1, max_rooms[0])), draw(st.integers(1, max_rooms[1]))
    walls = [
        (x, y)
        for x in range(1, ROOM * rx)
        for y in range(1, ROOM * ry)
        if (x % ROOM == 0) != (y % ROOM == 0)
    ]
    doors = []
    if walls:
        doors = draw(st.lists(st.sampled_from(walls), unique=True, max_size=max_doors))
    floor = [(x, y) for x in range(ROOM * rx) for y in range(ROOM * ry) if x % ROOM and y % ROOM]
    keys: dict[tuple[int, int], tuple[int, int]] = {}
    for door in doors:
        if draw(st.booleans()):
            keys[draw(st.sampled_from([c for c in floor if c not in keys]))] = door
    locked = set(keys.values())
    agent = draw(st.sampled_from(floor + [d for d in doors if d not in locked]))
    goal = (draw(st.integers(0, rx - 1)), draw(st.integers(0, ry - 1)))
    return ScalarMaze((rx, ry), agent, goal, doors, keys)


def maze_layout(boards: Sequence[ScalarMaze], max_doors: int) -> TensorDict:
    """Layout arrays of ``boards`` (door slots padded to ``max_doors``)."""

    def row(board: ScalarMaze) -> dict[str, torch.Tensor]:
        doors = sorted(board.doors)
        key_of = {d: k for k, d in board.keys.items()}
        pad = [(-1, -1)] * (max_doors - len(doors))
        return {
            "rooms": torch.tensor(board.rooms),
            "agent_pos": torch.tensor(board.agent),
            "goal_room": torch.tensor(board.goal_room),
            "doors": torch.tensor(doors + pad).reshape(max_doors, 2),
            "keys": torch.tensor([key_of.get(d, (-1, -1)) for d in doors] + pad).reshape(
                max_doors, 2
            ),
        }

    rows = [row(b) for b in boards]
    return TensorDict({k: torch.stack([r[k] for r in rows]) for k in rows[0]}, [len(rows)])


def maze_layouts(n: int, max_doors: int = 7) -> st.SearchStrategy[TensorDict]:
    return st.lists(maze_board(max_doors=max_doors), min_size=n, max_size=n).map(
        lambda boards: maze_layout(boards, max_doors)
    )


# ---------------------------------------------------------------------------- actions, resets
def action_sequences(
    n: int, actions: Sequence[int], max_len: int = 30, min_len: int = 1
) -> st.SearchStrategy[list[list[int]]]:
    """``(T, n)`` discrete actions, each drawn from ``actions`` (repeat an entry to favour it)."""
    row = st.lists(st.sampled_from(list(actions)), min_size=n, max_size=n)
    return st.lists(row, min_size=min_len, max_size=max_len)


def masks(n: int) -> st.SearchStrategy[torch.Tensor]:
    """A partial-reset mask: bool ``(n,)`` (may be empty or full)."""
    return st.lists(st.booleans(), min_size=n, max_size=n).map(torch.tensor)


@st.composite
def sketch_tables(draw, task_names: Sequence[str], symbols: Sequence[str], max_len: int = 4):
    """A sketch table over a non-empty subset of the world's tasks (random sketches)."""
    names = draw(st.lists(st.sampled_from(list(task_names)), unique=True, min_size=1))
    sym = st.sampled_from(list(symbols))
    return {name: draw(st.lists(sym, min_size=1, max_size=max_len)) for name in names}


# ---------------------------------------------------------------------------- checks
def per_row_state(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The per-row entries of a ``runtime_state()`` (everything but the generator and the
    task distribution)."""
    return {k: v for k, v in state.items() if k not in GLOBAL_STATE}


def assert_rows_equal(a: dict, b: dict, rows: torch.Tensor, where: str = "") -> None:
    """Every tensor of ``a`` equals ``b``'s at ``rows`` (runtime states or TensorDicts)."""
    keys = a.keys(True, True) if isinstance(a, TensorDictBase) else a.keys()
    for key in keys:
        x, y = a[key][rows], b[key][rows]
        if not torch.equal(x, y):
            bad = (x != y).reshape(len(x), -1).any(1).nonzero().flatten()
            raise AssertionError(f"{where}: {key!r} differs at rows {rows[bad].tolist()}")


def assert_same_data(a: TensorDictBase, b: TensorDictBase, where: str = "") -> None:
    """Two TensorDicts hold the same keys and equal tensors (bit for bit, NaN included)."""
    ka, kb = set(a.keys(True, True)), set(b.keys(True, True))
    assert ka == kb, f"{where}: keys differ: {sorted(map(str, ka ^ kb))}"
    for key in ka:
        x, y = a[key], b[key]
        assert x.dtype == y.dtype and x.shape == y.shape, f"{where}: {key!r}"
        same = torch.equal(x, y) or (
            x.is_floating_point()
            and torch.equal(x.isnan(), y.isnan())
            and torch.equal(x.nan_to_num(), y.nan_to_num())
        )
        assert same, f"{where}: {key!r} differs"

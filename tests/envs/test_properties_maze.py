"""Properties of the maze world under hypothesis-drawn boards, tasks, actions and resets.

Boards: doors anywhere on the inner walls, locked ones with their key anywhere in a room, the
agent on any floor cell or open door (``strategies.maze_board``). Each property is its own test:
partial and automatic resets leave the other rows alone; the agent never stands in a wall or a
locked door, and a door unlocks only by USE on its key; the same seed gives the same data; every
row equals the scalar reference world (the helpers of ``test_maze_diff``).
"""

from __future__ import annotations

import torch
from hypothesis import given
from hypothesis import strategies as st
from strategies import (
    action_sequences,
    assert_rows_equal,
    assert_same_data,
    masks,
    maze_board,
    maze_layout,
    maze_layouts,
    per_row_state,
)
from tensordict import TensorDict
from test_maze_diff import MAX_DOORS, assert_obs, same_board, scalar_from
from torchrl_sketch.envs import MazeEnv
from torchrl_sketch.envs.maze.rules import ROOM, USE

B = 4
N_TASKS = 10
ACTIONS = [0, 1, 2, 3, USE]
tasks = st.lists(st.integers(0, N_TASKS - 1), min_size=B, max_size=B).map(torch.tensor)
boards = st.lists(maze_board(max_doors=MAX_DOORS), min_size=B, max_size=B)


def make(seed: int = 0, max_steps: int = 100) -> MazeEnv:
    return MazeEnv(batch_size=[B], seed=seed, max_steps=max_steps, max_doors=MAX_DOORS)


ENV = make()  # building the tables takes a while: one env, reset from explicit layouts


def reset_with(env: MazeEnv, layout: TensorDict, task: torch.Tensor, seed: int = 0) -> TensorDict:
    env.set_seed(seed)  # the shared env starts every example from the same generator state
    return env.reset(TensorDict({"layout": layout, "task": task}, batch_size=[B]))


def step(env: MazeEnv, td: TensorDict, action: list[int]) -> tuple[TensorDict, TensorDict]:
    td["action"] = torch.tensor(action)
    out = env.step(td)
    return out, env.step_mdp(out)


@given(
    layout=maze_layouts(B, MAX_DOORS),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=12),
    mask=masks(B),
    new_layout=st.one_of(st.none(), maze_layouts(B, MAX_DOORS)),
)
def test_a_partial_reset_leaves_the_other_rows_untouched(layout, task, actions, mask, new_layout):
    env = ENV
    td = reset_with(env, layout, task)
    for a in actions:
        _, td = step(env, td, a)
    before, obs = per_row_state(env.runtime_state()), td.clone()
    reset_in = td.clone().set("_reset", mask[:, None])
    if new_layout is not None:  # the reset rows start from explicit layouts, else generated
        reset_in["layout"] = new_layout
    after = env.reset(reset_in)
    keep = (~mask).nonzero().squeeze(-1)
    assert_rows_equal(before, per_row_state(env.runtime_state()), keep, "runtime state")
    assert_rows_equal(obs.select("observation", "task"), after, keep, "observation")
    assert (env.steps[mask] == 0).all()


@given(
    layout=maze_layouts(B, MAX_DOORS),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=12),
    max_steps=st.integers(1, 5),
    seed=st.integers(0, 2**16),
)
def test_automatic_resets_leave_the_running_rows_untouched(layout, task, actions, max_steps, seed):
    """``step_and_maybe_reset`` against a twin that only steps (the same env, restored to the
    state before the step): the rows that are not done hold the twin's state and observation."""
    env = ENV
    env.max_steps = max_steps
    try:
        td = reset_with(env, layout, task, seed)
        for t, a in enumerate(actions):
            td["action"] = torch.tensor(a)
            start = env.runtime_state()
            twin_out = env.step(td.clone())
            twin_state = per_row_state(env.runtime_state())
            env.reset(restore=start)
            out, td = env.step_and_maybe_reset(td)
            done = out["next", "done"].squeeze(-1)
            assert_same_data(out["next"], twin_out["next"], f"step {t}")
            keep = (~done).nonzero().squeeze(-1)
            state = per_row_state(env.runtime_state())
            assert_rows_equal(twin_state, state, keep, f"step {t} state")
            assert_rows_equal(twin_out["next"].select("observation", "task"), td, keep, f"{t}")
            assert (env.steps[done] == 0).all()
    finally:
        env.max_steps = 100


@given(
    layout=maze_layouts(B, MAX_DOORS),
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=40),
)
def test_the_agent_never_stands_in_a_wall_or_a_locked_door(layout, task, actions):
    """After every step the agent is inside its board, on a floor cell or an open door; a
    door unlocks only when USE picks up its key where the agent stands, and never locks."""
    env = ENV
    td = reset_with(env, layout, task)
    for t, a in enumerate(actions):
        lay = env.layout()
        _, td = step(env, td, a)
        new = env.layout()
        for i in range(B):
            where = f"step {t} row {i} action {a[i]}"
            x, y = new["agent_pos"][i].tolist()
            rx, ry = new["rooms"][i].tolist()
            assert 0 < x < ROOM * rx and 0 < y < ROOM * ry, f"{where}: off the board at {(x, y)}"
            doors, keys = new["doors"][i].tolist(), new["keys"][i].tolist()
            if x % ROOM == 0 or y % ROOM == 0:
                assert [x, y] in doors, f"{where}: in a wall at {(x, y)}"
                j = doors.index([x, y])
                assert keys[j] == [-1, -1], f"{where}: in the locked door at {(x, y)}"
            old_keys = lay["keys"][i].tolist()
            assert doors == lay["doors"][i].tolist(), f"{where}: doors moved"
            for j, (k0, k1) in enumerate(zip(old_keys, keys)):
                if k0 != k1:  # unlocked: by USE on the key's cell
                    assert k1 == [-1, -1] and a[i] == USE, f"{where}: door {j} {k0} -> {k1}"
                    assert lay["agent_pos"][i].tolist() == k0, f"{where}: key taken from afar"


@given(
    seed=st.integers(0, 2**31 - 1),
    actions=action_sequences(B, ACTIONS, max_len=25),
    max_steps=st.integers(1, 10),
)
def test_the_same_seed_gives_the_same_data(seed, actions, max_steps):
    """Generated boards, automatic resets (goal and time limit): two runs, equal bit for bit."""

    def run() -> list[TensorDict]:
        env = ENV
        env.max_steps = max_steps
        env.set_seed(seed)
        td, outs = env.reset(), []
        for a in actions:
            td["action"] = torch.tensor(a)
            out, td = env.step_and_maybe_reset(td)
            outs.append(out.clone())
        outs.append(TensorDict(per_row_state(env.runtime_state()), []))
        env.max_steps = 100
        return outs

    for t, (x, y) in enumerate(zip(run(), run())):
        assert_same_data(x, y, f"step {t}")


@given(
    boards=boards,
    task=tasks,
    actions=action_sequences(B, ACTIONS, max_len=30),
    max_steps=st.integers(1, 30),
    resets=st.lists(boards, max_size=3),
)
def test_every_row_equals_the_scalar_reference(boards, task, actions, max_steps, resets):
    """Rows step as :class:`ScalarMaze` does; done rows restart from the next drawn boards
    (or generated ones once those run out) through ``step_and_maybe_reset``."""
    env = ENV
    env.max_steps = max_steps
    try:
        td = reset_with(env, maze_layout(boards, MAX_DOORS), task)
        refs = [scalar_from(env, i) for i in range(B)]
        for i in range(B):
            assert same_board(refs[i], boards[i]), f"row {i}: the layout did not load"
            assert_obs(td["observation"][i], refs[i], f"reset row {i}")
        for t, a in enumerate(actions):
            td["action"] = torch.tensor(a)
            td = td.exclude("layout")
            if resets:
                td["layout"] = maze_layout(resets.pop(), MAX_DOORS)
            out, td = env.step_and_maybe_reset(td)
            nxt = out["next"]
            lay = env.layout()
            for i in range(B):
                _, reward, terminated, truncated = refs[i].step(a[i])
                where = f"step {t} row {i} action {a[i]}"
                assert_obs(nxt["observation"][i], refs[i], where)
                assert float(nxt["reward"][i]) == reward, where
                assert bool(nxt["terminated"][i]) == terminated, where
                assert bool(nxt["truncated"][i]) == (truncated and not terminated), where
                if terminated or truncated:
                    refs[i] = scalar_from(env, i, lay)
                    assert_obs(td["observation"][i], refs[i], f"{where}: reset")
                else:
                    assert same_board(scalar_from(env, i, lay), refs[i]), where
    finally:
        env.max_steps = 100

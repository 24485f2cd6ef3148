"""Properties of the sketch layers (:class:`SketchEnv` over the crafting world and the maze,
:class:`ContinuousSketchEnv` over the cliff) under hypothesis-drawn sketch tables, subtask caps,
time limits, reward modes, starts and actions (STOP often).

Each property is its own test: the pointer moves only by STOP (chosen or forced), by one, never
past the sketch; ``done`` exactly when the goal, the time limit or the sketch's end says;
``force_stop`` exactly at the subtask cap; a STOP step leaves the world untouched; the same seed
gives the same data; a partial reset leaves the other rows alone.
"""

from __future__ import annotations

import functools

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from strategies import (
    action_sequences,
    assert_rows_equal,
    assert_same_data,
    craft_layouts,
    masks,
    maze_layouts,
    per_row_state,
    sketch_tables,
)
from tensordict import TensorDict
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv

from torchrl_sketch.sketch import REWARD_MODES, ContinuousSketchEnv, SketchEnv

B = 4
KINDS = pytest.mark.parametrize("kind", ["craft", "maze", "cliff"])
STOP = 5  # the discrete worlds' 5 actions, then STOP
# the world state a STOP may change: the cliff's buffer of the last step's reward terms
NOT_STATE = ("step_reward",)


@functools.cache
def world_of(kind: str):
    """One world per kind (the maze's tables take a while to build); every example starts it
    from a full reset and a fixed generator seed."""
    if kind == "craft":
        return CraftEnv(batch_size=[B], seed=0)
    if kind == "maze":
        return MazeEnv(batch_size=[B], seed=0)
    return CliffEnv(batch_size=[B], seed=0, n_threads=1)


@st.composite
def setups(draw, kind: str, max_len: int = 15):
    """A sketch layer over the world of ``kind``, its reset input and its step inputs."""
    world = world_of(kind)
    rules = world.rules
    table = draw(sketch_tables([t.name for t in rules.tasks], rules.symbols))
    cls = ContinuousSketchEnv if kind == "cliff" else SketchEnv
    kwargs = dict(
        max_subtask_steps=draw(st.integers(1, 6)),
        max_steps=draw(st.integers(1, 15)),
        reward_on=draw(st.sampled_from(REWARD_MODES)),
    )
    seed = draw(st.integers(0, 2**16))
    task = draw(st.lists(st.integers(0, len(table) - 1), min_size=B, max_size=B))
    reset = TensorDict({"task": torch.tensor(task)}, [B])
    if kind == "craft":
        reset["layout"] = draw(craft_layouts(rules, B))
    elif kind == "maze":
        reset["layout"] = draw(maze_layouts(B, world.max_doors))
    if kind == "cliff":
        torques = st.lists(st.floats(-2, 2, width=32), min_size=8 * B, max_size=8 * B)
        flags = st.lists(st.sampled_from([0, 0, 1]), min_size=B, max_size=B)
        steps = draw(st.lists(st.tuples(torques, flags), min_size=1, max_size=max_len))
        inputs = [{"action": torch.tensor(a).view(B, 8), "stop": torch.tensor(s)} for a, s in steps]
    else:
        actions = draw(action_sequences(B, [0, 1, 2, 3, 4, STOP, STOP], max_len=max_len))
        inputs = [{"action": torch.tensor(a)} for a in actions]
    world.set_seed(seed)
    return cls(world, sketches=table, **kwargs), reset, inputs


def stopped(env, td: TensorDict) -> torch.Tensor:
    """The rows whose step in state ``td`` is a STOP (chosen, or forced by the cap)."""
    chosen = td["stop"] != 0 if "stop" in td.keys() else td["action"] == env.stop_action
    return chosen | td["force_stop"]


def run(env, reset: TensorDict, inputs: list[dict], check) -> None:
    """Steps ``env`` through ``inputs``, resetting the done rows (from generated starts) after
    each step; ``check(t, before, out, record)`` sees every step, ``record`` holding the world
    state before and after, its goal and failure after, and the steps since each row's reset."""
    td = env.reset(reset)
    check(-1, None, td, None)
    since = torch.zeros(B, dtype=torch.long)
    for t, inp in enumerate(inputs):
        td.update(inp)
        before = td.clone()
        world_before = per_row_state(env.world.runtime_state())
        out = env.step(td)
        since += 1
        record = {
            "world_before": world_before,
            "world_after": per_row_state(env.world.runtime_state()),
            "goal": env.world.goal(),
            "failed": env.world.failed(),
            "since": since.clone(),
        }
        check(t, before, out["next"], record)
        td = env.step_mdp(out).exclude("layout")
        done = out["next", "done"].squeeze(-1)
        if done.any():
            td = env.reset(td.set("_reset", done[:, None]))
            since[done] = 0
            check(t, None, td, None)


@KINDS
@given(data=st.data())
def test_the_pointer_moves_only_by_stop_by_one_and_never_past_the_sketch(kind, data):
    env, reset, inputs = data.draw(setups(kind))

    def check(t, before, nxt, record):
        length = env.sketch_len[nxt["task"]]
        step = nxt["sketch_step"]
        assert ((step >= 0) & (step <= length)).all(), f"step {t}: pointer {step.tolist()}"
        pointer = torch.minimum(step, length - 1)
        symbol = nxt["sketch"].gather(1, pointer[:, None]).squeeze(1)
        assert torch.equal(nxt["symbol"], symbol), f"step {t}: symbol"
        if before is None:  # a reset: the pointer of the reset rows is at the start
            return
        stop = stopped(env, before)
        moved = step - before["sketch_step"]
        assert torch.equal(moved, stop.long()), f"step {t}: moved {moved.tolist()}"
        sub = torch.where(stop, 0, before["subtask_steps"] + 1)
        assert torch.equal(nxt["subtask_steps"], sub), f"step {t}: subtask steps"

    run(env, reset, inputs, check)


@KINDS
@given(data=st.data())
def test_done_exactly_at_the_goal_the_time_limit_or_the_sketch_end(kind, data):
    env, reset, inputs = data.draw(setups(kind))

    def check(t, before, nxt, record):
        if before is None:
            assert not nxt["done"].any(), f"after reset {t}: done"
            return
        ended = nxt["sketch_step"] >= env.sketch_len[nxt["task"]]
        goal, failed = record["goal"], record["failed"]
        if env.reward_on == "goal":
            pay, terminated = goal, goal | ended
        else:
            pay, terminated = ended & goal, ended
        if kind == "cliff":
            terminated = terminated | failed
            assert torch.equal(nxt["success"], pay), f"step {t}: success"
        else:
            assert torch.equal(nxt["reward"].squeeze(-1), pay.float()), f"step {t}: reward"
        truncated = (record["since"] >= env.max_steps) & ~terminated
        where = f"step {t}: ended {ended.tolist()} goal {goal.tolist()}"
        assert torch.equal(nxt["terminated"].squeeze(-1), terminated), where
        assert torch.equal(nxt["truncated"].squeeze(-1), truncated), where
        assert torch.equal(nxt["done"].squeeze(-1), terminated | truncated), where

    run(env, reset, inputs, check)


@KINDS
@given(data=st.data())
def test_force_stop_exactly_at_the_subtask_cap(kind, data):
    env, reset, inputs = data.draw(setups(kind))

    def check(t, before, nxt, record):
        cap = nxt["subtask_steps"] >= env.max_subtask_steps
        assert torch.equal(nxt["force_stop"], cap), f"step {t}: {nxt['subtask_steps'].tolist()}"
        assert (nxt["subtask_steps"] <= env.max_subtask_steps).all()

    run(env, reset, inputs, check)


@KINDS
@given(data=st.data())
def test_a_stop_step_leaves_the_world_unchanged(kind, data):
    env, reset, inputs = data.draw(setups(kind))

    def check(t, before, nxt, record):
        if before is None:
            return
        rows = stopped(env, before).nonzero().squeeze(-1)
        w0, w1 = (
            {k: v for k, v in record[key].items() if k not in NOT_STATE}
            for key in ("world_before", "world_after")
        )
        assert_rows_equal(w0, w1, rows, f"step {t}: world state")
        assert_rows_equal(before.select("observation"), nxt, rows, f"step {t}: observation")

    run(env, reset, inputs, check)


@KINDS
@given(data=st.data(), seed=st.integers(0, 2**31 - 1))
def test_the_same_seed_gives_the_same_data(kind, data, seed):
    """Generated starts (no layouts), automatic resets: two runs, equal bit for bit."""
    env, _, inputs = data.draw(setups(kind))

    def once() -> list[TensorDict]:
        env.world.set_seed(seed)
        td, outs = env.reset(), []
        for inp in inputs:
            out, td = env.step_and_maybe_reset(td.update(inp))
            outs.append(out.clone())
        outs.append(TensorDict(per_row_state(env.runtime_state()), []))
        return outs

    for t, (x, y) in enumerate(zip(once(), once())):
        assert_same_data(x, y, f"step {t}")


@KINDS
@given(data=st.data(), mask=masks(B))
def test_a_partial_reset_leaves_the_other_rows_untouched(kind, data, mask):
    env, reset, inputs = data.draw(setups(kind))
    td = env.reset(reset)
    for inp in inputs:
        _, td = env.step_and_maybe_reset(td.update(inp))
    before, obs = per_row_state(env.runtime_state()), td.clone()
    after = env.reset(td.exclude("layout").set("_reset", mask[:, None]))
    keep = (~mask).nonzero().squeeze(-1)
    assert_rows_equal(before, per_row_state(env.runtime_state()), keep, "runtime state")
    assert_rows_equal(obs.exclude("action", "stop", "layout"), after, keep, "observation")
    assert (env.sketch_step[mask] == 0).all() and (env.subtask_steps[mask] == 0).all()

"""The sketch layer: STOP, the subtask cap, episode ends, reward modes, task distribution."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv

EMPTY_MAP = "\n".join(["#" * 10] + ["#" + "." * 8 + "#"] * 8 + ["#" * 10])
STOP = 5


def put(text, x, y, glyph):
    lines = text.split("\n")
    lines[9 - y] = lines[9 - y][:x] + glyph + lines[9 - y][x + 1 :]
    return "\n".join(lines)


# agent at (2, 2) facing down, wood above it, toolshed to its right
PLANK_MAP = put(put(put(EMPTY_MAP, 2, 2, "v"), 2, 3, "w"), 3, 2, "T")


def make(b=1, text=PLANK_MAP, task=0, **kw):
    world = CraftEnv(batch_size=[b], seed=0)
    env = SketchEnv(world, **kw)
    td = env.reset(
        TensorDict(
            {"layout": world.layouts_from_maps(text), "task": torch.full((b,), task)},
            batch_size=[b],
        )
    )
    return env, td


def act(env, td, a):
    td["action"] = torch.tensor([a] * env.batch_size[0])
    out = env.step(td)
    return out, env.step_mdp(out)


def test_observations_of_the_sketch():
    env, td = make()
    sym = env.symbols
    assert (
        td["sketch"][0].tolist()
        == [sym.index("get_wood"), sym.index("use_toolshed")] + [env.n_symbols] * 3
    )
    assert td["symbol"].item() == sym.index("get_wood")
    assert td["sketch_step"].item() == 0 and td["subtask_steps"].item() == 0
    assert env.action_spec.n == 6 and env.stop_action == STOP


def test_stop_advances_the_pointer_and_leaves_the_world():
    env, td = make()
    before = env.world.layout().clone()
    out, td = act(env, td, STOP)
    assert td["sketch_step"].item() == 1
    assert td["symbol"].item() == env.symbols.index("use_toolshed")
    assert all(torch.equal(before[k], env.world.layout()[k]) for k in before.keys())
    assert env.steps.item() == 1 and not out["next", "done"].item()
    # passing the last symbol ends the episode, without reward (goal not reached)
    out, td = act(env, td, STOP)
    assert out["next", "terminated"].item() and out["next", "reward"].item() == 0.0


def test_goal_mode_rewards_and_terminates_at_the_goal():
    env, td = make()
    for a in (1, 4):  # face the wood, grab it
        out, td = act(env, td, a)
        assert not out["next", "done"].item()
    assert td["subtask_steps"].item() == 2
    out, td = act(env, td, STOP)
    assert td["subtask_steps"].item() == 0 and td["sketch_step"].item() == 1
    for a in (3, 4):  # face the toolshed, use it: plank
        out, td = act(env, td, a)
    assert out["next", "reward"].item() == 1.0 and out["next", "terminated"].item()
    assert not out["next", "truncated"].item()


def test_sketch_end_mode_rewards_only_when_the_sketch_is_passed():
    env, td = make(reward_on="sketch_end")
    for a in (1, 4, STOP, 3, 4):
        out, td = act(env, td, a)
    assert out["next", "reward"].item() == 0.0 and not out["next", "done"].item()  # goal holds
    out, td = act(env, td, STOP)
    assert out["next", "reward"].item() == 1.0 and out["next", "terminated"].item()
    # a sketch passed without the goal gives nothing
    env, td = make(reward_on="sketch_end")
    for a in (STOP, STOP):
        out, td = act(env, td, a)
    assert out["next", "terminated"].item() and out["next", "reward"].item() == 0.0


def test_subtask_cap_forces_stop_and_marks_it():
    env, td = make(max_subtask_steps=3)
    for _ in range(3):
        assert not td["force_stop"].item()
        out, td = act(env, td, 2)  # walk left (into the wall eventually)
    assert td["force_stop"].item() and td["subtask_steps"].item() == 3
    before = env.world.layout().clone()
    out, td = act(env, td, 4)  # any action: replaced by STOP
    assert out["force_stop"].item()  # the transition is marked at its own state
    assert td["sketch_step"].item() == 1 and td["subtask_steps"].item() == 0
    assert all(torch.equal(before[k], env.world.layout()[k]) for k in before.keys())


def test_time_limit_truncates():
    env, td = make(max_steps=4, max_subtask_steps=15)
    for _ in range(4):
        out, td = act(env, td, 0)
    assert out["next", "truncated"].item() and not out["next", "terminated"].item()
    assert out["next", "done"].item()


def test_default_cap_is_15_and_time_limit_100():
    env = SketchEnv(CraftEnv(batch_size=[64], seed=0))
    assert env.max_subtask_steps == 15 and env.max_steps == 100
    env.task_probs = [0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0]  # get gem: 5 subtasks
    td = env.rollout(
        100,
        policy=lambda td: td.set("action", torch.zeros(64, dtype=torch.long)),
        break_when_any_done=False,
    )
    assert td["subtask_steps"].max() == 15
    assert (td["subtask_steps"] == 15).sum() == td["force_stop"].sum()
    # 5 subtasks of 15 moves + 1 forced STOP each: every episode ends at step 80, by the sketch
    done = td["next", "done"].squeeze(-1)
    assert done[:, 79].all() and not done[:, :79].any()
    assert td["next", "terminated"][:, 79].all()
    # with a cap of 30 the 100-step time limit comes first, reported as truncation
    env = SketchEnv(CraftEnv(batch_size=[8], seed=0), max_subtask_steps=30)
    env.task_probs = [0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0]
    td = env.rollout(
        100,
        policy=lambda td: td.set("action", torch.zeros(8, dtype=torch.long)),
        break_when_any_done=False,
    )
    assert td["next", "truncated"][:, 99].all() and not td["next", "done"][:, :99].any()


def test_task_distribution_can_change_between_batches():
    env = SketchEnv(CraftEnv(batch_size=[256], seed=0))
    env.task_probs = torch.tensor([0.0, 1.0] + [0.0] * 8)
    assert (env.reset()["task"] == 1).all()
    env.task_probs = [0.0] * 9 + [1.0]
    td = env.reset()
    assert (td["task"] == 9).all()
    env.task_probs = [0.5, 0.5] + [0.0] * 8
    counts = torch.bincount(env.reset()["task"], minlength=10)
    assert counts[:2].sum() == 256 and counts[0] > 80 and counts[1] > 80
    with pytest.raises(ValueError, match="one per task"):
        env.task_probs = [1.0, 0.0]
    with pytest.raises(ValueError, match="not a distribution"):
        env.task_probs = [-1.0] + [1.0] * 9


def test_subset_of_tasks_and_own_vocabulary():
    world = CraftEnv(batch_size=[8], seed=0)
    env = SketchEnv(
        world, sketches={"make bed": ["get_wood", "use_toolshed", "get_grass", "use_workbench"]}
    )
    td = env.reset()
    assert (td["task"] == 0).all() and (world.task == world.task_index("make bed")).all()
    check_env_specs(env)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sketches": {"make plank": ["get_wood", "fly"]}}, "unknown symbol 'fly'"),
        ({"sketches": {"make plank": []}}, "non-empty"),
        (
            {"sketches": {"make plank": ["get_wood"] * 6}, "max_sketch_len": 5},
            "longer than max_sketch_len=5",
        ),
        (
            {"sketches": [("make plank", ["get_wood"]), ("make plank", ["get_wood"])]},
            "duplicate task names",
        ),
        ({"sketches": {"make pizza": ["get_wood"]}}, "unknown task 'make pizza'"),
        ({"reward_on": "always"}, "reward_on='always'"),
        ({"symbols": ["a", "a"]}, "duplicate symbols"),
    ],
)
def test_bad_sketch_tables(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SketchEnv(CraftEnv(batch_size=[1]), **kwargs)


def test_composes_with_transforms_and_collector():
    env = TransformedEnv(SketchEnv(CraftEnv(batch_size=[16], seed=0)))
    env.append_transform(StepCounter())
    env.append_transform(RewardSum())
    check_env_specs(env)
    collector = Collector(env, None, frames_per_batch=16 * 50, total_frames=16 * 100)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2 and batches[0].shape == (16, 50)
    data = batches[1]
    assert (data["step_count"] <= 100).all()
    done = data["next", "done"].squeeze(-1)
    # after a done step, the next step starts a new episode
    assert (data["step_count"][:, 1:][done[:, :-1]] == 0).all()
    assert "episode_reward" in data["next"].keys()

"""The world contract (envs/base.py): its defaults, the step output and the shared helpers."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv, TaskWorld, step_output
from torchrl_sketch.envs.base import TaskDistribution, check_discrete_action


class Bare(TaskWorld):
    """A world that fills no hook: the base must say which one is missing."""

    def __init__(self) -> None:
        super().__init__(task_names=["a"], n_actions=2, batch_size=[3])


@pytest.mark.parametrize("world", [CraftEnv, MazeEnv])
def test_a_discrete_world_never_fails_and_pays_the_goal(world):
    env = world(batch_size=[8], seed=0)
    env.reset()
    failed = env.failed()
    assert failed.dtype == torch.bool and failed.shape == (8,) and not failed.any()
    goal = torch.tensor([True, False] * 4)
    reward = env.reward(goal, torch.ones(8, dtype=torch.bool))
    assert reward.dtype == torch.float32 and torch.equal(reward, goal.float())


def test_the_stand_alone_step_pays_reward_where_the_goal_holds():
    env = CraftEnv(batch_size=[64], seed=1)
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    paid = 0
    for _ in range(100):
        td["action"] = torch.randint(0, env.n_actions, (64,), generator=g)
        data, td = env.step_and_maybe_reset(td)
        nxt = data["next"]
        assert torch.equal(nxt["reward"], nxt["terminated"].float())
        assert torch.equal(nxt["done"], nxt["terminated"] | nxt["truncated"])
        assert not (nxt["terminated"] & nxt["truncated"]).any()
        paid += int(nxt["reward"].sum())
    assert paid > 0  # some goals reached by chance, or the check says nothing


def test_the_cliff_overrides_failure_and_reward():
    env = CliffEnv(batch_size=[2], seed=0, n_threads=1)
    env.reset()
    q = env.physics_state()["qpos"]
    q[0, 2] = -5.0  # row 0 below the tiles: fallen
    env.set_physics_state(q)
    assert env.failed().tolist() == [True, False]
    fall = env.reward(torch.zeros(2, dtype=torch.bool), env.failed())
    assert fall[0].item() == -env.reward_config.fall and fall[1].item() == 0.0


def test_the_hooks_name_the_class_that_lacks_them():
    env = Bare()
    rows = torch.arange(3)
    for call in (
        env.world_observation_specs,
        lambda: env.reset_rows(rows, rows * 0),
        lambda: env.advance(rows * 0),
        env.goal,
        env.observe,
    ):
        with pytest.raises(NotImplementedError, match="Bare does not define"):
            call()
    assert env.observe_with_spares() is None and env.spares_useful is False
    assert not env.failed().any()


def test_start_episodes_resets_the_rows_task_and_step_counters():
    env = MazeEnv(batch_size=[4], seed=0)
    env.reset()
    env.steps[:] = 7
    env.start_episodes(torch.tensor([1, 3]), torch.tensor([2, 5]))
    assert env.task[[1, 3]].tolist() == [2, 5] and env.steps.tolist() == [7, 0, 7, 0]


def test_step_output_builds_the_flags_once():
    obs = {"observation": torch.arange(6.0).reshape(3, 2)}
    out = step_output(
        obs, torch.tensor([1, 0, 2]), torch.tensor([True, False, False]),
        torch.tensor([False, True, False]).unsqueeze(-1), torch.Size([3]), "cpu",
    )  # fmt: skip
    assert isinstance(out, TensorDict) and out.batch_size == (3,)
    assert out["reward"].dtype == torch.float32 and out["reward"].shape == (3, 1)
    assert out["reward"].squeeze(-1).tolist() == [1.0, 0.0, 2.0]
    for key in ("done", "terminated", "truncated"):
        assert out[key].dtype == torch.bool and out[key].shape == (3, 1)
    assert out["done"].squeeze(-1).tolist() == [True, True, False]
    assert out["observation"] is obs["observation"]


def test_check_discrete_action_names_the_bad_value_and_the_range():
    assert check_discrete_action(torch.tensor([[0], [4]]), 5, torch.Size([2])).tolist() == [0, 4]
    assert check_discrete_action(torch.tensor([1, 2]), 5, torch.Size([2])).dtype == torch.long
    with pytest.raises(ValueError, match=r"action 5 is outside the action space: expected 0\.\.4"):
        check_discrete_action(torch.tensor([0, 5]), 5, torch.Size([2]))
    with pytest.raises(ValueError, match="action -1"):
        MazeEnv(batch_size=[2], seed=0).validate_action(torch.tensor([-1, 0]))


def test_the_task_distribution_is_shared_by_worlds_and_sketch_layers():
    from torchrl_sketch import SketchEnv

    env = CraftEnv(batch_size=[4], seed=0)
    sketch = SketchEnv(env)
    for holder in (env, sketch):
        assert isinstance(holder, TaskDistribution)
        n = len(holder.task_names)
        assert torch.allclose(holder.task_probs, torch.full((n,), 1.0 / n))
        holder.task_probs = [0.0] * (n - 1) + [2.0]
        assert holder.task_probs[-1].item() == 1.0
        assert holder.draw_tasks(5).tolist() == [n - 1] * 5
        with pytest.raises(ValueError, match="task_probs"):
            holder.task_probs = [1.0]


def test_a_row_can_draw_its_task_from_its_own_distribution():
    """``task_probs`` of shape ``(num_envs, n_tasks)``: each resetting row draws from its row
    (a population's blocks, each with its run's curriculum); a saved state restores it."""
    from torchrl_sketch import SketchEnv

    sketch = SketchEnv(CraftEnv(batch_size=[6], seed=0))
    n = len(sketch.task_names)
    rows = torch.zeros(6, n)
    rows[:3, 2] = 1.0
    rows[3:, 5] = 3.0  # weights, normalised per row
    sketch.task_probs = rows
    assert sketch.task_probs.shape == (6, n) and sketch.task_probs[3, 5].item() == 1.0
    for _ in range(3):
        assert sketch.reset()["task"].tolist() == [2, 2, 2, 5, 5, 5]
    mixed = torch.full((6, n), 1.0 / n)
    sketch.task_probs = mixed
    state = sketch.runtime_state()
    first = sketch.reset()["task"].clone()
    sketch.reset(restore=state)
    assert sketch.task_probs.shape == (6, n)
    assert torch.equal(sketch.reset()["task"], first)
    assert sketch.tasks_for(torch.tensor([1, 4]), None).shape == (2,)
    with pytest.raises(ValueError, match="one distribution per row"):
        sketch.draw_tasks(3)
    with pytest.raises(ValueError, match=r"task_probs of shape \(5, 10\)"):
        sketch.task_probs = torch.ones(5, n)
    bad = torch.ones(6, n)
    bad[4] = 0.0
    with pytest.raises(ValueError, match=r"task_probs\[4\]=\[0\.0"):
        sketch.task_probs = bad
    sketch.task_probs = [1.0] * n  # back to one distribution for every row
    assert sketch.task_probs.shape == (n,) and sketch.draw_tasks(2).shape == (2,)

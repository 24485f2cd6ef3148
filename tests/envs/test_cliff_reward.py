"""Cliff world (paper §4.2): the reward terms, termination, STOP, quitting and the centre line."""

from __future__ import annotations

import pytest
import torch
from cliff_helpers import reset_task, step, teleport
from tensordict import TensorDict
from torchrl_sketch.envs import CliffEnv, CliffReward

from torchrl_sketch.sketch import ContinuousSketchEnv


# ---------------------------------------------------------------------------------- reward
def test_progress_reward_is_the_change_of_the_path_coordinate():
    env = CliffEnv(batch_size=[1], seed=0)
    td = reset_task(env, env.task_index("path 1"), [3, 1, 1])  # east, 4 tiles
    teleport(env, (3.5, 0.3))  # tile (1, 0), 1/6 tile east of its centre
    assert env.tile_index.item() == 1
    assert env.progress.item() == pytest.approx(1 + 1 / 6)
    prev = env.progress.item()
    out, td = step(env, td)
    assert not out["next", "done"].item()
    assert out["next", "reward"].item() == pytest.approx(
        0.1 * (env.progress.item() - prev), abs=1e-6
    )
    off = td["observation"][0, 27:29]
    x = env.physics_state()["qpos"][0, 0].item() / env.tile_size
    assert off[0].item() == pytest.approx(x - 1, abs=1e-5)


def test_falling_terminates_with_the_penalty():
    world = CliffEnv(batch_size=[2], seed=0)
    env = ContinuousSketchEnv(world)
    td = env.reset()
    teleport(world, (-world.tile_size, -world.tile_size), z=0.6)  # over the void
    assert world.tile_index[0].item() == -1
    for _ in range(30):
        out, td = step(env, td, stop=0)
        if out["next", "done"][0]:
            break
    nxt = out["next"]
    assert nxt["terminated"][0].item() and not nxt["truncated"][0].item()
    assert nxt["reward"][0].item() == -world.reward_config.fall  # progress is held off the path
    assert not nxt["success"][0].item()
    assert world.physics_state()["qpos"][0, 2].item() < world.fall_height


@pytest.mark.parametrize("forfeit", [False, True])
def test_a_fall_can_take_back_the_progress_reward_of_the_episode(forfeit: bool):
    reward = CliffReward(progress=5.0, fall=0.5, fall_forfeits_progress=forfeit)
    world = CliffEnv(batch_size=[2], seed=0, reward=reward)
    env = ContinuousSketchEnv(world)
    td = reset_task(env, env.task_names.index("path 1"), [3, 1, 1])  # east, 4 tiles
    teleport(world, (3.5, 0.3))  # a teleport is no progress: nothing to take back either
    assert (world.progress - world.start_progress)[0].item() == pytest.approx(0.0, abs=1e-9)
    q = world.physics_state()["qpos"][:1]
    world.set_physics_state(q, torch.tensor([[2.0] + [0.0] * 13]), rows=[0])  # sliding east
    paid, total = 0.0, 0.0
    for _ in range(10):
        out, td = step(env, td, stop=0)
        paid += out["next", "reward"][0].item()
    assert paid > 0.5  # the slide paid progress
    total = paid
    teleport(world, (world.physics_state()["qpos"][0, 0].item(), -world.tile_size), z=0.6)
    for _ in range(40):  # over the void: progress is held until the fall
        out, td = step(env, td, stop=0)
        total += out["next", "reward"][0].item()
        if out["next", "done"][0]:
            break
    assert out["next", "terminated"][0].item() and not out["next", "success"][0].item()
    expected = -0.5 if forfeit else paid - 0.5
    assert total == pytest.approx(expected, abs=1e-4)
    assert not out["next", "done"][1]  # the other ant keeps its progress


def test_tipping_over_counts_as_a_fall_when_asked_and_the_alive_bonus_is_paid():
    for upright_min, fails in ((None, False), (0.0, True), (-1.0, False)):
        world = CliffEnv(batch_size=[2], seed=0, upright_min=upright_min, reward={"alive": 0.25})
        env = ContinuousSketchEnv(world)
        td = env.reset()
        q = world.physics_state()["qpos"]
        q[0, 2] = 0.6
        q[0, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])  # upside down (180 degrees about x)
        world.set_physics_state(q[:1], rows=[0])
        assert bool(world.failed()[0]) == fails
        assert not bool(world.failed()[1])
        before = world.progress[1].item()
        out, td = step(env, td, stop=0)
        nxt = out["next"]
        assert bool(nxt["terminated"][0]) == fails
        assert not nxt["terminated"][1]  # the upright ant: progress plus the bonus
        progress = world.reward_config.progress * (world.progress[1].item() - before)
        assert nxt["reward"][1].item() == pytest.approx(progress + 0.25, abs=1e-5)
    with pytest.raises(ValueError, match=r"upright_min=2"):
        CliffEnv(batch_size=[1], upright_min=2)


def test_reaching_the_goal_tile_terminates_with_the_bonus():
    world = CliffEnv(batch_size=[2], seed=0)
    env = ContinuousSketchEnv(world)
    td = env.reset(
        TensorDict(
            {
                "task": torch.tensor([env.task_names.index("path 6")] * 2),
                "layout": {"segment_lengths": torch.tensor([[2, 1, 2]] * 2)},
            },
            batch_size=[2],
        )
    )
    goal = world.tile_centers(0)[-1]
    assert (world.tiles[0, world.n_tiles[0] - 1]).tolist() == [1, 4]  # N2 E1 N2
    teleport(world, goal.tolist(), z=0.6)
    prev = world.progress.clone()
    out, td = step(env, td, stop=0)
    nxt = out["next"]
    assert nxt["terminated"].tolist() == [[True], [False]]
    bonus = (
        world.reward_config.goal
        + world.reward_config.progress * (world.progress[0] - prev[0]).item()
    )
    assert nxt["reward"][0].item() == pytest.approx(bonus, abs=1e-6)
    assert nxt["success"].tolist() == [True, False]
    # stand-alone world: the same goal terminates with the bonus
    world2 = CliffEnv(batch_size=[1], seed=0)
    td2 = reset_task(world2, world2.task_index("path 0"), [1, 1, 1])
    teleport(world2, world2.tile_centers(0)[-1].tolist())
    out2, _ = step(world2, td2)
    assert out2["next", "terminated"].item()
    assert out2["next", "reward"].item() == pytest.approx(1.0, abs=0.05)


def test_truncation_at_the_time_limit():
    env = CliffEnv(batch_size=[1], seed=0, max_steps=2)
    td = reset_task(env, 0, [3, 1, 1])
    out, td = step(env, td)
    out, td = step(env, td)
    assert out["next", "truncated"].item() and not out["next", "terminated"].item()


# ---------------------------------------------------------------------------------- STOP
def test_stop_leaves_the_ant_and_the_cap_forces_it():
    world = CliffEnv(batch_size=[2], seed=0)
    env = ContinuousSketchEnv(world, max_subtask_steps=2)
    td = env.reset(TensorDict({"task": torch.tensor([6, 6])}, batch_size=[2]))  # 3 symbols
    q = world.physics_state()["qpos"]
    td["action"], td["stop"] = torch.ones(2, 8), torch.tensor([1, 0])
    out = env.step(td)
    q2 = world.physics_state()["qpos"]
    assert torch.equal(q2[0], q[0]) and not torch.equal(q2[1], q[1])
    assert out["next", "sketch_step"].tolist() == [1, 0]
    assert out["next", "reward"][0].item() == 0.0
    td = env.step_mdp(out)
    assert td["subtask_steps"].tolist() == [0, 1]
    out, td = step(env, td, stop=0)
    assert td["force_stop"].tolist() == [False, True]  # row 1 reached the cap of 2
    q = world.physics_state()["qpos"]
    out, td = step(env, td, torch.ones(2, 8), stop=0)
    q2 = world.physics_state()["qpos"]
    assert torch.equal(q2[1], q[1]) and not torch.equal(q2[0], q[0])  # forced STOP: untouched
    assert out["next", "sketch_step"].tolist() == [1, 1]
    assert out["next", "subtask_steps"].tolist() == [2, 0]


@pytest.mark.parametrize("quit_is_failure", [False, True])
def test_quitting_the_sketch_can_be_charged_as_a_failure(quit_is_failure: bool):
    world = CliffEnv(batch_size=[2], seed=0, reward=CliffReward(fall=0.7))
    env = ContinuousSketchEnv(world, quit_is_failure=quit_is_failure)
    td = env.reset(TensorDict({"task": torch.tensor([0, 0])}, batch_size=[2]))  # 1 symbol
    td["action"], td["stop"] = torch.zeros(2, 8), torch.tensor([1, 0])
    nxt = env.step(td)["next"]
    assert nxt["terminated"].tolist() == [[True], [False]] and not nxt["success"][0]
    assert nxt["reward"][0].item() == pytest.approx(-0.7 if quit_is_failure else 0.0)
    assert nxt["reward"][1].item() != pytest.approx(-0.7)


def test_a_chosen_stop_short_of_the_goal_pays_the_quit_penalty_a_forced_one_does_not():
    tasks = TensorDict({"task": torch.tensor([0, 0])}, batch_size=[2])  # 1 symbol
    env = ContinuousSketchEnv(
        CliffEnv(batch_size=[2], seed=0), quit_penalty=5.0, max_subtask_steps=1
    )
    plain = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0), max_subtask_steps=1)
    out = {}
    for name, e in (("penalty", env), ("plain", plain)):
        td = e.reset(tasks.clone())
        td["action"], td["stop"] = torch.zeros(2, 8), torch.tensor([1, 0])
        first = e.step(td)  # row 0 quits, row 1 walks one step
        td = e.step_mdp(first)
        td["action"], td["stop"] = torch.zeros(2, 8), torch.tensor([0, 0])
        out[name] = (first["next"], e.step(td)["next"])  # row 1: STOP forced by the limit
    quit, forced = out["penalty"]
    assert quit["terminated"][0].item() and not quit["success"][0].item()
    assert quit["reward"][0].item() == pytest.approx(out["plain"][0]["reward"][0].item() - 5.0)
    assert forced["terminated"][1].item() and not forced["success"][1].item()
    assert forced["reward"][1].item() == pytest.approx(out["plain"][1]["reward"][1].item())


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_a_negative_or_non_finite_quit_penalty_is_refused(bad: float):
    with pytest.raises(ValueError, match="quit_penalty"):
        ContinuousSketchEnv(CliffEnv(batch_size=[1], seed=0), quit_penalty=bad)


def test_the_distance_to_the_centre_line_turns_at_the_corner_tile():
    world = CliffEnv(batch_size=[1], seed=0)
    reset_task(world, world.task_names.index("path 17"), [2, 2, 1])  # east 2, north 2
    assert world.tiles[0, :5].tolist() == [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]]
    s = world.tile_size
    expected = [
        ((0.0, 0.45), 0.15),  # start tile: the line runs straight through, east
        ((3.0, 0.6), 0.2),  # a straight tile
        ((6.0, 0.9), 0.0),  # corner tile (2, 0), on its way out north
        ((5.1, 0.0), 0.0),  # ... and on its way in from the west
        ((6.9, 0.0), 0.3),  # the corner's outer side
        ((5.1, -0.9), 0.3),
        ((6.6, 6.0), 0.2),  # the goal tile: straight through, north
        ((3.0, 0.6), 0.2),
        ((3.0, 2.4), 0.8),  # off the path: from the line of the tile where progress is held
    ]
    for (x, y), dist in expected:
        teleport(world, (x, y))
        got = world._center_distance(torch.arange(1)).item()
        assert got == pytest.approx(dist, abs=1e-9), (x / s, y / s)


def test_center_cost_charges_the_change_of_the_distance_to_the_centre_line():
    worlds = [CliffEnv(batch_size=[1], seed=3, reward=CliffReward(center=c)) for c in (0.0, 10.0)]
    rewards, dists = [], []
    for world in worlds:
        td = reset_task(world, world.task_names.index("path 1"), [3, 1, 1])  # east, 4 tiles
        teleport(world, (3.0, 0.6))
        q = world.physics_state()["qpos"][:1]
        world.set_physics_state(q, torch.tensor([[0.0, 2.0] + [0.0] * 12]), rows=[0])  # north
        before = world._center_distance(torch.arange(1)).item()
        td["action"] = torch.zeros(1, 8)
        rewards.append(world.step(td)["next", "reward"].item())
        dists.append((before, world._center_distance(torch.arange(1)).item()))
    (before, after), (before_b, after_b) = dists
    assert before == pytest.approx(0.2) and after > before + 0.01  # drifting to the edge
    assert (before_b, after_b) == pytest.approx((before, after))  # the same physics
    assert rewards[1] - rewards[0] == pytest.approx(-10.0 * (after - before), abs=1e-5)


@pytest.mark.parametrize("bad", [-0.5, float("nan")])
def test_a_negative_or_non_finite_center_cost_is_refused(bad: float):
    with pytest.raises(ValueError, match="center"):
        CliffEnv(batch_size=[1], seed=0, reward=CliffReward(center=bad))

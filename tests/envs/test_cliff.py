"""Cliff world (paper §4.2): paths, physics batching, reward, termination, the sketch layer."""

from __future__ import annotations

import ctypes.util
import itertools
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from cliff_helpers import reset_task, step, teleport, zeros
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs
from torchrl_sketch.envs import CliffEnv, CraftEnv, load_cliff_rules
from torchrl_sketch.envs.cliff import render as cliff_render

from torchrl_sketch.sketch import ContinuousSketchEnv

APPENDIX = {  # the paper's appendix, "Cliff environment"
    "path 0": ["north"], "path 1": ["east"], "path 2": ["south"], "path 3": ["west"],
    "path 4": ["west", "south"], "path 5": ["west", "north", "north"],
    "path 6": ["north", "east", "north"], "path 7": ["west", "north"],
    "path 8": ["east", "south"], "path 9": ["north", "west", "west"],
    "path 10": ["east", "north", "east"], "path 11": ["south", "east"],
    "path 12": ["south", "west"], "path 13": ["south", "south"],
    "path 14": ["south", "south", "west"], "path 15": ["east", "south", "south"],
    "path 16": ["east", "east"], "path 17": ["east", "north"], "path 18": ["north", "east"],
    "path 19": ["west", "west"], "path 20": ["north", "north"], "path 21": ["north", "west"],
    "path 22": ["west", "west", "south"], "path 23": ["south", "east", "south"],
}  # fmt: skip
STEP = {"north": (0, 1), "east": (1, 0), "south": (0, -1), "west": (-1, 0)}


# ---------------------------------------------------------------------------------- rules
def test_the_24_paths_of_the_appendix():
    rules = load_cliff_rules()
    assert rules.sketches == APPENDIX
    assert rules.symbols == ("north", "east", "south", "west")
    assert rules.max_tiles == 1 + 3 * rules.segment_length[1]


def test_unknown_direction_symbol_is_named():
    data = {"directions": {"north": [0, 1]}, "tasks": [{"name": "p", "sketch": ["north", "up"]}]}
    with pytest.raises(ValueError, match=r"unknown direction 'up' in the sketch of task 'p'"):
        load_cliff_rules(data)


@pytest.mark.parametrize(
    "sketch, lengths",
    [(["north", "south"], "[1, 1]"), (["north", "east", "south", "west"], "[1, 1, 1, 1]")],
)
def test_self_overlapping_paths_are_refused(sketch, lengths):
    data = {"directions": STEP, "tasks": [{"name": "loop", "sketch": sketch}]}
    with pytest.raises(ValueError, match=rf"task 'loop'.*overlaps itself.*lengths \{lengths}"):
        load_cliff_rules(data)


def test_a_u_turn_that_cannot_close_is_accepted():
    data = {"directions": STEP, "segment_length": [2, 3]}
    data["tasks"] = [{"name": "u", "sketch": ["north", "east", "south"]}]
    assert load_cliff_rules(data).tasks[0].sketch == ("north", "east", "south")
    data["tasks"][0]["sketch"] = ["north", "east", "south", "west"]  # N2 E2 S2 W2 hits the start
    with pytest.raises(
        ValueError, match=r"overlaps itself \(e.g. with segment lengths \[2, 2, 2, 2\]"
    ):
        load_cliff_rules(data)


def test_bad_rule_entries_are_named():
    with pytest.raises(ValueError, match=r"direction 'up' has step \[1, 1\]"):
        load_cliff_rules({"directions": {"up": [1, 1]}, "tasks": []})
    with pytest.raises(ValueError, match=r"segment_length=\[3, 1\]"):
        load_cliff_rules(
            {
                "directions": STEP,
                "segment_length": [3, 1],
                "tasks": [{"name": "a", "sketch": ["east"]}],
            }
        )
    with pytest.raises(ValueError, match=r"duplicate task name\(s\) \['a'\]"):
        load_cliff_rules({"directions": STEP, "tasks": [{"name": "a", "sketch": ["east"]}] * 2})
    with pytest.raises(ValueError, match=r"task 'a': the sketch must be a non-empty list"):
        load_cliff_rules({"directions": STEP, "tasks": [{"name": "a", "sketch": []}]})


# ---------------------------------------------------------------------------------- specs
@pytest.mark.parametrize("batch", [1, 8])
def test_check_env_specs_of_the_sketch_wrapped_world(batch):
    env = ContinuousSketchEnv(CliffEnv(batch_size=[batch], seed=0))
    check_env_specs(env)
    assert env.world.action_spec.shape == (batch, 8)
    assert set(env.full_action_spec.keys()) == {"action", "stop"}
    assert env.observation_spec["observation"].shape == (batch, 56)


def test_check_env_specs_of_the_world():
    check_env_specs(CliffEnv(batch_size=[2], seed=0))


# ---------------------------------------------------------------------------------- paths
def test_paths_follow_the_sketch_with_lengths_drawn_at_reset():
    env = CliffEnv(batch_size=[16], seed=0)
    lo, hi = env.rules.segment_length
    seen = set()
    for _ in range(3):
        td = reset_task(env, env.task_index("path 23"))  # south, east, south
        for b in range(16):
            tiles = env.tiles[b, : env.n_tiles[b]]
            moves = [tuple(m) for m in (tiles[1:] - tiles[:-1]).tolist()]
            runs = [(m, len(list(g))) for m, g in itertools.groupby(moves)]
            assert [r[0] for r in runs] == [STEP["south"], STEP["east"], STEP["south"]]
            assert all(lo <= n <= hi for _, n in runs)
            seen.add(int(env.n_tiles[b]))
            assert (
                env.tile_positions()[b, env.n_tiles[b] - 1, :2].tolist()
                == (tiles[-1].double() * env.tile_size).tolist()
            )
    assert len(seen) >= 4  # variable-length paths
    # window: the start tile, the tile south of it, nothing north
    win = td["observation"][:, 31:56].reshape(16, 5, 5)  # [i east, j north]
    assert (win[:, 2, 2] == 1).all() and (win[:, 2, 1] == 1).all() and (win[:, 2, 3] == 0).all()


def test_every_env_stands_on_its_own_tiles_in_one_batched_call():
    """One model serves every env: each env's tiles are its own mocap positions, passed with
    its torques, so an ant finds ground where its own path runs and none where only another
    env's path does."""
    world = CliffEnv(batch_size=[4], seed=0, n_threads=2)
    e, n = world.task_index("path 1"), world.task_index("path 0")  # east, north
    world.reset(TensorDict({"task": torch.tensor([e, n, e, n])}, batch_size=[4]))
    east = (world.tile_size, 0.0)  # on the first tile of path 1 (east) only
    for row in range(4):
        teleport(world, east, z=0.7, row=row)
    for _ in range(20):
        world.advance(zeros(world), None)
    z = world.physics_state()["qpos"][:, 2]
    assert (z[[0, 2]] > 0.2).all(), z  # standing on their tile
    assert (z[[1, 3]] < world.fall_height).all(), z  # nothing under them: falling
    tiles = world.tile_positions()
    assert tiles[0, 1, :2].tolist() == [world.tile_size, 0.0]
    assert tiles[1, 1, :2].tolist() == [0.0, world.tile_size]


def test_seeding_and_threading_are_deterministic():
    def run(seed, threads):
        env = CliffEnv(batch_size=[4], seed=seed, n_threads=threads)
        td = env.reset()
        g = torch.Generator().manual_seed(1)
        obs = [td["observation"]]
        for _ in range(5):
            out, td = step(env, td, torch.rand(4, 8, generator=g) * 2 - 1)
            obs.append(out["next", "observation"])
        return torch.stack(obs), env.tiles.clone()

    a, ta = run(0, 1)
    b, tb = run(0, 2)
    c, tc = run(1, 2)
    assert torch.equal(a, b) and torch.equal(ta, tb)
    assert not torch.equal(a[0], c[0])


def test_partial_reset_leaves_other_rows():
    env = CliffEnv(batch_size=[3], seed=0)
    td = env.reset()
    for _ in range(3):
        _, td = step(env, td, torch.ones(3, 8))
    before, tiles = env.physics_state(), env.tiles.clone()
    td["_reset"] = torch.tensor([[False], [True], [False]])
    out = env.reset(td)
    after = env.physics_state()
    for k in ("qpos", "qvel"):
        assert torch.equal(after[k][[0, 2]], before[k][[0, 2]])
        assert not torch.equal(after[k][1], before[k][1])
    assert torch.equal(env.tiles[[0, 2]], tiles[[0, 2]])
    assert env.steps.tolist() == [3, 0, 3]
    assert torch.equal(out["observation"][[0, 2]], td["observation"][[0, 2]])


def test_runtime_state_resumes_exactly():
    env = CliffEnv(batch_size=[2], seed=0)
    td = env.reset()
    _, td = step(env, td, torch.ones(2, 8) * 0.5)
    state = env.runtime_state()
    outs = [step(env, td, torch.ones(2, 8) * -0.5)[0] for _ in range(1)]
    env.reset()
    env.reset(restore=state)
    again = step(env, td, torch.ones(2, 8) * -0.5)[0]
    assert torch.equal(again["next", "observation"], outs[0]["next", "observation"])
    assert torch.equal(again["next", "reward"], outs[0]["next", "reward"])


# ---------------------------------------------------------------------------------- bad input
def test_bad_actions_and_worlds_are_refused():
    world = CliffEnv(batch_size=[2], seed=0)
    env = ContinuousSketchEnv(world)
    td = env.reset()
    td["action"] = torch.full((2, 8), float("nan"))
    with pytest.raises(ValueError, match="action holds nan"):
        env.step(td)
    td["action"], td["stop"] = torch.zeros(2, 8), torch.tensor([2, 0])
    with pytest.raises(ValueError, match=r"stop=2 \(row 0\) is not a STOP flag"):
        env.step(td)
    with pytest.raises(ValueError, match=r"action of shape \(2, 3\)"):
        world.validate_action(torch.zeros(2, 3))
    with pytest.raises(TypeError, match="CraftEnv has a discrete action"):
        ContinuousSketchEnv(CraftEnv(batch_size=[1]))
    bad = TensorDict(
        {
            "task": torch.tensor([0, 0]),
            "layout": {"segment_lengths": torch.tensor([[9, 1, 1]] * 2)},
        },
        batch_size=[2],
    )
    with pytest.raises(ValueError, match="layout segment length 9 outside"):
        world.reset(bad)


def test_missing_gl_backend_gives_a_clear_error(monkeypatch):
    def no_gl(*args, **kwargs):
        raise AttributeError("'NoneType' object has no attribute 'glGetError'")

    monkeypatch.setattr(cliff_render.mujoco, "Renderer", no_gl)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    env = CliffEnv(batch_size=[1], seed=0)
    env.reset()
    with pytest.raises(RuntimeError, match=r"MUJOCO_GL='osmesa' gave none.*Set MUJOCO_GL=egl"):
        env.render_rgb(0, 64, 64)


RENDER = textwrap.dedent(
    """
    from torchrl_sketch.envs import CliffEnv
    env = CliffEnv(batch_size=[1], seed=0)
    env.reset()
    try:
        img = env.render_rgb(0, 96, 64)
    except RuntimeError as e:
        print("ERROR", e)
    else:
        r, g, b = img.int().unbind(-1)
        print("OK", tuple(img.shape), str(img.dtype), int(((r > 150) & (g > 150) & (b < 100)).sum()))
    """
)


def _render_in(gl):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    if gl is not None:
        env.update(MUJOCO_GL=gl, PYOPENGL_PLATFORM=gl)
    run = subprocess.run(
        [sys.executable, "-c", RENDER], env=env, capture_output=True, text=True, timeout=120
    )
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith(("OK", "ERROR"))]
    assert lines, run.stderr[-2000:]
    return lines[-1]


@pytest.mark.skipif(bool(os.environ.get("DISPLAY")), reason="a display may give glfw a context")
def test_real_missing_backend_is_reported():
    line = _render_in(None)  # MUJOCO_GL unset: glfw, which has no display here
    assert line.startswith("ERROR") and "MUJOCO_GL unset" in line and "MUJOCO_GL=egl" in line


@pytest.mark.skipif(ctypes.util.find_library("EGL") is None, reason="no EGL library")
def test_offscreen_rgb_with_egl():
    line = _render_in("egl")
    if line.startswith("ERROR"):
        pytest.skip(f"EGL present but unusable here: {line}")
    head, shape = line.split(" ", 1)[0], line.split(") ")[0] + ")"
    assert head == "OK" and "(64, 96, 3)" in shape and "torch.uint8" in line
    assert int(line.rsplit(" ", 1)[1]) > 20  # the (yellow) goal tile is in view


def test_cliff_throughput_benchmark_times_both_loops_after_the_warmup(capsys):
    """benchmarks/env_throughput.py --env cliff: the table and the headline line, with the
    batched world and the mj_step reference both timed after the same untimed warm-up."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import env_throughput as bench

    world = CliffEnv(batch_size=[2], seed=0, n_threads=1)
    calls = []
    step = world.step_and_maybe_reset
    world.step_and_maybe_reset = lambda td: calls.append(1) or step(td)
    rate, busy = bench.cliff_loop_rate(world, 0.0, warmup=3)
    assert rate > 0 and busy > 0
    assert len(calls) == 3 + bench.CLIFF_MIN_STEPS  # warm-up, then the fewest timed steps
    assert bench.mj_step_loop_rate(world, 0.0, warmup=3) > 0
    bench.main(["--env", "cliff", "--batches", "2", "--seconds", "0", "--rounds", "1"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert "best of 1 interleaved rounds" in lines[2]
    assert lines[-1].startswith("cliff: ") and " env steps/s at batch 2, " in lines[-1]
    assert lines[-1].endswith("x the single-threaded loop")
    ratio = lines[-1].split(", ")[-1].split("x ")[0]
    assert len(ratio.split(".")[1]) == 2  # two decimals: 1.95 does not read as 2.0


def test_open_floor_rules_put_the_goal_edge_10_m_east_of_the_start():
    """benchmarks/cliff_open_floor.yaml (the learner check): one 20 m tile east of the start."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "cliff_open_floor.yaml"
    rules = load_cliff_rules(path)
    assert [(t.name, t.sketch) for t in rules.tasks] == [("east", ("east",))]
    env = CliffEnv(batch_size=[2], rules=rules, seed=0, n_threads=1)
    env.reset()
    centers = env.tile_centers(0)
    assert centers.tolist() == [[0.0, 0.0], [20.0, 0.0]]
    q = env.physics_state()["qpos"]
    q[:, 0] = torch.tensor([9.9, 10.1])  # just short of the goal tile, and just on it
    env.set_physics_state(q)
    assert env.goal().tolist() == [False, True]


def test_spread_start_states_cover_the_asked_yaw_offset_and_speed_and_default_to_the_papers():
    kw = {"batch_size": [256], "seed": 0, "n_threads": 1}
    spread = CliffEnv(**kw, start_yaw=math.pi / 2, start_offset=0.3, start_speed=1.0)
    obs = spread.reset()["observation"]
    yaw = torch.atan2(obs[:, 30], obs[:, 29])
    noise = 0.25  # the reset noise alone turns the torso by up to ~0.23 rad
    assert yaw.abs().max() <= math.pi / 2 + noise and yaw.abs().max() > math.pi / 2 - 0.2
    assert (yaw > 0.5).any() and (yaw < -0.5).any()
    offset = obs[:, 27:29]
    assert offset.abs().max() <= 0.3 + 0.04 and offset.abs().max() > 0.25  # tiles
    speed = obs[:, 13:15].norm(dim=-1)
    assert speed.max() <= 1.0 + 0.5 and (speed > 0.7).float().mean() > 0.2
    assert torch.allclose(spread.physics_state()["qpos"][:, 3:7].norm(dim=-1),
                          torch.ones(256, dtype=torch.float64))  # fmt: skip
    # off (the default): the paper's start, and the same stream as a world without the options
    a = CliffEnv(**kw).reset()["observation"]
    b = CliffEnv(**kw, start_yaw=0.0, start_offset=0.0, start_speed=0.0).reset()["observation"]
    assert torch.equal(a, b)
    assert torch.atan2(a[:, 30], a[:, 29]).abs().max() < noise and a[:, 27:29].abs().max() < 0.04
    for bad in ({"start_yaw": 4.0}, {"start_offset": 0.6}, {"start_speed": -1.0}):
        ((name, value),) = bad.items()
        with pytest.raises(ValueError, match=rf"{name}={value}: expected a number in \[0, "):
            CliffEnv(batch_size=[2], seed=0, n_threads=1, **bad)


def test_the_start_state_options_reach_the_world_from_the_config():
    from torchrl_sketch.trainer import make_config
    from torchrl_sketch.trainer.builders import make_sketch_env, make_world

    cfg = make_config({"env": {"name": "cliff", "n_threads": 1, "start_yaw": 1.5,
                               "start_offset": 0.2, "start_speed": 0.5}})  # fmt: skip
    world = make_world(cfg, 2, 0)
    assert (world.start_yaw, world.start_offset, world.start_speed) == (1.5, 0.2, 0.5)
    # completion is measured from the paper's start: the evaluation worlds leave them off
    for evaluated in (make_world(cfg, 2, 0, evaluation=True),
                      make_sketch_env(cfg, 2, 0, evaluation=True).world):  # fmt: skip
        assert (evaluated.start_yaw, evaluated.start_offset, evaluated.start_speed) == (0, 0, 0)


def test_a_start_tail_lies_behind_the_start_straight_or_round_a_corner_and_is_no_part_of_the_task():
    env = CliffEnv(batch_size=[256], seed=1, n_threads=1, start_tail=3)
    plain = CliffEnv(batch_size=[256], seed=1, n_threads=1)
    check_env_specs(env)
    g = torch.Generator().manual_seed(0)
    layout = TensorDict({"segment_lengths": torch.randint(1, 4, (256, 3), generator=g)}, [256])
    given = TensorDict({"task": torch.arange(256) % 24, "layout": layout}, batch_size=[256])
    env.reset(given.clone())
    plain.reset(given.clone())  # the same tasks and segments, without a tail
    start = env.start_tile
    assert set(start.tolist()) == {0, 1, 2, 3}  # 0 also where a tail would run into the path
    for row in range(256):
        k, n = int(start[row]), int(env.n_tiles[row])
        tiles, own = env.tiles[row, :n], plain.tiles[row, : int(plain.n_tiles[row])]
        assert torch.equal(tiles[k:], own)  # the task's path, the start tile at the origin
        assert len({tuple(t) for t in tiles.tolist()}) == n  # no tile twice
        if k:
            came = tiles[k] - tiles[k - 1]  # the way in: one tile, in a straight line
            assert torch.equal(tiles[:k], -came * torch.arange(k, 0, -1)[:, None])
            first = tiles[k + 1] - tiles[k]
            assert not torch.equal(came, -first)  # straight on or a turn, never back
    # the task's progress starts at the start tile; the goal is the task's
    torch.testing.assert_close(env.start_progress, start.double(), atol=0.05, rtol=0)
    assert torch.equal(env.tile_index, start)
    # a runtime state holds the tail; one saved before tails existed loads with starts at 0
    state = env.runtime_state()
    again = CliffEnv(batch_size=[256], seed=9, n_threads=1, start_tail=3)
    again.reset(restore=state)
    assert torch.equal(again.start_tile, start) and torch.equal(again.tiles, env.tiles)
    old = plain.runtime_state()
    del old["start_tile"]
    plain.reset(restore=old)
    assert not plain.start_tile.any()
    with pytest.raises(ValueError, match=r"start_tail=1.5: expected a whole number of tiles >= 0"):
        CliffEnv(batch_size=[2], seed=0, n_threads=1, start_tail=1.5)


def test_the_goal_past_a_tail_ends_the_episode_with_the_bonus():
    env = CliffEnv(batch_size=[1], seed=0, n_threads=1, start_tail=2)
    for _ in range(20):  # a reset with a tail
        td = env.reset()
        if env.start_tile[0] > 0:
            break
    assert env.start_tile[0] > 0
    goal = env.tile_centers(0)[-1]
    teleport(env, goal.tolist())
    out, _ = step(env, td)
    assert out["next", "terminated"].item()
    assert out["next", "reward"].item() >= env.reward_config.goal

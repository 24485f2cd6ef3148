"""The Gymnasium layer: registered single envs that pass ``check_env``, and a ``VectorEnv`` that
is the batched sketch env itself (one tensor step per call, TorchRL's transitions exactly),
with Gymnasium's vector contract (batched spaces, same-step autoreset, partial resets, seeding)
and errors that name the bad input."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.utils.passive_env_checker import data_shares_objects
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

from torchrl_sketch.gymnasium_env import (
    ENV_IDS,
    SketchGymEnv,
    SketchVectorEnv,
    make_batched,
)

SMALL = {"cliff": {"n_threads": 1}}  # one physics thread: the tests run beside benchmarks
STOP = 5  # the grid worlds' STOP index (|A| = 5)


def craft_tasks(*lengths):
    """Crafting tasks whose sketches have these lengths, in order."""
    sketches = make_batched("craft").sketches
    return [next(t for t, sk in sketches.items() if len(sk) == n) for n in lengths]


# ---------------------------------------------------------------------------- single envs
@pytest.mark.parametrize("world", sorted(ENV_IDS))
def test_each_world_passes_check_env(world):
    env = gymnasium.make(ENV_IDS[world], **SMALL.get(world, {}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # the cliff's frames need an offscreen GL backend, which the test machines lack
        check_env(env.unwrapped, skip_render_check=world == "cliff")
    # the features are Unbounded in the worlds' TorchRL specs, so Box(-inf, inf): the one warning
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert others == []
    assert isinstance(env.unwrapped, SketchGymEnv) and env.unwrapped.spec.id == ENV_IDS[world]


def test_the_spaces_follow_the_sketch_layer():
    craft, cliff = SketchGymEnv("craft"), SketchGymEnv("cliff", n_threads=1)
    layer = craft.sketch_env
    space = craft.observation_space
    assert list(space) == ["observation", "sketch", "sketch_step", "symbol", "task"]
    assert space["observation"].shape == (1024,) and space["observation"].dtype == np.float32
    assert space["sketch"] == gymnasium.spaces.MultiDiscrete([layer.n_symbols + 1] * 5)
    assert space["sketch_step"].n == layer.max_sketch_len + 1
    assert space["symbol"].n == layer.n_symbols and space["task"].n == len(layer.task_names)
    assert craft.action_space == gymnasium.spaces.Discrete(layer.n_actions)  # |A| + STOP
    assert cliff.action_space == gymnasium.spaces.Dict(
        action=gymnasium.spaces.Box(-1.0, 1.0, (8,), np.float32), stop=gymnasium.spaces.Discrete(2)
    )
    narrow = SketchGymEnv("craft", obs_dtype="uint8")  # the config's spelling of the dtype
    assert narrow.observation_space["observation"] == gymnasium.spaces.Box(
        0, 255, (1024,), np.uint8
    )
    assert narrow.reset(seed=0)[0] in narrow.observation_space
    assert craft.metadata["render_modes"] == ["rgb_array", "ansi"]
    assert cliff.metadata["render_modes"] == ["rgb_array"] and cliff.metadata[
        "render_fps"
    ] == pytest.approx(20)


def test_the_single_env_is_the_batched_env_with_one_row():
    env = SketchGymEnv("maze", max_subtask_steps=3)
    ref = make_batched("maze", 1, max_subtask_steps=3)
    obs, _ = env.reset(seed=11)
    ref.set_seed(11, static_seed=True)
    td = ref.reset()
    actions = np.random.default_rng(0).choice(6, size=60, p=[0.1] * 5 + [0.5])
    for a in actions:
        assert all(np.array_equal(obs[k], td[k][0].numpy()) for k in obs)
        obs, reward, terminated, truncated, info = env.step(int(a))
        td["action"] = torch.tensor([a])
        nxt = ref.step(td)["next"]
        assert (reward, terminated, truncated) == (
            float(nxt["reward"]), bool(nxt["terminated"]), bool(nxt["truncated"])
        )  # fmt: skip
        assert info == {"success": reward > 0, "force_stop": bool(nxt["force_stop"])}
        if terminated or truncated:
            obs, _ = env.reset()
            nxt = ref.reset()
        td = nxt


def test_the_task_option_picks_the_episode_task():
    env = SketchGymEnv("craft")
    obs, _ = env.reset(seed=0, options={"task": "make bed"})
    t = env.task_names.index("make bed")
    assert obs["task"] == t
    assert obs["sketch"].tolist() == env.sketch_env.sketch_table[t].tolist()
    assert env.reset(options={"task": 2})[0]["task"] == 2
    with pytest.raises(
        ValueError, match=r"unknown task 'make cake'; this env's tasks: \['make plank'"
    ):
        env.reset(options={"task": "make cake"})
    with pytest.raises(ValueError, match=r"task 10 outside 0..9"):
        env.reset(options={"task": 10})
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['level'\]"):
        env.reset(options={"level": 3})


def test_success_is_reported_where_the_goal_is_reached():
    env = SketchGymEnv("craft")
    env.reset(seed=0)
    env.sketch_env.world.goal = lambda: torch.ones(1, dtype=torch.bool)
    _, reward, terminated, _, info = env.step(0)
    assert (reward, terminated, info["success"]) == (1.0, True, True)
    cliff = SketchGymEnv("cliff", n_threads=1)
    cliff.reset(seed=0)
    cliff.sketch_env.world.goal = lambda: torch.ones(1, dtype=torch.bool)
    _, _, terminated, _, info = cliff.step({"action": np.zeros(8, np.float32), "stop": 0})
    assert terminated and info["success"]


def test_bad_input_is_refused_naming_the_value_and_what_was_expected():
    with pytest.raises(
        ValueError, match=r"unknown world 'chess'; expected one of \['cliff', 'craft', 'maze'\]"
    ):
        SketchGymEnv("chess")
    with pytest.raises(
        ValueError, match=r"unknown option\(s\) \['max_step'\] for world 'maze'.*max_steps"
    ):
        gymnasium.make(ENV_IDS["maze"], max_step=10)
    with pytest.raises(ValueError, match=r"unknown task\(s\) \['make cake'\]"):
        SketchGymEnv("craft", tasks=["make plank", "make cake"])
    with pytest.raises(ValueError, match=r"render_mode='ansi' unknown for 'cliff'"):
        SketchGymEnv("cliff", render_mode="ansi", n_threads=1)
    env = SketchGymEnv("craft")
    with pytest.raises(RuntimeError, match=r"reset\(\) before step\(\)"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=r"action 6 is not one of 0..5 \(0..4 the world's actions, 5 STOP\)"
    ):
        env.step(6)
    with pytest.raises(ValueError, match=r"action -1 is not one of 0..5"):
        env.step(np.int64(-1))
    with pytest.raises(ValueError, match=r"action 2.5 is not one of 0..5"):
        env.step(2.5)
    with pytest.raises(TypeError, match=r"action True of dtype bool: expected one of 0..5"):
        env.step(True)
    with pytest.raises(ValueError, match=r"action of shape \(2,\): expected shape \(\)"):
        env.step([1, 2])
    with pytest.raises(TypeError, match=r"seed=\[1, 2\]: expected one int >= 0"):
        env.reset(seed=[1, 2])
    cliff = SketchGymEnv("cliff", n_threads=1)
    cliff.reset(seed=0)
    with pytest.raises(
        ValueError, match=r"action \['action'\]: expected a dict with 'action'.*'stop'"
    ):
        cliff.step({"action": np.zeros(8)})
    with pytest.raises(
        ValueError, match=r"action\['action'\] of shape \(7,\): expected shape \(8,\)"
    ):
        cliff.step({"action": np.zeros(7), "stop": 0})
    with pytest.raises(ValueError, match=r"action\['stop'\] 2 is not one of 0..1 \(0 go, 1 STOP\)"):
        cliff.step({"action": np.zeros(8), "stop": 2})
    with pytest.raises(
        ValueError, match=r"action holds nan \(row 0\): expected finite motor torques"
    ):
        cliff.step({"action": np.full(8, np.nan), "stop": 0})


# ---------------------------------------------------------------------------- vector envs
def test_make_and_make_vec_find_the_registered_worlds():
    env = gymnasium.make("torchrl_sketch.gymnasium_env:torchrl_sketch/Maze-v0")
    assert isinstance(env.unwrapped, SketchGymEnv)
    for mode in (None, "vector_entry_point"):
        envs = gymnasium.make_vec(ENV_IDS["maze"], num_envs=3, vectorization_mode=mode)
        assert isinstance(envs, SketchVectorEnv) and envs.sketch_env.batch_size == (3,)
        assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    sync = gymnasium.make_vec(ENV_IDS["maze"], num_envs=3, vectorization_mode="sync")
    assert isinstance(sync, SyncVectorEnv)
    assert sync.single_observation_space == envs.single_observation_space
    assert sync.observation_space == envs.observation_space
    assert sync.action_space == envs.action_space


@pytest.mark.parametrize("world", sorted(ENV_IDS))
def test_the_vector_spaces_are_the_single_spaces_batched(world):
    envs = gymnasium.make_vec(ENV_IDS[world], num_envs=3, **SMALL.get(world, {}))
    assert envs.observation_space == batch_space(envs.single_observation_space, 3)
    assert envs.action_space == batch_space(envs.single_action_space, 3)
    assert (
        envs.single_action_space
        == gymnasium.make(ENV_IDS[world], **SMALL.get(world, {})).action_space
    )
    envs.action_space.seed(0)
    obs, info = envs.reset(seed=0)
    for _ in range(5):
        assert obs in envs.observation_space
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert reward.shape == terminated.shape == truncated.shape == (3,)
        assert (reward.dtype, terminated.dtype, truncated.dtype) == (np.float64, np.bool_, np.bool_)
        assert info["success"].shape == info["_success"].shape == (3,)


def test_the_vector_env_renders_every_row():
    frames = SketchVectorEnv(2, "maze", render_mode="rgb_array")
    frames.reset(seed=0)
    rgb = frames.render()
    assert len(rgb) == 2 and all(f.dtype == np.uint8 and f.shape[2] == 3 for f in rgb)
    text = SketchVectorEnv(2, "maze", render_mode="ansi")
    text.reset(seed=0)
    assert [type(f) for f in text.render()] == [str, str]


def test_a_vector_step_is_one_batched_torchrl_step():
    options = {"max_subtask_steps": 3}
    envs = SketchVectorEnv(4, "craft", **options)
    ref = make_batched("craft", 4, **options)
    calls = []
    step = envs.sketch_env._step
    envs.sketch_env._step = lambda td: calls.append(1) or step(td)
    obs, _ = envs.reset(seed=7)
    ref.set_seed(7, static_seed=True)
    td = ref.reset()
    rng = np.random.default_rng(0)
    seen = {"done": 0, "force_stop": 0}
    for t in range(40):
        assert all(np.array_equal(obs[k], td[k].numpy()) for k in obs)
        actions = rng.choice(6, size=4, p=[0.12] * 5 + [0.4])
        obs, reward, terminated, truncated, info = envs.step(actions)
        assert len(calls) == t + 1  # one batched call, not one per env
        td["action"] = torch.as_tensor(actions)
        out, td = ref.step_and_maybe_reset(td)
        last = out["next"]
        assert np.array_equal(reward, last["reward"].squeeze(-1).numpy())
        assert np.array_equal(terminated, last["terminated"].squeeze(-1).numpy())
        assert np.array_equal(truncated, last["truncated"].squeeze(-1).numpy())
        assert np.array_equal(info["force_stop"], td["force_stop"].numpy())
        done = terminated | truncated
        for i in np.flatnonzero(done):
            assert all(
                np.array_equal(v, last[k][i].numpy()) for k, v in info["final_obs"][i].items()
            )
        seen["done"] += int(done.sum())
        seen["force_stop"] += int(info["force_stop"].sum())
    assert seen["done"] > 0 and seen["force_stop"] > 0  # both paths were exercised


def test_same_step_autoreset_matches_gymnasiums_own_vectorizer():
    # one two-symbol task; row r stops every (r + 1)-th step and moves otherwise, so its
    # episodes end at known steps, whatever the random maps (moving cannot craft)
    envs = SketchVectorEnv(4, "craft", tasks="make plank")
    singles = [SketchGymEnv("craft", tasks="make plank") for _ in range(4)]
    sync = SyncVectorEnv([lambda e=e: e for e in singles], autoreset_mode=AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    sync.reset(seed=0)
    stops = np.zeros(4, dtype=int)
    for t in range(1, 9):
        stop = t % np.arange(1, 5) == 0
        stops += stop
        actions = np.where(stop, STOP, 0)
        obs, reward, terminated, truncated, info = envs.step(actions)
        _, sync_reward, sync_terminated, _, sync_info = sync.step(actions)
        ended = stop & (stops % 2 == 0)
        assert np.array_equal(terminated, ended) and not truncated.any()
        assert np.array_equal(reward, sync_reward) and np.array_equal(terminated, sync_terminated)
        layout = {k: v for k, v in info.items() if k != "final_obs"}
        sync_layout = {k: v for k, v in sync_info.items() if k != "final_obs"}
        assert data_equivalence(layout, sync_layout, exact=True)  # Gymnasium's info layout
        assert ("final_obs" in info) == ended.any()
        for i in np.flatnonzero(ended):
            final = info["final_obs"][i]
            assert final.keys() == sync_info["final_obs"][i].keys()
            assert final in envs.single_observation_space
            assert final["sketch_step"] == 2  # the sketch passed: the episode's last state
            assert info["final_info"]["success"][i] == np.False_
        assert np.array_equal(obs["sketch_step"], np.where(ended, 0, stops % 2))  # next episode
        assert obs in envs.observation_space


def test_success_goes_to_final_info_at_the_autoreset():
    envs = SketchVectorEnv(3, "maze")
    envs.reset(seed=0)
    envs.sketch_env.world.goal = lambda: torch.tensor([False, True, False])
    obs, reward, terminated, _, info = envs.step(np.zeros(3, dtype=np.int64))
    assert reward.tolist() == [0.0, 1.0, 0.0] and terminated.tolist() == [False, True, False]
    assert info["final_info"]["success"].tolist() == [False, True, False]
    assert info["final_info"]["_success"].tolist() == [False, True, False]
    assert not info["success"].any()  # the reset row reports its new episode's first state


def test_disabled_autoreset_waits_for_a_masked_reset():
    tasks = craft_tasks(2, 5, 5)
    envs = SketchVectorEnv(3, "craft", autoreset_mode="Disabled")
    assert envs.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    envs.reset(seed=0, options={"task": tasks})
    for _ in range(2):
        obs, _, terminated, _, info = envs.step(np.full(3, STOP))
    assert terminated.tolist() == [True, False, False] and "final_obs" not in info
    assert obs["sketch_step"].tolist() == [2, 2, 2]  # the finished row shows its last state
    mask = np.array([True, False, False])
    new, info = envs.reset(options={"reset_mask": mask, "task": "make bed"})
    assert new["sketch_step"].tolist() == [0, 2, 2]
    assert new["task"][0] == envs.task_names.index("make bed")
    for k in obs:  # the other rows are untouched
        assert np.array_equal(new[k][1:], obs[k][1:])
    assert info["_success"].tolist() == mask.tolist()
    drawn, _ = envs.reset(options={"reset_mask": ~mask})
    assert drawn["sketch_step"].tolist() == [0, 0, 0] and drawn["task"][0] == new["task"][0]
    gem = envs.task_names.index("get gem")
    assert new["task"][1:].tolist() == [gem, gem]
    assert drawn["task"][1:].tolist() != [gem, gem]  # drawn, not read from the current entries
    with pytest.raises(
        ValueError, match=r"reset_mask of dtype int64 and shape \(3,\): expected a bool"
    ):
        envs.reset(options={"reset_mask": np.ones(3, dtype=np.int64)})


def test_vector_seeding_is_deterministic():
    def run(seed, reseed=True):
        envs = SketchVectorEnv(4, "craft")
        out = [envs.reset(seed=seed)[0]]
        if not reseed:
            out.append(envs.reset()[0])  # continues the seeded stream
        rng = np.random.default_rng(1)
        for _ in range(12):
            out.append(envs.step(rng.choice(6, size=4, p=[0.1] * 5 + [0.5]))[:4])
        return out

    assert data_equivalence(run(3), run(3), exact=True)
    assert data_equivalence(run(3, reseed=False), run(3, reseed=False), exact=True)
    assert not data_equivalence(run(3)[0], run(4)[0], exact=True)


def test_vector_outputs_share_no_memory():
    envs = SketchVectorEnv(3, "maze")
    outputs = [envs.reset(seed=0)]
    for _ in range(8):
        obs, *_, info = envs.step(np.full(3, STOP))
        outputs.append((obs, info))
    outputs.append(envs.reset(options={"reset_mask": np.array([True, False, True])}))
    for i, a in enumerate(outputs):
        for b in outputs[i + 1 :]:
            assert not data_shares_objects(a, b)


def test_bad_vector_input_is_refused():
    with pytest.raises(ValueError, match=r"NEXT_STEP is not supported.*SAME_STEP.*DISABLED"):
        SketchVectorEnv(2, "maze", autoreset_mode=AutoresetMode.NEXT_STEP)
    with pytest.raises(ValueError, match=r"num_envs=0: expected a positive int"):
        SketchVectorEnv(0, "maze")
    envs = SketchVectorEnv(4, "maze")
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions of shape \(3,\): expected shape \(4,\)"):
        envs.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match=r"actions 7 \(env 2\) is not one of 0..5"):
        envs.step(np.array([0, 1, 7, 0]))
    with pytest.raises(ValueError, match=r"2 tasks given: expected one per env \(4\) or one"):
        envs.reset(options={"task": envs.task_names[:2]})
    cliff = SketchVectorEnv(2, "cliff", n_threads=1)
    cliff.reset(seed=0)
    with pytest.raises(
        ValueError, match=r"actions\['action'\] of shape \(8,\): expected shape \(2, 8\)"
    ):
        cliff.step({"action": np.zeros(8), "stop": np.zeros(2, dtype=np.int64)})
    with pytest.raises(ValueError, match=r"actions\['stop'\] -1 \(env 1\) is not one of 0..1"):
        cliff.step({"action": np.zeros((2, 8)), "stop": np.array([0, -1])})


def test_a_random_rollout_through_gymnasium_make_vec():
    envs = gymnasium.make_vec(ENV_IDS["cliff"], num_envs=2, n_threads=1, max_steps=20)
    envs.action_space.seed(0)
    envs.reset(seed=0)
    ends = 0
    for _ in range(25):  # the 20-step limit truncates every episode once at least
        _, _, terminated, truncated, info = envs.step(envs.action_space.sample())
        ends += int((terminated | truncated).sum())
        assert ("final_obs" in info) == bool((terminated | truncated).any())
    assert ends >= 2

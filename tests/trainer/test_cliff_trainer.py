"""The trainer on the cliff world: config, checkpoints and warm starts, the CLI, a short learning check."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
import torch
from helpers import cliff_cfg
from tensordict import TensorDict

from torchrl_sketch.sketch import ContinuousSketchEnv
from torchrl_sketch.trainer import CheckpointError, Trainer, make_sketch_env

SYMBOLS = ["north", "east", "south", "west"]


def test_one_task_name_as_a_string_is_one_task_not_its_letters():
    env = make_sketch_env(cliff_cfg(env={"tasks": "path 1"}), 2, 0)
    assert list(env.task_names) == ["path 1"]
    with pytest.raises(ValueError, match=r"unknown task\(s\) \['all'\]"):
        make_sketch_env(cliff_cfg(env={"tasks": "all"}), 2, 0)


def test_the_config_sets_the_quit_penalty_of_the_sketch_layer():
    assert make_sketch_env(cliff_cfg(), 2, 0).quit_penalty == 0.0
    env = make_sketch_env(cliff_cfg(env={"quit_penalty": 3.0}), 2, 0)
    td = env.reset(TensorDict({"task": torch.tensor([0, 0])}, batch_size=[2]))  # path 0: 1 symbol
    td["action"], td["stop"] = torch.zeros(2, 8), torch.tensor([1, 0])
    reward = env.step(td)["next", "reward"].reshape(-1)
    assert reward[0].item() == pytest.approx(-3.0)  # quit: nothing walked, the penalty charged
    with pytest.raises(ValueError, match="quit_penalty=-1.0"):
        make_sketch_env(cliff_cfg(env={"quit_penalty": -1.0}), 2, 0)


def test_trainer_two_updates_on_cliff(tmp_path):
    threads = torch.get_num_threads()
    try:
        t = Trainer(cliff_cfg(checkpoint={"every": 1}), run_dir=tmp_path)
        assert isinstance(t.env, ContinuousSketchEnv) and t.env.world.reward_config.progress == 0.2
        before = [p.detach().clone() for p in t.params]
        summary = t.train()
        assert summary["updates"] == 2 and summary["frames"] == 64
        assert any(not torch.equal(a, p) for a, p in zip(before, t.params))
        assert t.policy.norm.count == 64  # the observation statistics saw both batches
        row = t.history[-1]
        assert set(row["per_task"]) == {"path 0", "path 4"} and 0 <= row["completion"] <= 1
        resumed = Trainer(cliff_cfg(checkpoint={"resume": str(tmp_path / "checkpoint.pt")}))
        assert resumed.updates == 2 and torch.equal(resumed.policy.norm.mean, t.policy.norm.mean)
        # a sweep's resume (auto) may change the physics threads and the saving period ...
        auto = Trainer(cliff_cfg(env={"n_threads": 2}, checkpoint={"every": 5, "resume": "auto"}),
                       run_dir=tmp_path)  # fmt: skip
        assert auto.updates == 2
        # ... but not what the ant learns from
        with pytest.raises(CheckpointError, match=r"env.start_yaw: 0.0 -> 1.0"):
            Trainer(cliff_cfg(env={"start_yaw": 1.0}, checkpoint={"resume": "auto"}),
                    run_dir=tmp_path)  # fmt: skip
    finally:
        torch.set_num_threads(threads)


def test_warm_start_takes_the_policy_and_the_critic_of_the_shared_tasks(tmp_path):
    threads = torch.get_num_threads()
    try:
        per_step = {"hidden": [16], "critic_hidden": [16], "critic_per_step": True}
        src = Trainer(
            cliff_cfg(agent=per_step, collector={"max_updates": 1}, checkpoint={"every": 1}),
            run_dir=tmp_path / "src",
        )
        src.train()
        ckpt = str(tmp_path / "src" / "checkpoint.pt")
        tasks = {"tasks": ["path 4", "path 1", "path 5"]}  # path 5: 3 segments, path 4: 2
        fresh = Trainer(cliff_cfg(env=tasks, agent=per_step))
        dst = Trainer(cliff_cfg(env=tasks, agent=per_step, checkpoint={"init": ckpt}))
        info = dst.warm_start_info
        assert info["tasks"] == ["path 4"] and info["frames"] == 32 and info["path"] == ckpt
        assert dst.updates == dst.frames == 0 and dst.curriculum.l_max == 1
        for a, b in zip(dst.policy.parameters(), src.policy.parameters()):
            assert torch.equal(a, b)
        assert torch.equal(dst.policy.norm.mean, src.policy.norm.mean)
        w_src, w_dst = src.critic.module.net[-1].weight, dst.critic.module.net[-1].weight
        assert w_src.shape == (2 * 2, 16) and w_dst.shape == (3 * 3, 16)
        for step in range(3):  # path 4 is task 1 of 2 there, task 0 of 3 here
            assert torch.equal(w_dst[step], w_src[2 + min(step, 1)])
        assert torch.equal(w_dst[3:], fresh.critic.module.net[-1].weight[3:])  # the new tasks'
        assert torch.equal(dst.critic.module.net[0].weight, src.critic.module.net[0].weight)
        # init_fresh_stop: every subpolicy keeps this run's initial [go, stop] logits
        fs = Trainer(
            cliff_cfg(env=tasks, agent=per_step,
                      checkpoint={"init": ckpt, "init_fresh_stop": True})
        )  # fmt: skip
        assert fs.warm_start_info["fresh_stop"] and not info["fresh_stop"]
        d = fs.policy.stack.action_dim
        for p_fs, p_src, p_fresh in zip(
            fs.policy.stack.stop_head(),
            src.policy.stack.stop_head(),
            fresh.policy.stack.stop_head(),
        ):
            (a, cols), (b, _), (c, _) = p_fs, p_src, p_fresh
            assert torch.equal(a[..., cols], c[..., cols])
            assert not torch.equal(a[..., cols], b[..., cols])  # one update moved the source's
            assert torch.equal(a[..., :d], b[..., :d])  # the torques' come over
        assert torch.equal(fs.policy.stack.weights[0], src.policy.stack.weights[0])
        # the run goes on from there, and its own checkpoints keep where it started
        run = Trainer(
            cliff_cfg(env=tasks, agent=per_step, collector={"max_updates": 1},
                      checkpoint={"init": ckpt, "every": 1}),
            run_dir=tmp_path / "dst",
        )  # fmt: skip
        assert run.train()["warm_start"]["frames"] == 32
        again = Trainer(
            cliff_cfg(env=tasks, agent=per_step,
                      checkpoint={"resume": str(tmp_path / "dst" / "checkpoint.pt")})
        )  # fmt: skip
        assert again.updates == 1 and again.warm_start_info == run.warm_start_info
        # a chain of warm starts adds up
        chained = Trainer(
            cliff_cfg(agent=per_step, checkpoint={"init": str(tmp_path / "dst" / "checkpoint.pt")})
        )
        assert chained.warm_start_info["frames"] == 64 and chained.warm_start_info["tasks"] == [
            "path 4"
        ]
        with pytest.raises(CheckpointError, match="policy does not fit"):
            Trainer(cliff_cfg(agent={"hidden": [8]}, checkpoint={"init": ckpt}))
        with pytest.raises(CheckpointError, match="critic parameter net.0.weight has shape"):
            Trainer(cliff_cfg(agent={**per_step, "critic_hidden": [8]}, checkpoint={"init": ckpt}))
        with pytest.raises(ValueError, match="give one"):
            Trainer(cliff_cfg(checkpoint={"init": ckpt, "resume": ckpt}))
        with pytest.raises(CheckpointError, match="does not exist"):
            Trainer(cliff_cfg(checkpoint={"init": str(tmp_path / "nope.pt")}))
    finally:
        torch.set_num_threads(threads)


def test_cli_runs_env_cliff(tmp_path):
    cmd = [sys.executable, "-m", "torchrl_sketch.train", "env=cliff", "agent=modular",
           "recipe=cliff", "logger=none", "threads=1", "env.n_threads=1", "env.n_envs=4",
           "collector.frames_per_batch=32", "collector.max_updates=2", "eval.every=0",
           "eval.episodes_per_task=1", "eval.n_envs=8", "env.tasks=[path 0,path 1]",
           "checkpoint.every=0", f"hydra.run.dir={tmp_path}"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "updates 2" in res.stdout and "env steps 64" in res.stdout
    assert "path 1" in res.stdout and (tmp_path / "learning_curve.png").exists()


def progress_rate(trainer, cfg, steps=150):
    """Mean reward per env step (progress along the path, in tiles) of the actor on fresh ants."""
    env = make_sketch_env(cfg, 16, seed=123)
    total = 0.0
    with torch.random.fork_rng(), torch.no_grad():
        torch.manual_seed(5)
        td = env.reset()
        for _ in range(steps):
            data, td = env.step_and_maybe_reset(trainer.actor(td))
            total += float(data["next", "reward"].sum())
    return total / (16 * steps)


def test_short_training_moves_the_ant_along_its_path():
    """~35 s of PPO on the single-segment path "east": the progress reward goes up."""
    cfg = cliff_cfg(
        env={"n_envs": 16, "tasks": ["path 1"], "reward": {"progress": 1.0, "fall": 0.0}},
        agent={"hidden": [64, 64], "critic_hidden": [64, 64], "stop_bias": -7.0},
        loss={"epochs": 10, "minibatches": 4, "entropy_coef": 0.0, "critic_coef": 0.5},
        optim={"max_grad_norm": 0.5},
        collector={"frames_per_batch": 1024, "max_updates": 60},
        eval={"every": 0},
    )
    threads = torch.get_num_threads()
    try:
        trainer = Trainer(cfg)
        before = progress_rate(trainer, cfg)
        start = time.perf_counter()
        trainer.train()
        minutes = (time.perf_counter() - start) / 60
        after = progress_rate(trainer, cfg)
    finally:
        torch.set_num_threads(threads)
    print(f"progress per step {before:.4f} -> {after:.4f} tiles in {trainer.frames} steps, "
          f"{minutes:.2f} min")  # fmt: skip
    assert before < 1e-3  # the untrained ant wobbles about its start
    assert after > before + 1.5e-3  # ~0.09 m/s more along the path, averaged over fresh ants


def test_training_worlds_spread_their_starts_and_the_evaluation_worlds_do_not(monkeypatch):
    import torchrl_sketch.trainer.loop as loop

    trainer = Trainer(cliff_cfg(env={"start_yaw": 3.0, "start_speed": 0.5},
                                eval={"episodes_per_task": 1, "n_envs": 4}), run_dir=None)  # fmt: skip
    assert (trainer.env.world.start_yaw, trainer.env.world.start_speed) == (3.0, 0.5)
    built = []
    real = loop.make_sketch_env

    def spy(*args, **kwargs):
        env = real(*args, **kwargs)
        built.append(env.world)
        return env

    monkeypatch.setattr(loop, "make_sketch_env", spy)
    trainer.evaluate()
    assert [(w.start_yaw, w.start_speed) for w in built] == [(0.0, 0.0)]

"""The trainer: checkpoints (exact resume, warm starts, bad files), errors, logging, evaluation, the learning-rate schedule."""

from __future__ import annotations

import re

import pytest
import torch
from tensordict import TensorDict

from torchrl_sketch.agents import AGENTS
from torchrl_sketch.trainer import CheckpointError, Trainer, TrainingDiverged


def small_cfg(**over):
    cfg = {
        "seed": 3,
        "env": {"n_envs": 8},
        "collector": {"frames_per_batch": 80, "max_updates": 4},
        "eval": {"every": 0},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 2},
    }
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v) if isinstance(v, dict) else cfg.__setitem__(k, v)
    return cfg


def params(trainer):
    return torch.cat([p.detach().flatten() for p in trainer.params])


def test_resume_reproduces_an_uninterrupted_run(tmp_path):
    full = Trainer(small_cfg(), run_dir=tmp_path / "full")
    full.train()
    part = Trainer(small_cfg(collector={"max_updates": 2}), run_dir=tmp_path / "part")
    part.train()
    resumed = Trainer(
        small_cfg(checkpoint={"resume": str(tmp_path / "part" / "checkpoint.pt")}),
        run_dir=tmp_path / "res",
    )
    assert resumed.updates == 2
    resumed.train()
    assert resumed.updates == 4 and resumed.frames == full.frames
    assert torch.equal(params(resumed), params(full))
    assert not torch.equal(params(part), params(full))


def test_periodic_evaluation_leaves_training_as_it_is_and_may_change_on_resume(tmp_path):
    # evaluations (sampled actions: they draw random numbers) at every update, at every other
    # one, or never: the same parameters; so a resumed run may change eval.every
    def cfg(every, **over):
        return small_cfg(eval={"every": every, "episodes_per_task": 1, "n_envs": 8}, **over)

    quiet = Trainer(cfg(0), run_dir=tmp_path / "quiet")
    quiet.train()
    busy = Trainer(cfg(1))
    busy.train()
    assert len(busy.history) == 4 and not quiet.history
    assert torch.equal(params(busy), params(quiet))
    Trainer(cfg(0, collector={"max_updates": 2}), run_dir=tmp_path / "run").train()
    # resume=auto checks the config against the checkpoint's: eval.every may differ
    resumed = Trainer(cfg(2, checkpoint={"resume": "auto"}), run_dir=tmp_path / "run")
    assert resumed.updates == 2
    resumed.train()
    assert [r["update"] for r in resumed.history] == [4]
    assert torch.equal(params(resumed), params(quiet))
    with pytest.raises(CheckpointError, match=r"eval.episodes_per_task: 1 -> 2"):
        Trainer(small_cfg(eval={"every": 2, "episodes_per_task": 2, "n_envs": 8},
                          checkpoint={"resume": "auto"}), run_dir=tmp_path / "run")  # fmt: skip


def test_checkpoint_mismatch_and_truncation(tmp_path):
    t = Trainer(small_cfg(collector={"max_updates": 1}), run_dir=tmp_path)
    t.train()
    path = tmp_path / "checkpoint.pt"
    state = torch.load(path, weights_only=True)
    for key, value, match in (
        ("symbols", ["q"], "symbols"),
        ("world", "maze", "world='maze'"),
        ("format_version", 99, "format_version=99"),
    ):
        bad = dict(state, **{key: value})
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(CheckpointError, match=match):
            Trainer(small_cfg(checkpoint={"resume": str(tmp_path / "bad.pt")}))
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cannot be read"):
        Trainer(small_cfg(checkpoint={"resume": str(tmp_path / "cut.pt")}))
    # a write interrupted half-way leaves the previous checkpoint intact (atomic rename)
    (tmp_path / "checkpoint.pt.tmp").write_bytes(data[:100])
    ok = Trainer(small_cfg(checkpoint={"resume": str(path)}))
    assert ok.updates == 1


def test_warm_start_maps_the_linear_critic_by_task_name(tmp_path):
    few = {"tasks": ["make plank", "get gem"]}
    src = Trainer(small_cfg(env=few, collector={"max_updates": 1}), run_dir=tmp_path)
    src.train()
    dst = Trainer(small_cfg(checkpoint={"init": str(tmp_path / "checkpoint.pt")}))
    assert dst.warm_start_info["tasks"] == ["make plank", "get gem"]
    names = list(dst.env.task_names)
    c_src, c_dst = src.critic.module, dst.critic.module
    for i, name in enumerate(["make plank", "get gem"]):
        j = names.index(name)
        assert torch.equal(c_dst.weight[j], c_src.weight[i])
        assert torch.equal(c_dst.bias[j], c_src.bias[i])
    for a, b in zip(dst.policy.parameters(), src.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    # init_fresh_stop: the STOP logits keep this run's initialisation, the rest comes over
    ckpt = str(tmp_path / "checkpoint.pt")
    fs = Trainer(small_cfg(checkpoint={"init": ckpt, "init_fresh_stop": True}))
    fresh = Trainer(small_cfg())
    assert fs.warm_start_info["fresh_stop"] and not dst.warm_start_info["fresh_stop"]
    s_fs, s_src, s_fresh = fs.policy.stack, src.policy.stack, fresh.policy.stack
    assert torch.equal(s_fs.b2[:, -1], s_fresh.b2[:, -1])
    assert not torch.equal(s_fs.b2[:, -1], s_src.b2[:, -1])  # one update moved the source's
    assert torch.equal(s_fs.w2[..., -1], s_fresh.w2[..., -1])
    assert torch.equal(s_fs.w2[..., :-1], s_src.w2[..., :-1])
    assert torch.equal(s_fs.w1, s_src.w1) and torch.equal(s_fs.b2[:, :-1], s_src.b2[:, :-1])
    with pytest.raises(ValueError, match="init_fresh_stop=True needs checkpoint.init"):
        Trainer(small_cfg(checkpoint={"init_fresh_stop": True}))
    with pytest.raises(ValueError, match=r"'sure'.*\n.*checkpoint.init_fresh_stop"):
        Trainer(small_cfg(checkpoint={"init": ckpt, "init_fresh_stop": "sure"}))
    with pytest.raises(CheckpointError, match="world='craft'"):
        Trainer(
            small_cfg(env={"name": "maze"}, checkpoint={"init": str(tmp_path / "checkpoint.pt")})
        )


def test_nan_loss_stops_naming_the_update_and_keeps_the_last_checkpoint(tmp_path):
    t = Trainer(small_cfg(collector={"max_updates": 6}, checkpoint={"every": 2}), run_dir=tmp_path)
    real = t.loss.forward
    calls = {"n": 0}

    def poisoned(td):
        calls["n"] += 1
        out = real(td)
        if calls["n"] == 3:
            out["loss_actor"] = out["loss_actor"] * float("nan")
        return out

    t.loss.forward = poisoned
    with pytest.raises(TrainingDiverged, match="update 3") as err:
        t.train()
    assert "checkpoint.pt" in str(err.value)
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["counters"]["updates"] == 2


def test_unknown_agent_env_and_options():
    valid = re.escape(str(sorted(AGENTS)))
    with pytest.raises(ValueError, match=rf"unknown agent 'jointt'; valid agents: {valid}"):
        Trainer(small_cfg(agent={"name": "jointt"}))
    with pytest.raises(
        ValueError, match=r"unknown env 'doom'; valid envs: \[.*'craft'.*'maze'.*\]"
    ):
        Trainer(small_cfg(env={"name": "doom"}))
    with pytest.raises(ValueError, match="multiple of env.n_envs"):
        Trainer(small_cfg(collector={"frames_per_batch": 81}))
    with pytest.raises(ValueError, match="critic variant 'deep'"):
        Trainer(small_cfg(agent={"critic": "deep"}))


def test_logging_csv_and_learning_curve(tmp_path):
    t = Trainer(
        small_cfg(
            collector={"max_updates": 2},
            eval={"every": 1, "episodes_per_task": 2, "n_envs": 50},
            logger={"backend": "csv"},
        ),
        run_dir=tmp_path,
    )
    summary = t.train()
    assert len(summary["history"]) == 2 and 0 <= summary["completion"] <= 1
    assert (tmp_path / "learning_curve.png").stat().st_size > 1000
    logged = list((tmp_path / "logs").rglob("*.csv"))
    assert any("completion" in p.name for p in logged)


def test_trainer_per_step_critic_reads_the_sketch_step():
    trainer = Trainer(small_cfg(agent={"critic_per_step": True}, collector={"max_updates": 2}))
    assert trainer.critic.in_keys[-1] == "sketch_step"
    assert trainer.critic.module.bias.shape == (10 * trainer.env.max_sketch_len,)
    assert trainer.train()["updates"] == 2
    with pytest.raises(ValueError, match=r"'maybe'.*\n.*agent.critic_per_step"):
        Trainer(small_cfg(agent={"critic_per_step": "maybe"}))
    mlp = Trainer(
        small_cfg(
            agent={"critic_per_step": True, "critic_hidden": [8]}, collector={"max_updates": 2}
        )
    )
    assert mlp.critic.in_keys == ["observation_index", "observation_value", "task", "sketch_step"]
    before = [p.detach().clone() for p in mlp.critic.parameters()]
    assert mlp.train()["updates"] == 2
    assert any(not torch.equal(a, b) for a, b in zip(before, mlp.critic.parameters()))


def test_sparse_layers_read_the_worlds_nonzeros_and_nothing_searches_for_them(monkeypatch):
    """Data flows one way: with the sparse first layer the crafting world emits its non-zero
    features, the policy and the critic read them, and no dense observation is searched."""
    cfg = small_cfg(
        loss={"epochs": 2, "minibatches": 4, "clip_epsilon": 0.2},
        agent={"first_layer": "sparse", "critic_hidden": [8]},
        collector={"max_updates": 2},
    )
    calls = []
    real = torch.Tensor.nonzero

    def counting(self, *a, **k):
        calls.append(tuple(self.shape))
        return real(self, *a, **k)

    monkeypatch.setattr(torch.Tensor, "nonzero", counting)
    trainer = Trainer(cfg)
    assert trainer.env.world.emit_index
    assert trainer.actor.in_keys[:2] == ["observation_index", "observation_value"]
    assert trainer.critic.in_keys[:2] == ["observation_index", "observation_value"]
    before = [p.detach().clone() for p in trainer.policy.parameters()]
    calls.clear()
    trainer.train()
    assert not [c for c in calls if c and c[-1] == 1024], calls
    assert any(not torch.equal(a, b) for a, b in zip(before, trainer.policy.parameters()))
    dense = Trainer(small_cfg(agent={"first_layer": "dense", "sparse_critic": False}))
    assert not dense.env.world.emit_index and dense.actor.in_keys[0] == "observation"
    with pytest.raises(ValueError, match=r"MazeEnv does not emit them: use first_layer=dense"):
        Trainer(small_cfg(env={"name": "maze"}, agent={"first_layer": "sparse"}))


def test_learning_rate_decays_linearly_over_env_steps_and_follows_the_config_on_resume(tmp_path):
    cfg = small_cfg(optim={"lr": 1e-3, "lr_final": 2e-4, "anneal_frames": 160})
    trainer = Trainer(cfg, run_dir=tmp_path / "a")
    seen = []
    real = trainer._update

    def spy(batch):
        out = real(batch)
        seen.append(out["lr"])
        return out

    trainer._update = spy
    trainer.train()  # 4 updates of 80 env steps each: lr after 80, 160, 240, 320 steps
    assert seen == pytest.approx([6e-4, 2e-4, 2e-4, 2e-4])
    resumed = Trainer(
        small_cfg(
            optim={"lr": 5e-4},
            checkpoint={"resume": str(tmp_path / "a" / "checkpoint.pt")},
            collector={"max_updates": 5},
        )  # fmt: skip
    )
    resumed.train()
    assert resumed.optim.param_groups[0]["lr"] == pytest.approx(5e-4)
    with pytest.raises(ValueError, match="give both"):
        Trainer(small_cfg(optim={"lr_final": 1e-4}))


class _QuickWinsEnv:
    """Duck-typed stand-in: a success ends its episode after 1 step, a failure after 10."""

    task_names = ["a", "b"]

    def __init__(self, n: int) -> None:
        self.batch_size = torch.Size([n])
        self.device = torch.device("cpu")
        self.task_probs = torch.ones(2)
        self.gen = torch.Generator().manual_seed(0)

    def _new(self, rows, task=None):
        if not rows.any():
            return
        self.task[rows] = (
            torch.multinomial(self.task_probs, int(rows.sum()), True, generator=self.gen)
            if task is None
            else task[rows]
        )
        self.win[rows] = torch.rand(int(rows.sum()), generator=self.gen) < 0.5
        self.left[rows] = torch.where(self.win[rows], 1, 10)

    def reset(self, td=None):
        n = self.batch_size[0]
        self.task, self.win, self.left = (
            torch.zeros(n, dtype=torch.long),
            torch.zeros(n, dtype=torch.bool),
            torch.zeros(n, dtype=torch.long),
        )
        self._new(torch.ones(n, dtype=torch.bool), None if td is None else td["task"])
        return TensorDict({"task": self.task.clone()}, batch_size=self.batch_size)

    def step_and_maybe_reset(self, td):
        self.left -= 1
        done = self.left == 0
        data = td.clone()
        data["next"] = TensorDict(
            {"done": done[:, None], "reward": (done & self.win).float()[:, None]},
            batch_size=self.batch_size,
        )
        self._new(done)
        return data, TensorDict({"task": self.task.clone()}, batch_size=self.batch_size)


def test_evaluation_is_not_biased_towards_quick_episodes():
    from torchrl_sketch.trainer import evaluate

    completion = evaluate(_QuickWinsEnv(200), lambda td: td, episodes_per_task=400)
    # counting episodes as they finish would report about 0.9 (ten quick wins per slow loss)
    assert torch.allclose(completion, torch.full((2,), 0.5), atol=0.06), completion


def test_evaluation_samples_or_takes_the_mode_as_asked():
    from torchrl.envs.utils import ExplorationType, exploration_type

    from torchrl_sketch.trainer import Trainer, evaluate

    seen = []

    def actor(td):
        seen.append(exploration_type())
        return td

    for mode, expected in (
        ("sample", ExplorationType.RANDOM),
        ("mean", ExplorationType.DETERMINISTIC),
    ):
        seen.clear()
        evaluate(_QuickWinsEnv(8), actor, episodes_per_task=4, mode=mode)
        assert seen and set(seen) == {expected}
    with pytest.raises(ValueError, match=r"eval.mode='best'.*'sample', 'mean'"):
        evaluate(_QuickWinsEnv(8), actor, episodes_per_task=4, mode="best")
    with pytest.raises(ValueError, match=r"eval.mode='best'"):  # at construction, not later
        Trainer(
            {"env": {"n_envs": 4}, "collector": {"frames_per_batch": 8}, "eval": {"mode": "best"}}
        )


def test_no_envs_or_no_frames_is_a_clear_error():
    with pytest.raises(ValueError, match=r"env.n_envs=0: expected at least one env"):
        Trainer(small_cfg(env={"n_envs": 0}))
    with pytest.raises(ValueError, match=r"frames_per_batch=0 must be a positive multiple"):
        Trainer(small_cfg(collector={"frames_per_batch": 0}))


def test_checkpoint_refusals_name_the_setting_that_differs(tmp_path):
    t = Trainer(small_cfg(collector={"max_updates": 2}, checkpoint={"every": 1}), run_dir=tmp_path)
    t.train()
    path = tmp_path / "checkpoint.pt"
    prev = tmp_path / "checkpoint.prev.pt"
    assert prev.is_file()  # the last two checkpoints are kept
    assert torch.load(prev, weights_only=True)["counters"]["updates"] == 1
    resume = {"resume": str(path)}
    with pytest.raises(CheckpointError, match=r"env.n_envs=8, this run has env.n_envs=16"):
        Trainer(small_cfg(env={"n_envs": 16}, collector={"frames_per_batch": 160},
                          checkpoint=resume))  # fmt: skip
    with pytest.raises(CheckpointError, match=r"its policy does not fit .*agent.hidden"):
        Trainer(small_cfg(agent={"hidden": 16}, checkpoint=resume))
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00\x01not a checkpoint" * 7)
    with pytest.raises(CheckpointError, match=r"cannot be read: it is damaged .* or not a checkp"):
        Trainer(small_cfg(checkpoint={"resume": str(garbage)}))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])  # a damaged latest checkpoint ...
    with pytest.raises(CheckpointError, match=r"the previous checkpoint is .*checkpoint.prev.pt"):
        Trainer(small_cfg(checkpoint=resume))
    ok = Trainer(small_cfg(checkpoint={"resume": str(prev)}))  # ... leaves a good one
    assert ok.updates == 1


def test_the_final_evaluation_takes_its_own_episode_count():
    cfg = {"env": {"n_envs": 8}, "collector": {"frames_per_batch": 80, "max_updates": 1},
           "eval": {"every": 0, "episodes_per_task": 1, "final_episodes_per_task": 3,
                    "n_envs": 40}, "logger": {"backend": "none"}}  # fmt: skip
    trainer = Trainer(cfg, run_dir=None)
    trainer.train()
    row = trainer.finish()
    assert min(row["eval_episodes"].values()) >= 3 and row["complete"]
    with pytest.raises(ValueError, match=r"eval.final_episodes_per_task=0: expected at least"):
        Trainer({**cfg, "eval": {**cfg["eval"], "final_episodes_per_task": 0}}, run_dir=None)

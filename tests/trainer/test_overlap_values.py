"""``collector.overlap_values``: the collecting thread estimates each batch's values with a copy
of the critic as of the batch's actions; reproducible, exact resume, errors."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl.objectives.value import GAE
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.modules import SketchPolicy, make_actor, make_critic
from torchrl_sketch.objectives.returns import estimate_with_shared_values
from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import ConfigError
from torchrl_sketch.trainer.overlap import OverlapCollector
from torchrl_sketch.trainer.steps import StepCollector

KEYS = ["state_value", ("next", "state_value"), "advantage", "value_target"]


def _setup(n=6):
    env = SketchEnv(CraftEnv(batch_size=[n], seed=0, emit_index=True), max_steps=12)
    torch.manual_seed(0)
    actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions, first_layer="sparse"))
    critic = make_critic("task+state", 1024, len(env.task_names), sparse=True)
    with torch.no_grad():
        critic.module.weight.normal_()
    col = OverlapCollector(StepCollector(env, actor, 5 * n, buffers=2), actor, seed=5)
    est = GAE(gamma=0.9, lmbda=0.95, value_network=None)
    col.estimate_values(critic, lambda c, b: estimate_with_shared_values(est, c, b), KEYS)
    return col, actor, critic, est


def _values(critic, est, batch):
    fresh = batch.exclude(*KEYS)
    with torch.no_grad():
        estimate_with_shared_values(est, critic, fresh)
    return fresh


def test_a_prefetched_batch_carries_the_values_of_its_prefetch_parameters():
    col, _, critic, est = _setup()
    first = col.next_batch()
    assert col.estimates_values
    torch.testing.assert_close(first["advantage"], _values(critic, est, first)["advantage"])
    col.prefetch()
    before = critic.module.weight.detach().clone()
    with torch.no_grad():  # the learner's update, while the thread collects and estimates
        critic.module.weight.add_(1.0)
    second = col.next_batch()
    now = _values(critic, est, second)
    assert not torch.allclose(second["state_value"], now["state_value"])
    with torch.no_grad():
        critic.module.weight.copy_(before)
    then = _values(critic, est, second)
    for key in KEYS:
        torch.testing.assert_close(second[key], then[key])


def test_the_values_travel_with_a_checkpoints_batch_ahead():
    col, actor, critic, est = _setup()
    col.next_batch()
    col.prefetch()
    state = col.state_dict()
    ahead = col._ready.clone()
    other, *_ = _setup()
    other.reset()
    other.load_state_dict(state)
    for key in KEYS:
        assert torch.equal(other._ready[key], ahead[key])
    # saved without the values (a run that had no overlap_values): estimated on load
    bare = {"generator": state["generator"], "ready": {**state["ready"]}}
    data = dict(bare["ready"]["data"])
    for key in ("state_value", "advantage", "value_target"):
        data.pop(key)
    data["next"] = {k: v for k, v in data["next"].items() if k != "state_value"}
    bare["ready"]["data"] = data
    third, _, critic3, est3 = _setup()
    third.reset()
    third.load_state_dict(bare)
    expect = _values(critic3, est3, third._ready)
    torch.testing.assert_close(third._ready["advantage"], expect["advantage"])


def test_estimate_values_is_refused_once_a_batch_is_ahead():
    col, actor, critic, est = _setup()
    col.next_batch()
    col.prefetch()
    with pytest.raises(RuntimeError, match="before a batch is collected ahead"):
        col.estimate_values(critic, lambda c, b: None, KEYS)
    col.next_batch()


def _cfg(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=[
            "recipe=fast", "logger=none", "seed=3", "env.n_envs=16",
            "collector.frames_per_batch=160", "collector.max_updates=6", "eval.every=0",
            "checkpoint.every=3", "collector.overlap=true", *overrides])  # fmt: skip
    return OmegaConf.to_container(cfg, resolve=True)


def params(trainer):
    return torch.cat([p.detach().flatten() for p in trainer.params])


def test_values_in_the_thread_train_reproducibly_and_resume_exactly(tmp_path, monkeypatch):
    on = "collector.overlap_values=true"
    full = Trainer(_cfg(on), run_dir=tmp_path / "full")
    calls = []
    monkeypatch.setattr(full, "_estimate_with_shared_values", lambda b: calls.append(b))
    full.train()
    assert calls == []  # the learner left the values to the thread
    again = Trainer(_cfg(on))
    again.train()
    assert torch.equal(params(full), params(again))
    part = Trainer(_cfg(on, "collector.max_updates=4"), run_dir=tmp_path / "part")
    part.train()
    resumed = Trainer(_cfg(on, f"checkpoint.resume={tmp_path / 'part' / 'checkpoint.pt'}"))
    assert resumed.updates == 4
    resumed.train()
    assert resumed.updates == 6 and torch.equal(params(resumed), params(full))
    plain = Trainer(_cfg())  # the learner's values, one update newer: another run
    plain.train()
    assert not torch.equal(params(plain), params(full))


def test_overlap_values_needs_the_overlap_and_a_critic():
    with pytest.raises(ConfigError, match="overlap_values=true without collector.overlap"):
        Trainer(_cfg("collector.overlap=false", "collector.overlap_values=true"))
    with pytest.raises(ValueError, match="CategoricalActor"):  # the overlap refuses it first
        Trainer(_cfg("agent=q_automaton", "collector.overlap_values=true"))
    trainer = Trainer(_cfg())
    trainer.loss.given_values_estimator = None  # a loss that takes no given values
    with pytest.raises(ValueError, match="needs the slice collector's overlap and a loss"):
        trainer._values_in_collector()

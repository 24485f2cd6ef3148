"""The trainer's step collector: TorchRL's Collector's batches, fewer entries, one buffer."""

import pytest
import torch
from torchrl.collectors import Collector
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.agents import build_agent
from torchrl_sketch.modules import SketchPolicy, make_actor
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.builders import unread_entries
from torchrl_sketch.trainer.steps import StepCollector


def _setup(seed=0, n=6):
    env = SketchEnv(CraftEnv(batch_size=[n], seed=seed, emit_index=True), max_steps=12)
    torch.manual_seed(seed)
    actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions, first_layer="sparse"))
    return env, actor


def test_same_batches_as_torchrl_collector_without_the_excluded_entries():
    env_a, actor_a = _setup()
    env_b, actor_b = _setup()
    theirs = Collector(env_a, actor_a, frames_per_batch=30, total_frames=-1,
                       auto_register_policy_transforms=False)  # fmt: skip
    ours = StepCollector(env_b, actor_b, frames_per_batch=30, exclude=["observation"])
    torch.manual_seed(1)
    a = [b.clone() for _, b in zip(range(3), theirs)]  # episodes run across batches
    torch.manual_seed(1)
    b = [x.clone() for _, x in zip(range(3), ours)]
    theirs.shutdown()
    for x, y in zip(a, b):
        assert y.shape == x.shape == (6, 5)
        assert "observation" not in y.keys() and ("next", "observation") not in y.keys(True)
        keys = set(y.keys(True, True))
        assert {"action", "observation_index", ("next", "reward"), ("next", "done")} <= keys
        for k in keys:
            assert torch.equal(x.get(k), y.get(k)), k
    assert bool(torch.cat([x["next", "done"] for x in b]).any())  # resets happened inside


def test_the_buffer_is_reused_and_bad_sizes_are_refused():
    env, actor = _setup()
    c = StepCollector(env, actor, frames_per_batch=12)
    it = iter(c)
    first = next(it)
    assert next(it) is first  # the next batch overwrites the buffer
    with pytest.raises(ValueError, match="multiple of the env's 6 worlds"):
        StepCollector(env, actor, frames_per_batch=10)


def test_the_dense_observation_is_left_out_where_nothing_reads_it():
    sparse = Trainer({"env": {"n_envs": 4}, "collector": {"frames_per_batch": 8, "max_updates": 1},
                      "eval": {"every": 0}, "logger": {"backend": "none"}})  # fmt: skip
    world = sparse.env.world  # the sparse layers and the sparse critic read the non-zeros alone
    assert world.emit_index and not world.dense
    assert "observation" not in sparse.env.observation_spec.keys()
    assert sparse.collector.exclude == []
    dense = Trainer({"env": {"n_envs": 4}, "agent": {"first_layer": "dense"},
                     "collector": {"frames_per_batch": 8, "max_updates": 1},
                     "eval": {"every": 0}, "logger": {"backend": "none"}})  # fmt: skip
    assert dense.env.world.dense and dense.collector.exclude == []
    # a world that emits it anyway (built by hand): the batches leave it out
    env = SketchEnv(CraftEnv(batch_size=[4], seed=0, emit_index=True))
    assert unread_entries(env, build_agent(sparse.cfg, env)) == ("observation",)
    assert sparse.train()["updates"] == dense.train()["updates"] == 1


def test_shared_values_give_the_estimators_advantages():
    """One critic call per state (next values from the next root where the world went on)
    gives the advantages and targets of the estimator that calls the critic on every state."""
    trainer = Trainer({"env": {"n_envs": 6, "max_steps": 10},
                       "collector": {"frames_per_batch": 180, "max_updates": 1},
                       "eval": {"every": 0}, "logger": {"backend": "none"}})  # fmt: skip
    batch = next(iter(trainer.collector)).clone()
    assert bool(batch["next", "done"][:, :-1].any())  # episodes end inside the batch
    theirs = batch.clone()
    with torch.no_grad():
        assert trainer._estimate_with_shared_values(batch)
        trainer.loss.value_estimator(theirs)
    for key in ("advantage", "value_target", "state_value", ("next", "state_value")):
        assert torch.allclose(batch.get(key), theirs.get(key), atol=1e-6), key

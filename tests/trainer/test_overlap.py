"""Collection beside learning (``collector.overlap``): one update behind, reproducible, exact
resume, errors."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type
from torchrl.modules import ProbabilisticActor
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.modules import SketchPolicy, make_actor
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import ConfigError
from torchrl_sketch.trainer.overlap import OverlapCollector
from torchrl_sketch.trainer.steps import StepCollector


def _setup(n=6, buffers=2):
    env = SketchEnv(CraftEnv(batch_size=[n], seed=0, emit_index=True), max_steps=12)
    torch.manual_seed(0)
    actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions, first_layer="sparse"))
    return OverlapCollector(StepCollector(env, actor, 5 * n, buffers=buffers), actor, seed=5), actor


def _log_probs(actor, batch):
    with torch.no_grad():
        logits = actor.module[0](batch.clone())["logits"]
    return logits.log_softmax(-1).gather(-1, batch["action"].unsqueeze(-1)).squeeze(-1)


def test_a_prefetched_batch_is_collected_with_the_parameters_of_its_prefetch():
    col, actor = _setup()
    first = col.next_batch()
    col.prefetch()
    before = [p.detach().clone() for p in actor.parameters()]
    with torch.no_grad():  # the learner's update, while the thread collects
        for p in actor.parameters():
            p.add_(torch.randn_like(p))
    second = col.next_batch()
    assert second is not first  # the first batch was left intact
    with torch.no_grad():
        now = [p.detach().clone() for p in actor.parameters()]
        for p, b in zip(actor.parameters(), before):
            p.copy_(b)
    torch.testing.assert_close(second["action_log_prob"], _log_probs(actor, second))
    with torch.no_grad():
        for p, n in zip(actor.parameters(), now):
            p.copy_(n)
    assert not torch.allclose(second["action_log_prob"], _log_probs(actor, second))
    col.prefetch()  # the next one is collected with the updated parameters
    third = col.next_batch()
    assert third is first  # the two buffers take turns
    torch.testing.assert_close(third["action_log_prob"], _log_probs(actor, third))


def test_the_copy_samples_from_its_own_generator_whatever_the_global_one_does():
    a, _ = _setup()
    b, _ = _setup()
    torch.manual_seed(1)
    x = a.next_batch().clone()
    torch.manual_seed(2)  # another global stream: the same actions
    y = b.next_batch().clone()
    assert torch.equal(x["action"], y["action"])


def test_the_thread_leaves_the_callers_interaction_mode_alone():
    # tensordict's interaction mode is process-wide: a thread entering and leaving its own
    # would flip an evaluation running in the caller's thread to another mode
    col, _ = _setup(n=64)
    col.next_batch()
    seen = set()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        col.prefetch()
        while col._thread.is_alive():
            seen.add(exploration_type())
        col.next_batch()
        seen.add(exploration_type())
    assert seen == {ExplorationType.DETERMINISTIC}
    assert col.collector.exploration_type is None


def test_errors_are_clear_and_the_threads_exception_reaches_the_caller():
    col, actor = _setup()
    col.prefetch()
    with pytest.raises(RuntimeError, match="already being collected"):
        col.prefetch()
    col.next_batch()
    with pytest.raises(ValueError, match="buffers=2"):
        _setup(buffers=1)
    env = col.env
    plain = ProbabilisticActor(actor.module[0], in_keys=["logits"], out_keys=["action"],
                               distribution_class=torch.distributions.Categorical)  # fmt: skip
    with pytest.raises(ValueError, match="CategoricalActor"):
        OverlapCollector(StepCollector(env, plain, 30, buffers=2), plain, seed=0)

    def broken(td):
        raise KeyError("no such entry")

    col.collector.policy = broken
    col.prefetch()
    with pytest.raises(KeyError, match="no such entry"):
        col.next_batch()
    with pytest.raises(ConfigError, match="collector.overlap=true with collector.mode=torchrl"):
        Trainer({"collector": {"mode": "torchrl", "overlap": True}, "logger": {"backend": "none"}})


def small_cfg(**collector):
    return {
        "seed": 3,
        "env": {"n_envs": 8},
        "collector": {"frames_per_batch": 80, "max_updates": 6, "overlap": True, **collector},
        "eval": {"every": 0},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 3},
    }


def params(trainer):
    return torch.cat([p.detach().flatten() for p in trainer.params])


def test_overlapped_training_is_reproducible_and_resumes_exactly(tmp_path):
    full = Trainer(small_cfg(), run_dir=tmp_path / "full")
    full.train()
    again = Trainer(small_cfg(), run_dir=None)
    again.train()
    assert torch.equal(params(full), params(again))
    part = Trainer(small_cfg(max_updates=4), run_dir=tmp_path / "part")  # stops between saves
    part.train()
    state = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=True)
    assert state["collector"]["ready"] is not None  # the batch collected ahead is kept
    cfg = small_cfg()
    cfg["checkpoint"]["resume"] = str(tmp_path / "part" / "checkpoint.pt")
    resumed = Trainer(cfg, run_dir=tmp_path / "resumed")
    assert resumed.updates == 4
    resumed.train()
    assert resumed.updates == 6 and resumed.frames == full.frames
    assert resumed.episodes == full.episodes
    assert torch.equal(params(resumed), params(full))
    # and one update behind is another run than the synchronous one
    sync = Trainer(small_cfg(overlap=False), run_dir=None)
    sync.train()
    assert not torch.equal(params(sync), params(full))

"""``loss.critic_thread``: the critic's half of each minibatch's loss in a helper thread gives
the same parameters bit for bit; the helper thread itself; errors."""

from __future__ import annotations

import behaviour_lock as lock
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import Trainer, TrainingDiverged
from torchrl_sketch.trainer.config import ConfigError
from torchrl_sketch.trainer.helper import Helper

BASE = ["recipe=fast", "logger=none", "checkpoint.every=0", "eval.every=0", "threads=1",
        "collector.max_minutes=null"]  # fmt: skip
SMALL = ["env.n_envs=64", "collector.frames_per_batch=1024", "collector.max_updates=5"]


def _cfg(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=[*BASE, *overrides])
    return OmegaConf.to_container(cfg, resolve=True)


def test_the_improved_recipe_turns_it_on_for_the_actor_critic_agents():
    for agent in ("modular", "independent", "joint"):
        assert _cfg(f"agent={agent}")["loss"]["critic_thread"] is True
    assert _cfg()["loss"]["critic_thread"] is True
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        faithful = compose("config", overrides=["recipe=faithful"])
    assert faithful.loss.critic_thread is False


def test_the_improved_recipe_at_full_shapes_trains_alike_with_and_without_it():
    # 1024 worlds, 16-step slices, 4 minibatches of 4096 rows: the recipe's own shapes
    runs = [lock.digest(lock._train([*BASE, "collector.max_updates=3", f"loss.critic_thread={on}"]))
            for on in ("false", "true")]  # fmt: skip
    assert runs[0] == runs[1]


@pytest.mark.parametrize("extra", [["agent=joint"], ["agent=independent"], ["env=maze"],
                                   ["loss=a2c", "optim=rmsprop", "loss.minibatches=1"]])  # fmt: skip
def test_other_agents_worlds_and_losses_train_alike_with_and_without_it(extra):
    runs = [lock.digest(lock._train([*BASE, *SMALL, *extra, f"loss.critic_thread={on}"]))
            for on in ("false", "true")]  # fmt: skip
    assert runs[0] == runs[1]


def test_the_loss_output_is_the_same_as_one_forward():
    t = Trainer(_cfg(*SMALL, "collector.max_updates=1"))
    t.train()
    batch = t.collector.next_batch()
    with torch.no_grad():
        t.loss.value_estimator(batch)
    mb = batch.reshape(-1)[:300]
    whole = t.loss(mb.clone())
    split = t.loss.merge_terms(t.loss.actor_terms(mb.clone()), t.loss.critic_terms(mb.clone()))
    assert list(whole.keys()) == list(split.keys())
    for key in whole.keys():
        assert torch.equal(whole[key], split[key]), key


def test_a_non_finite_critic_term_stops_training_naming_the_update():
    t = Trainer(_cfg(*SMALL))
    real = t.loss.critic_terms
    calls = {"n": 0}

    def poisoned(td):
        calls["n"] += 1
        out = real(td)
        if calls["n"] == 9:  # update 3's first minibatch (4 a batch)
            out["loss_critic"] = out["loss_critic"] * float("inf")
        return out

    t.loss.critic_terms = poisoned
    with pytest.raises(TrainingDiverged, match=r"update 3 .*'loss_critic': inf"):
        t.train()
    assert t.updates == 2


def test_agents_without_the_two_terms_are_refused():
    with pytest.raises(ConfigError, match="loss.critic_thread=true needs .* 'q_automaton'"):
        Trainer(_cfg(*SMALL, "agent=q_automaton", "loss.critic_thread=true"))
    with pytest.raises(ConfigError, match="'option_critic' brings OptionCriticLoss"):
        Trainer(_cfg(*SMALL, "agent=option_critic", "loss.critic_thread=true"))


def test_the_helper_runs_jobs_in_order_and_hands_back_their_errors():
    helper = Helper()
    helper.submit(lambda: torch.ones(3).sum().item())
    assert helper.wait() == 3.0
    with pytest.raises(RuntimeError, match="no job was submitted"):
        helper.wait()
    helper.submit(lambda: 1 / 0)
    with pytest.raises(RuntimeError, match="previous job has not been waited for"):
        helper.submit(lambda: None)
    with pytest.raises(ZeroDivisionError):
        helper.wait()
    helper.submit(lambda: "again")
    assert helper.wait() == "again"
    helper.close()
    with pytest.raises(RuntimeError, match="closed"):
        helper.submit(lambda: None)


def test_shutdown_stops_the_helper_thread():
    t = Trainer(_cfg(*SMALL, "collector.max_updates=2"))
    thread = t.helper._thread
    t.train()
    t.shutdown()
    assert t.helper is None and not thread.is_alive()


def test_a_run_saved_without_it_resumes_with_it_exactly(tmp_path):
    # a checkpoint of the improved recipe from before the setting existed resumes under it
    whole = Trainer(_cfg(*SMALL, "loss.critic_thread=false"))
    whole.train()
    first = Trainer(_cfg(*SMALL, "collector.max_updates=2", "loss.critic_thread=false",
                         "checkpoint.every=2"), run_dir=tmp_path)  # fmt: skip
    first.train()
    # resume=auto (a sweep's job) refuses a changed config, but this is a change of speed only
    again = Trainer(_cfg(*SMALL, "checkpoint.resume=auto"), run_dir=tmp_path)
    assert again.helper is not None and again.updates == 2
    again.train()
    assert lock.digest(again.policy.state_dict()) == lock.digest(whole.policy.state_dict())
    assert lock.digest(again.critic.state_dict()) == lock.digest(whole.critic.state_dict())

"""The faithful recipe: the authors' estimator wired into the trainer (whole-episode
collection, Monte Carlo returns, TF1's RMSProp and initialisation, the squared-norm gradient
scaling, the curriculum's 500-update period), its exact resume, and its errors."""

from __future__ import annotations

import math

import pytest
import torch
from helpers import assert_resume_exact
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_sketch.objectives.returns import MonteCarloAdvantage
from torchrl_sketch.optim import TFRMSprop
from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import ConfigError
from torchrl_sketch.trainer.episodes import EpisodeCollector


def composed(*overrides: str) -> dict:
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=["logger=none", *overrides])
    return OmegaConf.to_container(cfg, resolve=True)


def small(cfg: dict, **groups) -> dict:
    cfg = {**cfg, "threads": 1}
    base = {"env": {"n_envs": 20}, "collector": {"frames_per_batch": 200, "max_updates": 2},
            "eval": {"every": 0}, "checkpoint": {"every": 0}}  # fmt: skip
    for k in {*base, *groups}:
        cfg[k] = {**cfg[k], **base.get(k, {}), **groups.get(k, {})}
    return cfg


def test_the_recipe_is_the_authors_estimator():
    cfg = composed("recipe=faithful")
    assert cfg["collector"]["mode"] == "episodes" and cfg["loss"]["estimator"] == "mc"
    assert cfg["env"]["reward_on"] == "sketch_end" and cfg["env"]["n_envs"] == 100
    assert cfg["optim"] | {"lr": 1e-3} == cfg["optim"] and cfg["optim"]["rescale"] == "squared_norm"
    assert cfg["curriculum"]["period"] == 500 and cfg["agent"]["init"] == "unit_scaling"
    assert cfg["collector"]["max_episodes"] == 3_000_000
    t = Trainer(small(cfg))
    assert isinstance(t.collector, EpisodeCollector) and isinstance(t.optim, TFRMSprop)
    assert isinstance(t.loss.value_estimator, MonteCarloAdvantage)
    w1 = t.policy.stack.w1 if hasattr(t.policy, "stack") else None
    for name, p in t.policy.named_parameters():  # TF1's uniform unit scaling x1.43
        if p.dim() == 3 and "w" in name.split(".")[-1]:
            bound = 1.43 * math.sqrt(3 / p.shape[1])
            assert p.abs().max() <= bound and p.abs().max() > 0.8 * bound, name
            w1 = p
    assert w1 is not None
    summary = t.train()
    # every step of the 20 worlds counted; every episode of every round, 20 per round
    assert summary["updates"] == 2 and summary["frames"] % 20 == 0 and summary["episodes"] % 20 == 0
    assert summary["frames"] >= 2 * 200 and summary["episodes"] >= 40
    assert t.curriculum.updates == 2


def test_the_slices_recipe_keeps_the_first_behaviour():
    cfg = composed("recipe=slices")
    assert cfg["collector"]["mode"] == "steps" and cfg["loss"]["estimator"] == "gae"
    assert cfg["optim"]["name"] == "rmsprop" and cfg["env"]["reward_on"] == "goal"


def test_faithful_resumes_exactly(tmp_path):
    cfg = composed("recipe=faithful")
    assert_resume_exact(lambda **g: small(cfg, **g), tmp_path)


def test_the_q_automaton_takes_its_own_optimizer_under_every_recipe():
    # the actor-critic's TF RMSProp at 1e-3 left it at 0.00 on the crafting world
    for recipe in ("faithful", "fast"):
        cfg = composed(f"recipe={recipe}", "agent=q_automaton")
        assert cfg["optim"]["name"] == "adam" and cfg["optim"]["lr"] == 3e-4, recipe
    t = Trainer(small(composed("recipe=faithful", "agent=q_automaton"), env={"n_envs": 20},
                      collector={"frames_per_batch": 200, "max_updates": 1}))  # fmt: skip
    assert type(t.optim) is torch.optim.Adam and t.optim.param_groups[0]["lr"] == 3e-4
    assert composed("recipe=faithful")["optim"]["name"] == "tf_rmsprop"  # the sketch agents'


@pytest.mark.parametrize("agent", ["q_automaton", "option_critic"])
def test_agents_with_their_own_loss_keep_running_worlds(agent):
    cfg = composed("recipe=faithful", f"agent={agent}")
    assert cfg["collector"]["mode"] == "steps" and cfg["loss"]["estimator"] == "gae"
    t = Trainer(small(cfg, env={"n_envs": 20}, collector={"frames_per_batch": 200,
                                                          "max_updates": 1}))  # fmt: skip
    assert t.train()["updates"] == 1


def test_mismatched_or_unknown_modes_are_refused():
    base = {"logger": {"backend": "none"}}
    with pytest.raises(ConfigError, match="collector.mode=episodes with loss.estimator=gae"):
        Trainer({**base, "collector": {"mode": "episodes"}})
    with pytest.raises(ConfigError, match="collector.mode=steps with loss.estimator=mc"):
        Trainer({**base, "loss": {"estimator": "mc"}})
    with pytest.raises(ConfigError, match=r"collector.mode='whole': expected one of"):
        Trainer({**base, "collector": {"mode": "whole"}})
    with pytest.raises(ConfigError, match=r"optim.rescale='cube'"):
        Trainer({**base, "optim": {"rescale": "cube"}})
    with pytest.raises(ConfigError, match=r"agent.init='xavier'"):
        Trainer({**base, "agent": {"init": "xavier"}})
    with pytest.raises(ValueError, match="trains the sketch actor-critic loss"):
        Trainer({**base, "agent": {"name": "q_automaton"}, "collector": {"mode": "episodes"},
                 "loss": {"estimator": "mc"}})  # fmt: skip

"""The option-critic baseline (paper §4.3 (a)): terminations, intra-option policies, option values."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import assert_resume_exact, cliff_cfg
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.builders import make_sketch_env


def cfg(**over):
    base = {"seed": 5, "threads": 1, "env": {"n_envs": 16},
            "agent": {"name": "option_critic", "termination_reg": 0.05},
            "collector": {"frames_per_batch": 320, "max_updates": 2},
            "eval": {"every": 0}, "logger": {"backend": "none"}, "checkpoint": {"every": 0}}  # fmt: skip
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return base


def _batch(t):
    batch = next(iter(t.collector))
    t.loss.value_estimator(batch)
    return batch


def test_options_switch_only_where_a_termination_fires_and_are_carried_between_steps():
    t = Trainer(cfg())
    assert t.env.carry == {"option": -1} and t.policy.n_options == 8  # the sketches' symbols
    batch = next(iter(t.collector))
    option, prev, fired = batch["option"], batch["option_prev"], batch["option_terminated"]
    assert bool(((option != prev) <= fired).all())  # a switch needs a termination
    assert bool(fired[prev < 0].all())  # an episode's first step picks an option
    assert (option != prev).any() and (fired & (prev >= 0)).any()  # switches happen
    done = batch["next", "done"].squeeze(-1)
    # the next step's option in force is this step's option, or none after an episode ends
    want = torch.where(done[:, :-1], torch.full_like(option[:, :-1], -1), option[:, :-1])
    assert torch.equal(prev[:, 1:], want)
    assert bool((batch["action"] < t.env.stop_action).all())  # the options never STOP


def test_termination_gradient_equals_its_hand_computed_value():
    t = Trainer(cfg())
    batch = _batch(t).reshape(-1)
    policy, xi = t.policy, t.cfg.agent.termination_reg
    t.optim.zero_grad()
    t.loss(batch)["loss_termination"].backward()
    with torch.no_grad():
        feats = policy.features(batch)
        beta = policy.termination_probs(feats)
        q = t.critic.values(batch)
        prev = batch["option_prev"]
        held = prev >= 0
        rows = held.nonzero().squeeze(1)
        b = beta[rows, prev[rows]]
        adv = q[rows, prev[rows]] - q[rows].max(-1).values
        want = (
            torch.zeros(policy.n_options).index_add_(0, prev[rows], b * (1 - b) * (adv + xi))
            / held.sum()
        )
    torch.testing.assert_close(policy.termination.b2.grad[0], want)
    assert policy.intra.b2.grad is None  # the termination term trains the terminations only


def test_intra_option_gradient_equals_its_hand_computed_value():
    t = Trainer(cfg())
    batch = _batch(t).reshape(-1)
    policy = t.policy
    t.optim.zero_grad()
    t.loss(batch)["loss_actor"].backward()
    with torch.no_grad():
        valid = ~batch["force_stop"]
        option, action, adv = batch["option"], batch["action"], batch["advantage"]
        probs = policy.dist(policy.features(batch), option).probs
        onehot = torch.nn.functional.one_hot(action, probs.shape[-1]).float()
        per_row = -(adv * valid)[:, None] * (onehot - probs) / valid.sum()
        want = torch.zeros_like(policy.intra.b2).index_add_(0, option, per_row)
    torch.testing.assert_close(policy.intra.b2.grad, want)
    assert policy.termination.b2.grad is None


def test_ppoc_clips_the_intra_option_ratio_and_starts_as_the_plain_gradient():
    with pytest.raises(ValueError, match=r"agent.clip=true .* loss.clip_epsilon, which is None"):
        Trainer(cfg(agent={"name": "option_critic", "clip": True}))
    t = Trainer(cfg(agent={"name": "option_critic", "clip": True}, loss={"clip_epsilon": 0.2}))
    plain = Trainer(cfg())
    assert "action_log_prob" in t.loss.minibatch_keys
    assert "action_log_prob" not in plain.loss.minibatch_keys
    batch = _batch(t).reshape(-1)
    policy = t.policy
    with torch.no_grad():
        now = policy.dist(policy.features(batch), batch["option"]).log_prob(batch["action"])
    # at the policy that collected the batch (ratio 1) the gradient is the plain one
    plain.policy.load_state_dict(policy.state_dict())
    plain.critic.load_state_dict(t.critic.state_dict())
    grads = []
    for trainer in (t, plain):
        trainer.optim.zero_grad()
        trainer.loss(batch.clone())["loss_actor"].backward()
        grads.append(trainer.policy.intra.b2.grad.clone())
    torch.testing.assert_close(grads[0], grads[1])
    # away from it: PPO's clipped surrogate, by hand
    shift = torch.linspace(-0.6, 0.6, batch.numel())
    batch["action_log_prob"] = now - shift
    valid = ~batch["force_stop"]
    ratio, adv = shift.exp(), batch["advantage"]
    surrogate = torch.minimum(ratio * adv, ratio.clamp(0.8, 1.2) * adv)
    want = -(surrogate * valid).sum() / valid.sum()
    torch.testing.assert_close(t.loss(batch)["loss_actor"], want)
    assert (ratio > 1.2).any() and (ratio < 0.8).any()  # the clip is reached both ways


def test_the_cliff_recipe_turns_ppoc_on_and_the_others_leave_it_off():
    from hydra import compose, initialize_config_dir

    from torchrl_sketch.train import CONF

    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cliff, fast = (compose("config", overrides=["agent=option_critic", f"recipe={r}",
                                                    "logger=none"]) for r in ("cliff", "fast"))  # fmt: skip
    assert cliff.agent.clip and cliff.loss.clip_epsilon == 0.2 and cliff.loss.epochs == 10
    assert not fast.agent.clip


def test_every_recipe_rewards_the_option_critic_at_the_goal_and_sketch_end_is_refused():
    from hydra import compose, initialize_config_dir

    from torchrl_sketch.train import CONF

    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        for recipe in ("faithful", "fast", "cliff", "slices"):
            c = compose("config", overrides=["agent=option_critic", f"recipe={recipe}",
                                             "logger=none"])  # fmt: skip
            assert c.env.reward_on == "goal", recipe
        modular = compose("config", overrides=["recipe=faithful", "logger=none"])
    assert modular.env.reward_on == "sketch_end"  # the sketch agents' reward stays the authors'
    # its options never STOP: under sketch_end no episode could ever be rewarded
    with pytest.raises(ValueError, match=r"env.reward_on='sketch_end'.*never STOP"):
        Trainer(cfg(env={"n_envs": 16, "reward_on": "sketch_end"}))


def test_returns_bootstrap_from_the_value_on_arrival():
    t = Trainer(cfg())
    batch = _batch(t)
    gamma = t.cfg.loss.gamma
    nxt = batch["next"]
    term = nxt["terminated"].squeeze(-1)
    r = nxt["reward"].squeeze(-1)
    G = batch["value_target"]
    assert torch.equal(G[term], r[term])  # an episode's end: the reward only
    with torch.no_grad():  # the slice's last step: r + gamma U(s', w)
        last = nxt[:, -1]
        q = t.critic.values(last)
        w = batch["option"][:, -1]
        beta = t.policy.termination_probs(t.policy.features(last)).gather(1, w[:, None]).squeeze(1)
        u = (1 - beta) * q.gather(1, w[:, None]).squeeze(1) + beta * q.max(-1).values
    keep = ~term[:, -1]
    torch.testing.assert_close(G[:, -1][keep], (r[:, -1] + gamma * u)[keep])
    inner = ~nxt["done"].squeeze(-1)[:, :-1]  # mid-episode: r + gamma G_{t+1}
    torch.testing.assert_close(G[:, :-1][inner], (r[:, :-1] + gamma * G[:, 1:])[inner])


def test_resume_is_exact(tmp_path):
    assert_resume_exact(
        cfg, tmp_path, params=lambda t: [*t.policy.parameters(), *t.critic.parameters()]
    )


def test_the_cliff_world_gets_continuous_options_that_never_stop():
    c = {**cliff_cfg(), "agent": {"name": "option_critic", "hidden": [16], "n_options": 3}}
    t = Trainer(c)
    assert t.train()["updates"] == c["collector"]["max_updates"]
    env = make_sketch_env(t.cfg, 2, seed=1)
    td = env.rollout(5, t.actor, break_when_any_done=False)
    assert td["action"].shape == (2, 5, 8) and bool((td["stop"] == 0).all())
    assert bool((td["option"] >= 0).all() and (td["option"] < 3).all())


def test_adaptation_trains_new_option_values_over_the_sources_frozen_options(tmp_path):
    Trainer(cfg(agent={"name": "option_critic", "n_options": 5}, env={"holdout": "paper"},
                checkpoint={"every": 2}), run_dir=tmp_path).train()  # fmt: skip
    source = str(tmp_path / "checkpoint.pt")
    t = Trainer(cfg(agent={"name": "option_critic", "source": source},
                    env={"tasks": ["make bed", "make axe"]}))  # fmt: skip
    assert t.policy.n_options == 5 and len(t.env.task_names) == 2
    saved = torch.load(source, weights_only=True)["policy"]
    assert all(torch.equal(v, t.policy.state_dict()[k]) for k, v in saved.items())
    values = [p.detach().clone() for p in t.critic.parameters()]
    t.train()
    assert all(torch.equal(v, t.policy.state_dict()[k]) for k, v in saved.items())  # frozen
    assert not all(torch.equal(a, b) for a, b in zip(values, t.critic.parameters()))
    with pytest.raises(ValueError, match="agent.source has 5 options"):
        Trainer(cfg(agent={"name": "option_critic", "source": source, "n_options": 3}))


@pytest.mark.parametrize("layer", ["sparse", "dense"])
@pytest.mark.parametrize("greedy", [False, True])
def test_the_lean_collection_step_equals_the_modules(greedy, layer, monkeypatch):
    # the actor's collection step (over the world's non-zeros, or over dense features)
    # skips the general modules' checks: the same options, terminations, actions and
    # log-probabilities from the same random draws (bit for bit over the non-zeros; over
    # dense features every option's intra-option layer is one product, whose sums may differ
    # from the per-option products' in the last bit)
    from tensordict.nn import InteractionType, set_interaction_type

    from torchrl_sketch.modules.options import OptionCriticActor

    t = Trainer(cfg(agent={"name": "option_critic", "first_layer": layer}))
    actor = t.actor
    name = "_lean" if layer == "sparse" else "_dense_lean"
    assert getattr(actor, name)() and actor._lean() == (layer == "sparse")
    td = t.env.reset()
    for _ in range(5):  # options in force, some rows at an episode's start (option -1)
        _, td = t.env.step_and_maybe_reset(actor(td))
    td["option"][:3] = -1
    mode = InteractionType.DETERMINISTIC if greedy else InteractionType.RANDOM
    outs = []
    for lean in (True, False):
        monkeypatch.setattr(OptionCriticActor, name, lambda self, lean=lean: lean)
        torch.manual_seed(11)
        with set_interaction_type(mode):
            outs.append(actor(td.clone()))
    keys = ["option", "option_prev", "option_terminated", "action", "action_log_prob"]
    for k in keys:
        if k == "action_log_prob" and layer == "dense":
            torch.testing.assert_close(outs[0][k], outs[1][k], rtol=0, atol=1e-5)
        else:
            assert torch.equal(outs[0][k], outs[1][k]), k
    assert (outs[0]["option_terminated"] & (outs[0]["option_prev"] >= 0)).any()
    bad = td.clone()
    bad["task"][0] = 99
    monkeypatch.setattr(OptionCriticActor, name, lambda self: True)
    with pytest.raises(ValueError, match="task indices must lie in 0..9"):
        actor(bad)


@pytest.mark.parametrize("layer", ["sparse", "dense"])
def test_the_returns_through_the_lean_paths_equal_the_modules_bit_for_bit(layer, monkeypatch):
    # the returns' terminations and option values, on the batch's rows and their next states,
    # through the actor's lean paths and through the general modules
    from torchrl_sketch.modules.options import OptionCriticActor

    t = Trainer(cfg(agent={"name": "option_critic", "first_layer": layer}, env={"max_steps": 8}))
    for _ in range(2):  # options in force, terminations, episode ends within the batch
        t.train_step(next(iter(t.collector)), t.begin_training())
    batch = next(iter(t.collector)).clone()
    outs = []
    for lean in (True, False):
        monkeypatch.setattr(
            OptionCriticActor, "_lean", lambda self, on=lean: on and self.policy.sparse
        )
        monkeypatch.setattr(OptionCriticActor, "_dense_lean",
                            lambda self, on=lean: on and not self.policy.sparse)  # fmt: skip
        outs.append(t.loss.value_estimator(batch.clone()))
    for key in ("value_target", "advantage"):
        assert torch.equal(outs[0][key], outs[1][key]), key
    assert (batch["next", "done"].any()) and outs[0]["advantage"].abs().sum() > 0

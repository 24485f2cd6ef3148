"""The decoupled actor-critic loss (paper eq. 2-3): gradients, keys, advantages, reuse under stock TorchRL losses."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch.distributions import Categorical
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.modules.critic import CRITICS, make_critic
from torchrl_sketch.modules.policy import SketchPolicy, make_actor
from torchrl_sketch.objectives import SketchActorCriticLoss


def tiny_batch(in_dim=3):
    """One env, 4 steps: task 1, symbols 0,0,1,1, terminal reward at the last step; step 1 forced."""
    g = torch.Generator().manual_seed(3)
    obs = torch.rand(1, 5, in_dim, generator=g)
    td = TensorDict(
        {
            "observation": obs[:, :4],
            "task": torch.ones(1, 4, dtype=torch.long),
            "symbol": torch.tensor([[0, 0, 1, 1]]),
            "action": torch.tensor([[2, 1, 3, 0]]),
            "force_stop": torch.tensor([[False, True, False, False]]),
            "next": {
                "observation": obs[:, 1:],
                "task": torch.ones(1, 4, dtype=torch.long),
                "reward": torch.tensor([[[0.0], [0.0], [0.5], [1.0]]]),
                "done": torch.tensor([[[False], [False], [False], [True]]]),
                "terminated": torch.tensor([[[False], [False], [False], [True]]]),
            },
        },
        batch_size=[1, 4],
    )
    return td


@pytest.mark.parametrize("variant", CRITICS)
def test_loss_gradients_equal_hand_computed_values(variant):
    torch.manual_seed(0)
    in_dim, gamma, ent = 3, 0.9, 0.001
    policy = SketchPolicy(["x", "y"], in_dim, 4, hidden=5)
    critic = make_critic(variant, in_dim, n_tasks=2)
    with torch.no_grad():
        for p in critic.parameters():
            p.uniform_(-0.5, 0.5)
    loss = SketchActorCriticLoss(
        make_actor(policy), critic, entropy_coef=ent, gamma=gamma, lmbda=1.0
    )
    td = tiny_batch(in_dim)
    out = loss(td)
    (out["loss_actor"] + out["loss_critic"] + out["loss_entropy"]).backward()

    # by hand: discounted returns of the (terminal) episode, the critic, the three terms
    r = [0.0, 0.0, 0.5, 1.0]
    q = [sum(gamma**k * r[i + k] for k in range(4 - i)) for i in range(4)]
    obs, act, sym = td["observation"][0], td["action"][0], td["symbol"][0]
    keep = [0, 2, 3]  # step 1 is a forced STOP
    m, c = policy.stack, critic.module
    w1, b1, w2, b2 = (t.detach().clone().requires_grad_() for t in (m.w1, m.b1, m.w2, m.b2))
    cw, cb = c.weight.detach().clone().requires_grad_(), c.bias.detach().clone().requires_grad_()

    def value(i):
        x = obs[i]
        if variant == "task+state":
            return x @ cw[1] + cb[1]
        if variant == "state":
            return x @ cw[0] + cb[0]
        return cb[1] if variant == "task" else cb[0]

    total = 0.0
    for i in keep:
        s = sym[i]
        logits = torch.relu(obs[i] @ w1[s] + b1[s]) @ w2[s] + b2[s]
        logp = torch.log_softmax(logits, -1)
        adv = q[i] - float(value(i).detach())
        total = total - logp[act[i]] * adv / 3  # eq. 2
        total = total + (value(i) - q[i]) ** 2 / 3  # eq. 3
        total = total - ent * Categorical(logits=logits).entropy() / 3
    total.backward()
    for got, want in ((m.w1, w1), (m.b1, b1), (m.w2, w2), (m.b2, b2), (c.weight, cw), (c.bias, cb)):
        if want.numel() == 0:  # the "task" and "none" critics have no state weights
            continue
        assert torch.allclose(got.grad, want.grad, atol=1e-6), (variant, got.grad, want.grad)
    # the critic's gradient in closed form: d/dv mean (v - q)^2 = 2 (v - q) / n
    if variant == "task":
        expected = sum(2 * (float(value(i).detach()) - q[i]) / 3 for i in keep)
        assert abs(float(c.bias.grad[1]) - expected) < 1e-6
    assert out["n_trained"] == 3


def test_loss_defaults_and_keys():
    env = SketchEnv(CraftEnv(batch_size=[2]))
    loss = SketchActorCriticLoss(
        make_actor(SketchPolicy(env.symbols, 1024, 6)), make_critic("task+state", 1024, 10)
    )
    assert loss.entropy_coef == 0.001
    est = loss.value_estimator
    assert (
        isinstance(est, GAE) and float(est.gamma) == pytest.approx(0.9) and float(est.lmbda) == 1.0
    )
    loss.set_keys(force_stop="my_mask")
    assert "my_mask" in loss.in_keys
    with pytest.raises(ValueError, match="clip_epsilon"):
        SketchActorCriticLoss(loss.actor_network, loss.critic_network, clip_epsilon=1.5)


def test_advantage_normalization_standardizes_trained_samples():
    env = SketchEnv(CraftEnv(batch_size=[4], seed=0))
    actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions))
    critic = make_critic("task+state", 1024, len(env.task_names))
    with torch.no_grad():
        data = env.rollout(20, actor, break_when_any_done=False)
    data["advantage"] = torch.randn(4, 20, 1) * 5 + 3
    data["value_target"] = torch.zeros(4, 20, 1)
    loss = SketchActorCriticLoss(actor, critic, normalize_advantage=True)
    # the policy term of a standardized advantage does not depend on its scale and offset
    a = loss(data.clone())["loss_actor"]
    data["advantage"] = data["advantage"] * 7 - 11
    assert torch.allclose(loss(data.clone())["loss_actor"], a, atol=1e-4)
    plain = SketchActorCriticLoss(actor, critic)
    assert not torch.allclose(plain(data.clone())["loss_actor"], a, atol=1e-4)


def test_pieces_train_under_stock_clip_ppo_and_gae():
    torch.manual_seed(0)
    env = SketchEnv(CraftEnv(batch_size=[16], seed=0))
    policy = SketchPolicy(env.symbols, 1024, env.n_actions)
    actor = make_actor(policy)
    critic = make_critic("task+state", 1024, len(env.task_names))
    with torch.no_grad():  # start the critic away from the (mostly zero) returns
        critic.module.weight.normal_(0, 0.05)
    loss = ClipPPOLoss(actor, critic, entropy_coeff=0.001)
    loss.make_value_estimator(GAE, gamma=0.9, lmbda=0.95, value_network=critic)
    opt = torch.optim.Adam(loss.parameters(), lr=1e-3)
    before = torch.cat([p.detach().flatten() for p in policy.parameters()])
    critic_losses = []
    with torch.no_grad():
        data = env.rollout(40, actor, break_when_any_done=False)
    for _ in range(8):
        with torch.no_grad():
            loss.value_estimator(data)
        out = loss(data)
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        assert torch.isfinite(total)
        opt.zero_grad()
        total.backward()
        opt.step()
        critic_losses.append(float(out["loss_critic"].detach()))
    after = torch.cat([p.detach().flatten() for p in policy.parameters()])
    assert not torch.equal(before, after)
    assert critic_losses[-1] < critic_losses[0]

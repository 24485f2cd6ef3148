"""Continuous subpolicies: routing, the clipped-Normal/STOP distribution, the loss, the API by name."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl_sketch.envs import CliffEnv

from torchrl_sketch.modules import (
    ClippedNormalStop,
    ContinuousSketchActor,
    ContinuousSketchPolicy,
    RunningNorm,
    TaskMLPCritic,
    make_critic,
)
from torchrl_sketch.objectives import ContinuousSketchLoss
from torchrl_sketch.sketch import ContinuousSketchEnv

SYMBOLS = ["north", "east", "south", "west"]


def batch(n=16, in_dim=6, symbol=None, seed=0):
    g = torch.Generator().manual_seed(seed)
    sym = torch.randint(0, 4, (n,), generator=g) if symbol is None else torch.full((n,), symbol)
    return TensorDict(
        {"observation": torch.randn(n, in_dim, generator=g), "symbol": sym}, batch_size=[n]
    )


def test_routing_gives_no_gradient_to_other_subpolicies():
    torch.manual_seed(0)
    policy = ContinuousSketchPolicy(SYMBOLS, 6, 8, hidden=[5, 7])
    actor = ContinuousSketchActor(policy)
    td = actor(batch(symbol=2))
    assert (td["symbol"] == 2).all()
    actor.log_prob(td).sum().backward()
    for name, p in policy.stack.named_parameters():
        assert p.grad[2].abs().sum() > 0, name
        others = p.grad[[0, 1, 3]]
        assert others.abs().sum() == 0, name


def test_min_std_is_a_floor_under_the_torque_noise():
    torch.manual_seed(2)
    td = batch(n=12)
    policy = ContinuousSketchPolicy(SYMBOLS, 6, 3, hidden=4, log_std_init=-0.5, min_std=0.2)
    out = policy(td.clone())
    assert torch.allclose(out["scale"], torch.full_like(out["scale"], math.exp(-0.5)), atol=1e-6)
    out["scale"].sum().backward()  # the gradient reaches log_std through the floor
    assert policy.stack.log_std.grad.abs().sum() > 0
    with torch.no_grad():
        policy.stack.log_std.fill_(-30.0)  # what a collapsing policy would do
    assert torch.allclose(policy(td.clone())["scale"], torch.full((12, 3), 0.2))
    with pytest.raises(ValueError, match=r"min_std=0.7 must be in \[0, exp\(log_std_init\)\)"):
        ContinuousSketchPolicy(SYMBOLS, 6, 3, log_std_init=-0.5, min_std=0.7)


def test_routing_matches_each_subpolicy_alone_and_stop_bias():
    torch.manual_seed(1)
    policy = ContinuousSketchPolicy(SYMBOLS, 6, 3, hidden=4, activation="tanh")
    td = batch(n=30)
    out = policy(td.clone())
    m = policy.stack
    w1, w2, b1, b2 = m.weights[0], m.weights[1], m.biases[0], m.biases[1]
    for i in range(30):
        s = td["symbol"][i]
        h = torch.tanh(td["observation"][i] @ w1[s] + b1[s]) @ w2[s] + b2[s]
        assert torch.allclose(out["loc"][i], h[:3], atol=1e-6)
        assert torch.allclose(out["stop_logits"][i], h[3:], atol=1e-6)
        assert torch.allclose(out["scale"][i], m.log_std[s].exp())
    # STOP head at init: go bias 0, STOP bias -3, tiny last-layer weights
    assert torch.equal(b2[:, 3:], torch.tensor([[0.0, -3.0]]).expand(4, 2))
    p_stop = torch.softmax(out["stop_logits"], -1)[:, 1]
    assert torch.allclose(p_stop, torch.full_like(p_stop, 1 / (1 + math.e**3)), atol=0.02)


def test_joint_log_prob_equals_hand_computation():
    loc = torch.tensor([[0.2, -0.5, 0.9], [0.0, 0.3, -0.7]])
    scale = torch.tensor([[0.5, 0.4, 0.3], [1.0, 0.2, 0.6]])
    logits = torch.tensor([[0.3, -1.0], [-2.0, 0.5]])
    dist = ClippedNormalStop(loc, scale, logits)
    action = torch.tensor([[0.1, -1.0, 1.0], [0.4, 0.9, -0.2]])  # row 0: two torques at bounds
    stop = torch.tensor([0, 1])

    def phi(x):  # standard normal CDF
        return 0.5 * (1 + math.erf(x / math.sqrt(2)))

    def log_n(a, m, s):
        return -0.5 * ((a - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)

    lp_stop0 = logits[0, 0] - torch.logsumexp(logits[0], 0)
    lp_a0 = (
        log_n(0.1, 0.2, 0.5)
        + math.log(phi((-1.0 + 0.5) / 0.4))  # P(a <= -1)
        + math.log(1 - phi((1.0 - 0.9) / 0.3))  # P(a >= 1)
    )
    lp_stop1 = logits[1, 1] - torch.logsumexp(logits[1], 0)  # STOP: the torques do not count
    got = dist.log_prob(action, stop)
    assert torch.allclose(got, torch.stack([lp_stop0 + lp_a0, lp_stop1]).float(), atol=1e-5)
    # the entropy: H(stop) + p(go) * H(Normal)
    p = torch.softmax(logits, -1)
    h = -(p * p.log()).sum(-1) + p[:, 0] * torch.distributions.Normal(loc, scale).entropy().sum(-1)
    assert torch.allclose(dist.entropy(), h, atol=1e-5)


def test_samples_stay_in_bounds_and_follow_the_distribution():
    torch.manual_seed(2)
    n = 20000
    loc = torch.tensor([[0.8, -0.2]]).expand(n, 2)
    scale = torch.tensor([[0.5, 0.1]]).expand(n, 2)
    dist = ClippedNormalStop(loc, scale, torch.tensor([[0.0, -3.0]]).expand(n, 2))
    a, stop = dist.sample()
    assert a.min() >= -1 and a.max() <= 1 and stop.dtype == torch.long
    p_top = 1 - 0.5 * (1 + math.erf((1 - 0.8) / 0.5 / math.sqrt(2)))  # mass clipped at +1
    assert abs(float((a[:, 0] == 1).float().mean()) - p_top) < 0.015
    assert abs(float(stop.float().mean()) - 1 / (1 + math.e**3)) < 0.006
    mode_a, mode_stop = dist.mode
    assert torch.equal(mode_a, loc.clamp(-1, 1)) and (mode_stop == 0).all()


def test_actor_writes_action_stop_log_prob_and_takes_the_mode_when_deterministic():
    torch.manual_seed(3)
    actor = ContinuousSketchActor(ContinuousSketchPolicy(SYMBOLS, 6, 8))
    td = actor(batch())
    assert td["action"].shape == (16, 8) and td["stop"].shape == (16,)
    assert torch.allclose(td["action_log_prob"], actor.log_prob(td))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        det = actor(batch())
    assert torch.equal(det["action"], actor.get_dist(det).loc.clamp(-1, 1).detach())
    assert (det["stop"] == 0).all()  # the likelier flag: go (STOP bias -3)
    assert not torch.equal(td["action"], actor(batch())["action"])  # sampling differs


def test_forced_stops_are_masked_and_ppo_ratio_is_one_on_policy():
    torch.manual_seed(4)
    policy = ContinuousSketchPolicy(SYMBOLS, 6, 8, hidden=8)
    actor = ContinuousSketchActor(policy)
    critic = make_critic("task+state", 6, 2)
    td = actor(batch(n=10))
    td["task"] = torch.zeros(10, dtype=torch.long)
    td["force_stop"] = torch.arange(10) % 3 == 0  # rows 0, 3, 6, 9 forced
    td["advantage"] = torch.randn(10, 1)
    td["value_target"] = torch.randn(10, 1)
    loss = ContinuousSketchLoss(actor, critic, clip_epsilon=0.2, entropy_coef=0.0)
    out = loss(td.clone())
    assert out["n_trained"] == 6
    # by hand over the 6 kept rows (on-policy: ratio 1, so the clipped surrogate is -mean(adv))
    keep = ~td["force_stop"]
    assert torch.allclose(out["loss_actor"], -td["advantage"][keep].mean(), atol=1e-5)
    # a forced row gets no gradient: changing its action changes nothing
    td2 = td.clone()
    td2["action"][0] = -td2["action"][0]
    td2["stop"][0] = 1 - td2["stop"][0]
    out2 = loss(td2)
    assert torch.allclose(out2["loss_actor"], out["loss_actor"])
    out["loss_actor"].backward()
    g = [p.grad.clone() for p in policy.stack.parameters()]
    policy.zero_grad()
    plain = ContinuousSketchLoss(actor, critic)  # eq. 2: -mean log pi * adv over kept rows
    plain(td.clone())["loss_actor"].backward()
    lp = actor.log_prob(td)
    policy_grad = torch.autograd.grad(-(lp[keep] * td["advantage"][keep, 0]).mean(),
                                      list(policy.stack.parameters()))  # fmt: skip
    for p, want in zip(policy.stack.parameters(), policy_grad):
        assert torch.allclose(p.grad, want, atol=1e-6)
    assert any(x.abs().sum() > 0 for x in g)
    assert "stop" in loss.in_keys


def test_gae_through_the_mlp_critic_and_shared_norm():
    torch.manual_seed(5)
    norm = RunningNorm(56)
    env = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0, n_threads=1))
    policy = ContinuousSketchPolicy(env.symbols, 56, 8, norm=norm)
    critic = TaskMLPCritic(56, len(env.task_names), [16], norm=norm)
    from tensordict.nn import TensorDictModule

    critic = TensorDictModule(critic, ["observation", "task"], ["state_value"])
    loss = ContinuousSketchLoss(
        ContinuousSketchActor(policy), critic, clip_epsilon=0.2, gamma=0.99, lmbda=0.95
    )
    loss.make_value_estimator()
    with torch.no_grad():
        data = env.rollout(12, loss.actor_network, break_when_any_done=False)
    out = loss(data)
    (out["loss_actor"] + out["loss_critic"]).backward()
    assert data["advantage"].shape == (2, 12, 1) and torch.isfinite(out["loss_critic"])
    norm.update(data["observation"])
    x = data["observation"].reshape(-1, 56)
    assert torch.allclose(norm.mean.float(), x.mean(0), atol=1e-4)
    assert critic.module.norm is policy.norm


def test_subpolicies_save_load_freeze_by_name(tmp_path):
    torch.manual_seed(6)
    a = ContinuousSketchPolicy(SYMBOLS, 6, 8, hidden=4)
    b = ContinuousSketchPolicy(SYMBOLS, 6, 8, hidden=4)
    a.norm.update(torch.randn(50, 6) * 3 + 1)
    a.save_subpolicies(tmp_path / "subs.pt", ["east"])
    assert b.load_subpolicies(tmp_path / "subs.pt") == ["east"]
    for k, v in a.subpolicy_state("east").items():
        assert torch.equal(b.subpolicy_state("east")[k], v), k
    assert not torch.equal(
        b.subpolicy_state("north")["weights.0"], a.subpolicy_state("north")["weights.0"]
    )
    assert torch.equal(b.norm.mean, a.norm.mean)  # the statistics the subpolicy was trained on
    b.freeze("north", "south", "west")
    actor = ContinuousSketchActor(b)
    td = actor(batch(n=40, seed=1))
    actor.log_prob(td).sum().backward()
    assert b.stack.weights[0].grad[0].abs().sum() == 0 and b.stack.log_std.grad[2].abs().sum() == 0
    assert b.stack.weights[0].grad[1].abs().sum() > 0 and b.stack.log_std.grad[1].abs().sum() > 0
    with pytest.raises(ValueError, match="unknown symbol 'up'"):
        b.freeze("up")
    with pytest.raises(ValueError, match=r"holds no subpolicy for \['west'\]"):
        b.load_subpolicies(tmp_path / "subs.pt", ["west"])
    with pytest.raises(ValueError, match="weights.0 has shape"):
        ContinuousSketchPolicy(SYMBOLS, 6, 8, hidden=5).load_subpolicies(tmp_path / "subs.pt")

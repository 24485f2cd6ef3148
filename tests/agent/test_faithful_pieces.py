"""The authors' optimisation details (torchrl_sketch/optim.py) and the Monte Carlo advantage
(torchrl_sketch/objectives/returns.py)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import LossModule

from torchrl_sketch.modules.critic import make_critic, make_mlp_critic
from torchrl_sketch.modules.gaussian import ContinuousSubpolicyStack
from torchrl_sketch.modules.norm import RunningNorm
from torchrl_sketch.modules.policy import SketchPolicy, make_actor
from torchrl_sketch.objectives import SketchActorCriticLoss
from torchrl_sketch.objectives.returns import MonteCarloAdvantage
from torchrl_sketch.optim import (
    TFRMSprop,
    init_unit_scaling_,
    rescale_by_squared_norm_,
    uniform_unit_scaling_,
)


def grads(n_steps, shape=(3, 4), seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(shape, generator=g) * 3 for _ in range(n_steps)]


def tf_reference(p0, gs, lr, decay=0.9, momentum=0.0, eps=1e-10):
    """TF1's RMSProp by its formula, in float64: ms from ones, epsilon inside the root."""
    p, ms, mom = p0.double().clone(), torch.ones_like(p0, dtype=torch.float64), 0.0
    for g in gs:
        g = g.double()
        ms = decay * ms + (1 - decay) * g * g
        mom = momentum * mom + lr * g / torch.sqrt(ms + eps)
        p = p - mom
    return p


@pytest.mark.parametrize("momentum", [0.0, 0.5])
def test_tf_rmsprop_follows_tf1s_formula_and_not_torchs(momentum):
    p0 = torch.randn(3, 4, generator=torch.Generator().manual_seed(1))
    p = nn.Parameter(p0.clone())
    opt = TFRMSprop([p], lr=0.01, momentum=momentum)
    gs = grads(5)
    for g in gs:
        p.grad = g.clone()
        opt.step()
    want = tf_reference(p0, gs, 0.01, momentum=momentum)
    assert torch.allclose(p.double(), want, rtol=0, atol=1e-6)

    # PyTorch's (zero accumulator, epsilon outside the root) steps lr * sign(g) / sqrt(0.1)
    # at first, TF1's lr * g / sqrt(0.9 + 0.1 g^2): far smaller for gradients under 1
    small = [g * 0.1 for g in gs[:1]]
    q = nn.Parameter(p0.clone())
    ref = torch.optim.RMSprop([q], lr=0.01, alpha=0.9, eps=1e-10, momentum=momentum)
    q.grad = small[0].clone()
    ref.step()
    assert torch.allclose((q.detach() - p0).abs(), torch.full_like(p0, 0.01 / 0.1**0.5))
    tf_step = (tf_reference(p0, small, 0.01, momentum=momentum) - p0).abs()
    assert ((q.detach() - p0).abs() > 2 * tf_step).all()


def test_tf_rmsprop_compiled_pass_rounds_as_torchs_ops(monkeypatch):
    # the one-pass mean-square update (numba) against the tensor expression it replaced
    from torchrl_sketch import optim

    if not optim.HAVE_NUMBA:
        pytest.skip("the compiled pass needs numba")
    gen = torch.Generator().manual_seed(3)
    p0 = torch.randn(200_000, generator=gen) * 0.1
    gs = [torch.randn(200_000, generator=gen) * torch.rand(200_000, generator=gen) ** 4
          for _ in range(4)]  # fmt: skip
    out = []
    for fused in (True, False):
        monkeypatch.setattr(optim, "_fusable", lambda g, ms, f=fused: f)
        p = nn.Parameter(p0.clone())
        opt = TFRMSprop([p], lr=0.01, decay=0.9)
        for g in gs:
            p.grad = g.clone()
            opt.step()
        out.append((p.detach().clone(), opt.state[p]["ms"].clone()))
    assert torch.equal(out[0][0], out[1][0]) and torch.equal(out[0][1], out[1][1])


def test_tf_rmsprop_resumes_exactly_from_its_state_dict():
    gs = grads(4)
    a = nn.Parameter(torch.zeros(3, 4))
    opt = TFRMSprop([a], lr=0.01)
    for g in gs:
        a.grad = g.clone()
        opt.step()
    b = nn.Parameter(torch.zeros(3, 4))
    first = TFRMSprop([b], lr=0.01)
    for g in gs[:2]:
        b.grad = g.clone()
        first.step()
    resumed = TFRMSprop([b], lr=0.01)
    resumed.load_state_dict(first.state_dict())
    assert resumed.state[b]["step"] == 2
    for g in gs[2:]:
        b.grad = g.clone()
        resumed.step()
    assert torch.equal(a, b)


def test_tf_rmsprop_refuses_bad_settings():
    p = [nn.Parameter(torch.zeros(1))]
    with pytest.raises(ValueError, match="decay=1.0"):
        TFRMSprop(p, decay=1.0)
    with pytest.raises(ValueError, match="lr=-1"):
        TFRMSprop(p, lr=-1)


def test_rescaling_divides_by_the_squared_global_norm():
    a, b, c = (nn.Parameter(torch.zeros(2)) for _ in range(3))
    a.grad, b.grad = torch.tensor([1.0, 1.0]), torch.tensor([1.0, 1.0])  # sq = 4, norm = 2
    sq = rescale_by_squared_norm_([a, b, c])
    assert sq.item() == 4.0 and c.grad is None
    assert a.grad.tolist() == b.grad.tolist() == [0.25, 0.25]  # 1 / sq, not 1 / norm
    a.grad = torch.tensor([0.3, -0.4])  # sq = 0.25 < 1: unchanged
    assert math.isclose(rescale_by_squared_norm_(a).item(), 0.25, rel_tol=1e-6)
    assert torch.equal(a.grad, torch.tensor([0.3, -0.4]))
    a.grad = torch.zeros(2)
    assert rescale_by_squared_norm_(a).item() == 0.0 and torch.equal(a.grad, torch.zeros(2))


def check_unit_scaling(w, fan_in, factor=1.43):
    limit = factor * math.sqrt(3 / fan_in)
    assert w.abs().max() <= limit and w.abs().max() > 0.95 * limit
    assert math.isclose(w.std().item(), factor / math.sqrt(fan_in), rel_tol=0.05)


def test_unit_scaling_bounds_and_std_of_a_linear_weight():
    w = torch.empty(300, 400)  # nn.Linear(400, 300)'s weight: fan_in = 400
    uniform_unit_scaling_(w, generator=torch.Generator().manual_seed(0))
    check_unit_scaling(w, 400)
    with pytest.raises(ValueError, match="fan_in"):
        uniform_unit_scaling_(torch.empty(5))


def test_unit_scaling_of_the_agents_modules():
    torch.manual_seed(0)
    policy = SketchPolicy(["a", "b", "c"], 200, 6, hidden=128, stop_bias=-3.0)
    names = init_unit_scaling_(policy, strict=True)
    s = policy.stack
    assert sorted(names) == ["module.b1", "module.b2", "module.w1", "module.w2"]
    for k in range(3):  # each symbol's (in, out) matrix on its own
        check_unit_scaling(s.w1[k], 200)
        check_unit_scaling(s.w2[k], 128)
    assert not s.b1.any() and not s.b2[:, :-1].any() and (s.b2[:, -1] == -3.0).all()

    critic = make_critic("task+state", 300, 4)  # (task, in) rows, each an (in, 1) matrix
    init_unit_scaling_(critic, strict=True)
    check_unit_scaling(critic.module.weight, 300)
    assert not critic.module.bias.any()

    mlp = make_mlp_critic(200, 3, [256], norm=RunningNorm(200, enabled=False), sparse=True)
    init_unit_scaling_(mlp, strict=True)
    check_unit_scaling(mlp.module.first_weight, 200)  # stored (in, hidden): fan_in = shape[0]
    check_unit_scaling(mlp.module.net[-1].weight, 256)

    cont = ContinuousSubpolicyStack(2, 100, 4, hidden=[64], log_std_init=-0.5)
    init_unit_scaling_(cont, strict=True)
    check_unit_scaling(cont.weights[0][0], 100)
    assert (cont.biases[-1][:, 5] == -3.0).all() and torch.allclose(
        cont.log_std, torch.full_like(cont.log_std, -0.5)
    )
    with pytest.raises(ValueError, match="no rule"):
        init_unit_scaling_(nn.Embedding(3, 2), strict=True)


def batch(n=6, in_dim=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.rand(n, in_dim, generator=g),
            "task": torch.randint(0, 2, (n,), generator=g),
            "symbol": torch.randint(0, 2, (n,), generator=g),
            "action": torch.randint(0, 4, (n,), generator=g),
            "force_stop": torch.zeros(n, dtype=torch.bool),
            "value_target": torch.rand(n, 1, generator=g),
        },
        batch_size=[n],
    )


def random_critic(in_dim=3):
    critic = make_critic("task+state", in_dim, n_tasks=2)
    with torch.no_grad():
        for p in critic.parameters():
            p.uniform_(-0.5, 0.5)
    return critic


def test_mc_advantage_is_the_return_minus_the_critic():
    critic, td = random_critic(), batch()
    value = critic(td.clone())["state_value"]
    target = td["value_target"].clone()
    out = MonteCarloAdvantage(value_network=critic, value_chunk_size=4)(td)
    assert torch.allclose(out["advantage"], target - value)
    assert torch.equal(out["value_target"], target) and not out["advantage"].requires_grad
    with pytest.raises(KeyError, match="value_target"):
        MonteCarloAdvantage(value_network=critic)(td.exclude("value_target", "advantage"))
    with pytest.raises(TypeError, match="gamma"):
        MonteCarloAdvantage(value_network=critic, gamma=0.9)


def test_mc_advantage_in_the_sketch_loss_and_its_keys():
    critic, td = random_critic(), batch()
    loss = SketchActorCriticLoss(make_actor(SketchPolicy(["x", "y"], 3, 4, hidden=5)), critic)
    # TorchRL's instance path (SketchActorCriticLoss.make_value_estimator takes only enums)
    LossModule.make_value_estimator(loss, MonteCarloAdvantage(value_network=critic))
    loss._forward_value_estimator_keys()
    assert isinstance(loss.value_estimator, MonteCarloAdvantage)
    out = loss(td.clone())
    want = (td["value_target"] - critic(td.clone())["state_value"]).mean()
    assert torch.allclose(out["advantage_mean"], want)
    loss.set_keys(value_target="mc_return")  # the estimator follows the loss's keys
    assert loss.value_estimator.tensor_keys.value_target == "mc_return"
    renamed = td.clone().rename_key_("value_target", "mc_return")
    assert torch.allclose(loss(renamed)["advantage_mean"], want)

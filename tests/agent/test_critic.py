"""Task-conditioned critics: the variants, per sketch position, dense and sparse, linear and MLP."""

from __future__ import annotations

import pytest
import torch
from helpers import with_nonzeros
from tensordict import TensorDict

from torchrl_sketch.modules.critic import CRITICS, make_critic
from torchrl_sketch.modules.policy import SketchPolicy


@pytest.mark.parametrize("variant", ["task+state", "state"])
def test_sparse_critic_equals_dense_and_uint8_observations(variant):
    torch.manual_seed(2)
    dense = make_critic(variant, 12, 3)
    sparse = make_critic(variant, 12, 3, sparse=True)
    with torch.no_grad():
        dense.module.weight.normal_()
        dense.module.bias.normal_()
    sparse.load_state_dict(dense.state_dict())
    obs = ((torch.rand(40, 12) > 0.6) * torch.randint(1, 4, (40, 12))).to(torch.uint8)
    obs[3] = 0  # a row without any feature
    td = TensorDict({"observation": obs, "task": torch.randint(0, 3, (40,))}, batch_size=[40])
    want = dense(td.clone())["state_value"]
    assert sparse.in_keys == ["observation_index", "observation_value", "task"]
    got = sparse(with_nonzeros(td.clone()))["state_value"]
    assert got.shape == (40, 1) and torch.allclose(got, want, atol=1e-5)
    got.sum().backward()
    want.sum().backward()  # accumulates into the dense critic's own parameters
    assert torch.allclose(sparse.module.weight.grad, dense.module.weight.grad, atol=1e-5)
    policy = SketchPolicy(["a", "b", "c"], 12, 5, hidden=8, first_layer="sparse")
    td["symbol"] = torch.randint(0, 3, (40,))
    as_float = with_nonzeros(td.clone().set("observation", obs.float()))
    assert torch.equal(policy(with_nonzeros(td.clone()))["logits"], policy(as_float)["logits"])


@pytest.mark.parametrize("variant", CRITICS)
@pytest.mark.parametrize("sparse", [False, True])
def test_per_step_critic_keeps_one_function_per_sketch_position(variant, sparse):
    torch.manual_seed(4)
    critic = make_critic(variant, 12, 3, sparse=sparse, n_steps=4)
    features = ["observation_index", "observation_value"] if sparse else ["observation"]
    assert critic.in_keys == [*features, "task", "sketch_step"]
    m = critic.module
    with torch.no_grad():
        m.weight.normal_()
        m.bias.normal_()
    obs = (torch.rand(30, 12) > 0.5).float()
    task = torch.randint(0, 3, (30,))
    step = torch.randint(0, 6, (30,))  # positions past n_steps share the last copy
    td = TensorDict({"observation": obs, "task": task, "sketch_step": step}, batch_size=[30])
    td = with_nonzeros(td)
    got = critic(td)["state_value"].squeeze(-1)
    g = (task if variant in ("task+state", "task") else torch.zeros_like(task)) * 4
    g = g + step.clamp_max(3)
    want = m.bias[g] + ((obs * m.weight[g]).sum(1) if m.weight.shape[1] else 0)
    assert torch.allclose(got, want, atol=1e-5)
    # a sample trains its own (task, position) function only
    m.zero_grad()
    critic(td[:1])["state_value"].sum().backward()
    touched = (m.bias.grad != 0).nonzero().squeeze(-1).tolist()
    assert touched == [int(g[0])]
    with pytest.raises(ValueError, match="needs the sketch_step"):
        m(*[td[k] for k in features], task)
    with pytest.raises(ValueError, match="n_steps=0"):
        make_critic(variant, 12, 3, n_steps=0)


def test_sparse_mlp_critic_equals_the_dense_one():
    from torchrl_sketch.modules import RunningNorm, TaskMLPCritic

    torch.manual_seed(5)
    dense = TaskMLPCritic(16, 3, [8, 8], norm=RunningNorm(16, enabled=False), n_steps=2)
    sparse = TaskMLPCritic(
        16, 3, [8, 8], norm=RunningNorm(16, enabled=False), n_steps=2, sparse=True
    )
    with torch.no_grad():
        sparse.first_weight.copy_(dense.net[0].weight.t())
        sparse.first_bias.copy_(dense.net[0].bias)
        for a, b in zip(sparse.net[1:], dense.net[2:]):
            if isinstance(a, torch.nn.Linear):
                a.weight.copy_(b.weight)
                a.bias.copy_(b.bias)
    obs = ((torch.rand(25, 16) > 0.7) * torch.randint(1, 3, (25, 16))).to(torch.uint8)
    task, step = torch.randint(0, 3, (25,)), torch.randint(0, 2, (25,))
    td = with_nonzeros(TensorDict({"observation": obs}, batch_size=[25]))
    index, value = td["observation_index"], td["observation_value"]
    want, got = dense(obs.float(), task, step), sparse(index, value, task, step)
    assert got.shape == (25, 1) and torch.allclose(got, want, atol=1e-5)
    got.sum().backward()
    want.sum().backward()
    assert torch.allclose(sparse.first_weight.grad, dense.net[0].weight.grad.t(), atol=1e-5)
    with pytest.raises(ValueError, match="disabled norm"):
        TaskMLPCritic(16, 3, [8], sparse=True)

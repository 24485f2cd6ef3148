"""Discrete subpolicies routed by symbol: gradients, routing, the sparse first layer, the API by name."""

from __future__ import annotations

import pytest
import torch
from helpers import with_nonzeros
from tensordict import TensorDict

from torchrl_sketch.modules.policy import SketchPolicy

SYMBOLS = ["a", "b", "c"]


@pytest.mark.parametrize("first_layer", ["dense", "sparse"])
def test_routing_gives_no_gradient_to_other_subpolicies(first_layer):
    torch.manual_seed(0)
    policy = SketchPolicy(SYMBOLS, 10, 4, hidden=8, first_layer=first_layer)
    obs = (torch.rand(32, 10) > 0.6).float()
    td = TensorDict({"observation": obs, "symbol": torch.full((32,), 1)}, batch_size=[32])
    policy(with_nonzeros(td))["logits"].pow(2).sum().backward()
    m = policy.stack
    for p in (m.w1, m.b1, m.w2, m.b2):
        assert p.grad[1].abs().sum() > 0
        assert p.grad[0].abs().sum() == 0 and p.grad[2].abs().sum() == 0


def test_routing_matches_each_subpolicy_alone_and_sparse_equals_dense():
    torch.manual_seed(1)
    dense = SketchPolicy(SYMBOLS, 12, 5, hidden=16)
    sparse = SketchPolicy(SYMBOLS, 12, 5, hidden=16, first_layer="sparse")
    sparse.load_state_dict(dense.state_dict())
    obs = (torch.rand(50, 12) > 0.5).float() * torch.randint(1, 3, (50, 12))
    sym = torch.randint(0, 3, (50,))
    td = TensorDict({"observation": obs, "symbol": sym}, batch_size=[50])
    out = dense(td.clone())["logits"]
    m = dense.stack
    for i in range(50):
        s = sym[i]
        h = torch.relu(obs[i] @ m.w1[s] + m.b1[s])
        assert torch.allclose(out[i], h @ m.w2[s] + m.b2[s], atol=1e-5)
    assert sparse.in_keys == ["observation_index", "observation_value", "symbol"]
    assert torch.allclose(sparse(with_nonzeros(td.clone()))["logits"], out, atol=1e-5)
    padded = sparse(with_nonzeros(td.clone(), width=12))["logits"]  # padding adds exactly 0
    assert torch.equal(padded, sparse(with_nonzeros(td.clone()))["logits"])
    assert torch.allclose(m.b2[:, -1], torch.full((3,), -3.0))  # STOP bias


def test_subpolicies_save_load_freeze(tmp_path):
    a, b = SketchPolicy(SYMBOLS, 6, 3, hidden=4), SketchPolicy(SYMBOLS, 6, 3, hidden=4)
    a.save_subpolicies(tmp_path / "subs.pt", ["b"])
    b.load_subpolicies(tmp_path / "subs.pt")
    assert torch.equal(b.subpolicy_state("b")["w1"], a.subpolicy_state("b")["w1"])
    assert not torch.equal(b.subpolicy_state("a")["w1"], a.subpolicy_state("a")["w1"])
    b.freeze("a", "c")
    td = TensorDict(
        {"observation": torch.rand(9, 6), "symbol": torch.arange(9) % 3}, batch_size=[9]
    )
    b(td)["logits"].sum().backward()
    assert b.stack.w1.grad[0].abs().sum() == 0 and b.stack.w1.grad[1].abs().sum() > 0
    with pytest.raises(ValueError, match="unknown symbol 'z'"):
        b.freeze("z")
    with pytest.raises(ValueError, match=r"holds no subpolicy for \['c'\]"):
        b.load_subpolicies(tmp_path / "subs.pt", ["c"])


def test_categorical_actor_samples_the_logits_distribution_and_writes_the_parents_entries():
    from torch.distributions import Categorical
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules import ProbabilisticActor

    from torchrl_sketch.modules.policy import CategoricalActor, make_actor

    policy = SketchPolicy(SYMBOLS, 12, 5, hidden=16)
    actor = make_actor(policy)
    assert isinstance(actor, CategoricalActor)
    parent = ProbabilisticActor(policy, in_keys=["logits"], out_keys=["action"],
                                distribution_class=Categorical, return_log_prob=True)  # fmt: skip
    n = 40_000
    td = TensorDict({"observation": torch.randn(n, 12), "symbol": torch.randint(0, 3, (n,))}, [n])
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        ours, theirs = actor(td.clone()), parent(td.clone())
    assert set(ours.keys()) == set(theirs.keys())
    dist = parent.get_dist(ours)
    assert torch.allclose(ours["action_log_prob"], dist.log_prob(ours["action"]), atol=1e-5)
    # the empirical action frequencies match the softmax, on average over the rows
    freq = torch.bincount(ours["action"], minlength=5).float() / n
    assert torch.allclose(freq, dist.probs.mean(0), atol=0.01)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(actor(td.clone())["action"], ours["logits"].argmax(-1))


@pytest.mark.parametrize("symbols,blocks", [(4, 1), (6, 3), (3, 3), (1, 1)])
def test_dense_routed_is_each_rows_own_symbol_within_its_block(symbols, blocks):
    # every symbol of a row's block in one product, then the row's own: each row's logits as
    # its symbol's MLP alone gives them (to the last bits of the sums), with gradients
    from torchrl_sketch.modules.policy import SubpolicyStack

    torch.manual_seed(0)
    stack = SubpolicyStack(symbols, 7, 5, hidden=16, stop_bias=None)
    n, per = 12, symbols // blocks
    x = torch.randn(n, 7)
    sym = torch.randint(per, (n,)) + torch.arange(n) // (n // blocks) * per
    out = stack.dense_routed(x, None if per == 1 else sym, blocks)
    alone = torch.stack([stack.dense_mlp(x[i : i + 1], int(sym[i]))[0] for i in range(n)])
    torch.testing.assert_close(out, alone, rtol=0, atol=1e-5)
    out.sum().backward()
    used = torch.zeros(symbols, dtype=torch.bool).index_fill_(0, sym, True)
    assert (stack.w1.grad.flatten(1).abs().sum(1) > 0).eq(used).all()  # no other symbol's
    with pytest.raises(ValueError, match="expected equal blocks"):
        stack.dense_routed(x[:-1], sym[:-1], blocks if blocks > 1 else 5)

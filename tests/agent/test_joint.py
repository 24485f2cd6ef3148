"""The Joint baseline (paper §4.3 (d)): one policy over the features and the sketch's encoding."""

from __future__ import annotations

import torch

from tests.helpers import assert_resume_exact, cliff_cfg
from torchrl_sketch.modules.joint import JointNet, SketchEncoding
from torchrl_sketch.modules.sparse import embedding_sum
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.builders import make_sketch_env


def cfg(**over):
    base = {"seed": 3, "threads": 1, "agent": {"name": "joint"}, "env": {"n_envs": 8},
            "collector": {"frames_per_batch": 80, "max_updates": 2},
            "eval": {"every": 0}, "logger": {"backend": "none"}, "checkpoint": {"every": 0}}  # fmt: skip
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return base


def test_the_encoding_is_a_one_hot_symbol_per_position_and_a_one_hot_position():
    enc = SketchEncoding(n_symbols=4, max_len=3)
    rows = enc.dense(torch.tensor([[1, 0, 4], [3, 4, 4]]), torch.tensor([2, 0]))
    want = torch.zeros(2, 15)
    want[0, [0 * 4 + 1, 1 * 4 + 0, 12 + 2]] = 1  # symbols 1, 0 then padding; position 2
    want[1, [0 * 4 + 3, 12 + 0]] = 1
    assert torch.equal(rows, want)
    index, value = enc.index(torch.tensor([[1, 0, 4]]), torch.tensor([7]))  # clamped position
    assert torch.equal(
        torch.zeros(1, 15).scatter_add_(1, index, value),
        enc.dense(torch.tensor([[1, 0, 4]]), torch.tensor([2])),
    )


def _logits(trainer, td):
    return trainer.policy(td.clone())["logits"]


def test_the_output_follows_the_sketch_encoding_and_ignores_the_symbol():
    for layer in ("dense", "sparse"):
        t = Trainer(cfg(agent={"name": "joint", "first_layer": layer}))
        assert not hasattr(t.policy, "symbols")  # no routing table: one network
        td = t.env.reset()
        base = _logits(t, td)
        other = td.clone()
        other["symbol"] = (td["symbol"] + 1) % len(t.env.symbols)
        assert torch.equal(_logits(t, other), base)
        moved = td.clone()
        moved["sketch_step"] = td["sketch_step"] + 1
        assert not torch.allclose(_logits(t, moved), base)
        swapped = td.clone()
        swapped["sketch"] = td["sketch"].flip(0)  # another row's sketch
        changed = (td["sketch"] != swapped["sketch"]).any(-1)
        assert changed.any()
        diff = (_logits(t, swapped) - base).abs().sum(-1)
        assert bool((diff[changed] > 0).all()) and bool((diff[~changed] == 0).all())


def test_sparse_and_dense_first_layers_are_the_same_function():
    dense = Trainer(cfg(agent={"name": "joint", "first_layer": "dense"}))
    sparse = Trainer(cfg(agent={"name": "joint", "first_layer": "sparse"}))
    sparse.policy.load_state_dict(dense.policy.state_dict())
    td = sparse.env.reset()
    torch.testing.assert_close(_logits(sparse, td), _logits(dense, td))


def test_the_encoding_goes_right_after_each_rows_last_non_zero_and_sums_the_same_bits():
    index = torch.tensor([[3, 5, 0, 0], [1, 0, 0, 0], [2, 4, 6, 7]], dtype=torch.int16)
    value = torch.tensor([[1, 2, 0, 0], [0, 0, 0, 0], [1, 0, 3, 1]], dtype=torch.uint8)
    extra_index, extra_value = torch.tensor([[8, 9]] * 3), torch.tensor([[1.0, 0.0]] * 3)
    wide_index, wide_value = JointNet._append(index, value, extra_index, extra_value)
    assert wide_index.tolist() == [[3, 5, 8, 9, 0, 0], [8, 9, 0, 0, 0, 0], [2, 4, 6, 7, 8, 9]]
    assert wide_value.tolist() == [[1, 2, 1, 0, 0, 0], [1, 0, 0, 0, 0, 0], [1, 0, 3, 1, 1, 0]]
    table, bias = torch.randn(10, 33), torch.randn(1, 33)
    appended = (
        torch.cat([index.long(), extra_index], 1),
        torch.cat([value.float(), extra_value], 1),
    )
    assert torch.equal(embedding_sum(*appended, table, None, bias),
                       embedding_sum(wide_index, wide_value, table, None, bias))  # fmt: skip


def test_resume_is_exact(tmp_path):
    assert_resume_exact(cfg, tmp_path)


def test_the_cliff_world_gets_a_continuous_joint_policy():
    c = cliff_cfg(agent={"name": "joint", "hidden": [16], "critic_hidden": [16]})
    t = Trainer(c)
    summary = t.train()
    assert summary["updates"] == c["collector"]["max_updates"]
    env = make_sketch_env(t.cfg, 2, seed=1)
    td = t.actor(env.reset())
    assert td["action"].shape == (2, 8) and td["stop"].shape == (2,)
    other = td.clone()
    other["symbol"] = (td["symbol"] + 1) % len(env.symbols)
    torch.testing.assert_close(
        t.actor.get_dist(other).loc, t.actor.get_dist(td).loc, rtol=0, atol=0
    )

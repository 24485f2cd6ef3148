"""Stock TorchRL losses made correct on forced STOPs by DropForcedStops: their gradients equal
SketchActorCriticLoss's on the same batch, and differ without it."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv
from torchrl.objectives import A2CLoss, ClipPPOLoss
from torchrl_sketch.envs import CliffEnv, CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.modules import (
    ContinuousSketchActor,
    ContinuousSketchPolicy,
    SketchPolicy,
    make_actor,
    make_critic,
)
from torchrl_sketch.objectives import ContinuousSketchLoss, SketchActorCriticLoss
from torchrl_sketch.objectives.stock import DropForcedStops
from torchrl_sketch.sketch import ContinuousSketchEnv

ENT, CRIT = 0.01, 0.5  # non-default coefficients, so that a mismatched convention shows


@pytest.fixture(scope="module")
def craft():
    """4 crafting envs, 20 steps, subtask cap 3 (so some forced STOPs): actor, critic, batch."""
    torch.manual_seed(0)
    env = SketchEnv(CraftEnv(batch_size=[4], seed=0), max_subtask_steps=3)
    actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions, hidden=16))
    critic = make_critic("task+state", 1024, len(env.task_names))
    with torch.no_grad():
        critic.module.weight.normal_(0, 0.05)  # non-zero values, so the critic term has a gradient
        data = env.rollout(20, actor, break_when_any_done=False)
    forced = data["force_stop"]
    assert 0 < forced.sum() < forced.numel() // 2
    return env, actor, critic, data


def sketch_loss(actor, critic, clip=None):
    return SketchActorCriticLoss(
        actor, critic, entropy_coef=ENT, critic_coef=CRIT, clip_epsilon=clip
    )


def stock_loss(name, actor, critic):
    # the same terms: -mean log pi * adv (or PPO's clipped surrogate, ratio 1 on-policy),
    # critic_coeff * mean (v - target)^2 (no 1/2: torchrl's "l2" is the plain squared error),
    # -entropy_coeff * mean entropy
    kw = dict(entropy_coeff=ENT, critic_coeff=CRIT, loss_critic_type="l2")
    if name == "a2c":
        return A2CLoss(actor, critic, **kw)
    return ClipPPOLoss(actor, critic, clip_epsilon=0.2, normalize_advantage=False, **kw)


def term_grads(out, params, names):
    """Per term of ``out``, the gradient of every parameter (zeros where it has none)."""
    grads = {}
    for name in names:
        g = torch.autograd.grad(out[name], params, retain_graph=True, allow_unused=True)
        grads[name] = [torch.zeros_like(p) if x is None else x for p, x in zip(params, g)]
    return grads


def with_advantage(data, actor, critic):
    data = data.clone()
    with torch.no_grad():
        sketch_loss(actor, critic).value_estimator(data)  # GAE, lambda 1, gamma 0.9: on (env, time)
    return data


REF_TERMS = ("loss_actor", "loss_critic", "loss_entropy")
STOCK_TERMS = ("loss_objective", "loss_critic", "loss_entropy")


@pytest.mark.parametrize(("stock", "clip"), [("a2c", None), ("ppo", None), ("ppo", 0.2)])
@pytest.mark.parametrize("shape", ["env, time", "time"])
def test_stock_loss_on_kept_rows_has_the_sketch_loss_gradients(craft, stock, clip, shape):
    _, actor, critic, data = craft
    if shape == "time":
        data = data[int(data["force_stop"].sum(-1).argmax())]  # one env's trajectory, [T]
        assert data.batch_size == (20,) and data["force_stop"].any()
    data = with_advantage(data, actor, critic)
    params = [*actor.parameters(), *critic.parameters()]
    ref = sketch_loss(actor, critic, clip)(data.clone())
    want = term_grads(ref, params, REF_TERMS)

    kept = DropForcedStops()(data.clone())
    assert kept.batch_size == (int((~data["force_stop"]).sum()),)
    out = stock_loss(stock, actor, critic)(kept)
    got = term_grads(out, params, STOCK_TERMS)

    same_form = (stock == "a2c") == (clip is None)  # log pi * adv, or the ratio's surrogate
    for r, s in zip(REF_TERMS, STOCK_TERMS):
        if r != "loss_actor" or same_form:  # eq. 2's gradient, not its value, is the ratio's
            torch.testing.assert_close(out[s], ref[r], msg=f"{s} vs {r}")
        for p, g, w in zip(params, got[s], want[r]):
            torch.testing.assert_close(g, w, msg=f"{s} vs {r}, parameter of shape {p.shape}")
    assert all(any(g.abs().sum() > 0 for g in want[r]) for r in REF_TERMS)


@pytest.mark.parametrize("stock", ["a2c", "ppo"])
def test_without_dropping_stock_gradients_differ(craft, stock):
    _, actor, critic, data = craft
    data = with_advantage(data, actor, critic)
    params = [*actor.parameters(), *critic.parameters()]
    want = term_grads(sketch_loss(actor, critic)(data.clone()), params, REF_TERMS)
    # the whole batch, advantages as correct as above: the forced rows' actions get trained on
    got = term_grads(stock_loss(stock, actor, critic)(data.clone()), params, STOCK_TERMS)
    for r, s in zip(REF_TERMS, STOCK_TERMS):
        g, w = torch.cat([x.flatten() for x in got[s]]), torch.cat([x.flatten() for x in want[r]])
        assert (g - w).norm() > 0.01 * w.norm(), s  # off by more than 1%, every term


def test_kept_rows_keep_nested_entries_aligned(craft):
    _, actor, critic, data = craft
    data = with_advantage(data, actor, critic)
    key = ("sketch_layer", "force_stop")
    moved = data.clone()
    moved.set(key, moved.pop("force_stop").unsqueeze(-1))  # nested, with a trailing 1
    kept = DropForcedStops(force_stop_key=key)(moved)
    keep = ~data["force_stop"]
    assert not kept[key].any()
    for k in ["observation", "action", "advantage", ("next", "observation"), ("next", "reward")]:
        assert torch.equal(kept[k], data[k][keep]), k
    # the loss's own masking, keyed alike, sees the same rows either way
    loss = sketch_loss(actor, critic)
    loss.set_keys(force_stop=key)
    assert loss(moved.clone())["n_trained"] == loss(kept)["n_trained"] == keep.sum()


def test_all_forced_batch_is_empty_and_the_sketch_loss_is_zero(craft):
    _, actor, critic, data = craft
    data = with_advantage(data, actor, critic)
    data["force_stop"] = torch.ones_like(data["force_stop"])
    kept = DropForcedStops()(data)
    assert kept.batch_size == (0,) and set(kept.keys(True)) == set(data.keys(True))
    for td in (data, kept):
        out = sketch_loss(actor, critic)(td.clone())
        for k in REF_TERMS:
            assert out[k] == 0, k


def test_errors_name_the_missing_entry(craft):
    env, actor, critic, data = craft
    with pytest.raises(KeyError, match="'force_stop'.*force_stop_key="):
        DropForcedStops()(data.exclude("force_stop"))
    with pytest.raises(KeyError, match="'advantage'.*time-ordered batch"):
        DropForcedStops()(data.clone())
    with pytest.raises(KeyError, match=r"\('my', 'flag'\)"):
        DropForcedStops(force_stop_key=("my", "flag"), advantage_key=None)(data)
    bad = TensorDict(force_stop=torch.zeros(3, 2, dtype=torch.bool), batch_size=[3])
    with pytest.raises(ValueError, match=r"shape \(3, 2\).*shape \(3,\)"):
        DropForcedStops(advantage_key=None)(bad)
    bad = TensorDict(force_stop=torch.zeros(3, dtype=torch.long), batch_size=[3])
    with pytest.raises(TypeError, match="torch.int64, expected bool"):
        DropForcedStops(advantage_key=None)(bad)
    with pytest.raises(RuntimeError, match="no environment transform"):
        TransformedEnv(env, DropForcedStops()).reset()


def test_replay_buffer_and_collector_postproc_store_only_kept_rows(craft):
    env, actor, critic, data = craft
    ready = with_advantage(data, actor, critic)
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(1000), transform=DropForcedStops(), batch_size=16
    )
    buffer.extend(ready)
    assert len(buffer) == int((~data["force_stop"]).sum())
    assert not buffer.sample()["force_stop"].any()
    # as a postproc the advantage is computed on the collected (env, time) batch, then rows drop
    estimator = sketch_loss(actor, critic).value_estimator
    drop = DropForcedStops(value_estimator=estimator)
    assert torch.equal(drop(data.clone())["advantage"], ready["advantage"][~data["force_stop"]])
    collector = Collector(
        env,
        actor,
        frames_per_batch=80,
        total_frames=80,
        postproc=drop,
        auto_register_policy_transforms=False,
    )
    (batch,) = list(collector)
    collector.shutdown()
    assert batch.ndim == 1 and 0 < batch.numel() < 80
    assert not batch["force_stop"].any() and "advantage" in batch.keys()


def test_continuous_forced_stops_are_dropped_with_their_stop_flags():
    torch.manual_seed(1)
    env = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0, n_threads=1), max_subtask_steps=3)
    actor = ContinuousSketchActor(ContinuousSketchPolicy(env.symbols, 56, 8, hidden=8))
    critic = make_critic("task+state", 56, len(env.task_names))
    loss = ContinuousSketchLoss(actor, critic, entropy_coef=ENT, critic_coef=CRIT)
    with torch.no_grad():
        data = env.rollout(12, actor, break_when_any_done=False)
        loss.value_estimator(data)
    keep = ~data["force_stop"]
    assert 0 < keep.sum() < keep.numel()
    kept = DropForcedStops()(data.clone())
    assert torch.equal(kept["stop"], data["stop"][keep])
    assert torch.equal(kept["action"], data["action"][keep])
    params = list(actor.parameters()) + list(critic.parameters())
    want = term_grads(loss(data.clone()), params, REF_TERMS)
    got = term_grads(loss(kept), params, REF_TERMS)
    for r in REF_TERMS:
        for g, w in zip(got[r], want[r]):
            torch.testing.assert_close(g, w)

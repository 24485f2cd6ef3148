"""Modular agent: routing, loss gradients, curriculum, checkpoints, reuse in stock TorchRL."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch.distributions import Categorical
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.curriculum import CurriculumSampler
from torchrl_sketch.modules.critic import CRITICS, make_critic
from torchrl_sketch.modules.policy import SketchPolicy, make_actor
from torchrl_sketch.objectives import SketchActorCriticLoss
from torchrl_sketch.trainer import CheckpointError, Trainer, TrainingDiverged

SYMBOLS = ["a", "b", "c"]


def with_nonzeros(td: TensorDict, width: int | None = None) -> TensorDict:
    """Adds ``observation_index``/``observation_value`` as a world with ``emit_index`` writes
    them: each row's non-zero columns in ascending order, then padding (column 0, value 0)."""
    x = td["observation"]
    d = x.shape[-1]
    width = width or max(1, int((x != 0).sum(-1).max()))
    cols = torch.arange(d).expand_as(x)
    key = torch.where(x != 0, cols, d + cols).sort(-1).values[..., :width]
    pad = key >= d
    index = torch.where(pad, 0, key)
    value = torch.where(pad, 0.0, x.gather(-1, index).float())
    return td.set("observation_index", index).set("observation_value", value)


# ---------------------------------------------------------------------- routing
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
    policy = SketchPolicy(SYMBOLS, 12, 5, hidden=8, first_layer="sparse")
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


def test_trainer_per_step_critic_reads_the_sketch_step():
    trainer = Trainer(small_cfg(agent={"critic_per_step": True}, collector={"max_updates": 2}))
    assert trainer.critic.in_keys[-1] == "sketch_step"
    assert trainer.critic.module.bias.shape == (10 * trainer.env.max_sketch_len,)
    assert trainer.train()["updates"] == 2
    with pytest.raises(ValueError, match=r"'maybe'.*\n.*agent.critic_per_step"):
        Trainer(small_cfg(agent={"critic_per_step": "maybe"}))
    mlp = Trainer(
        small_cfg(
            agent={"critic_per_step": True, "critic_hidden": [8]}, collector={"max_updates": 2}
        )
    )
    assert mlp.critic.in_keys == ["observation_index", "observation_value", "task", "sketch_step"]
    before = [p.detach().clone() for p in mlp.critic.parameters()]
    assert mlp.train()["updates"] == 2
    assert any(not torch.equal(a, b) for a, b in zip(before, mlp.critic.parameters()))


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


# ---------------------------------------------------------------------- loss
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


# ---------------------------------------------------------------------- curriculum
def test_curriculum_probabilities_and_length_bound():
    cur = CurriculumSampler([2, 2, 3, 5], r_good=0.8, window=10, min_episodes=5)
    assert cur.l_max == 2
    assert torch.allclose(cur.probs(), torch.tensor([0.5, 0.5, 0.0, 0.0]))
    cur.record(torch.tensor([0] * 5), torch.tensor([1.0, 1.0, 1.0, 1.0, 0.0]))  # r_hat 0.8
    cur.record(torch.tensor([1] * 4), torch.tensor([1.0, 1.0, 0.0, 0.0]))  # r_hat 0.5
    w = torch.tensor([1 - 0.8 + 0.01, 1 - 0.5 + 0.01, 0, 0])
    assert torch.allclose(cur.probs(), w / w.sum())
    assert cur.l_max == 2  # task 1 has 4 < 5 episodes and r_hat 0.5
    cur.record(torch.tensor([1] * 6), torch.ones(6))  # task 1: 8 of its last 10 -> 0.8
    assert cur.r_hat[1].item() == pytest.approx(0.8)
    assert cur.l_max == 3  # min r_hat over active = 0.8 >= r_good: advance
    cur.record(torch.tensor([2] * 10), torch.ones(10))
    assert cur.l_max == 5  # length 4 has no task: skipped
    assert cur.probs()[3] > 0


def test_curriculum_does_not_advance_below_r_good_and_ablations():
    cur = CurriculumSampler([1, 2], r_good=0.8, window=10, min_episodes=10)
    cur.record(torch.zeros(10, dtype=torch.long), torch.tensor([1.0] * 7 + [0.0] * 3))
    assert cur.l_max == 1
    flat = CurriculumSampler([1, 2, 3], length_bound=False, weighting=False)
    assert torch.allclose(flat.probs(), torch.full((3,), 1 / 3))
    state = cur.state_dict()
    other = CurriculumSampler([1, 2], window=10, min_episodes=10)
    other.load_state_dict(state)
    assert torch.equal(other.r_hat, cur.r_hat)
    with pytest.raises(ValueError, match="does not fit"):
        CurriculumSampler([1, 3], window=10, min_episodes=10).load_state_dict(state)


def test_curriculum_reads_episodes_from_collected_batches():
    cur = CurriculumSampler([2, 2], window=4, min_episodes=1)
    batch = TensorDict(
        {
            "task": torch.tensor([[0, 0, 1]]),
            "next": {
                "done": torch.tensor([[[False], [True], [True]]]),
                "reward": torch.tensor([[[0.0], [1.0], [0.0]]]),
            },
        },
        batch_size=[1, 3],
    )
    assert cur.update(batch) == 2
    assert cur.r_hat.tolist() == [1.0, 0.0]


# ---------------------------------------------------------------------- trainer & checkpoints
def small_cfg(**over):
    cfg = {
        "seed": 3,
        "env": {"n_envs": 8},
        "collector": {"frames_per_batch": 80, "max_updates": 4},
        "eval": {"every": 0},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 2},
    }
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v) if isinstance(v, dict) else cfg.__setitem__(k, v)
    return cfg


def params(trainer):
    return torch.cat([p.detach().flatten() for p in trainer.params])


def test_resume_reproduces_an_uninterrupted_run(tmp_path):
    full = Trainer(small_cfg(), run_dir=tmp_path / "full")
    full.train()
    part = Trainer(small_cfg(collector={"max_updates": 2}), run_dir=tmp_path / "part")
    part.train()
    resumed = Trainer(
        small_cfg(checkpoint={"resume": str(tmp_path / "part" / "checkpoint.pt")}),
        run_dir=tmp_path / "res",
    )
    assert resumed.updates == 2
    resumed.train()
    assert resumed.updates == 4 and resumed.frames == full.frames
    assert torch.equal(params(resumed), params(full))
    assert not torch.equal(params(part), params(full))


def test_checkpoint_mismatch_and_truncation(tmp_path):
    t = Trainer(small_cfg(collector={"max_updates": 1}), run_dir=tmp_path)
    t.train()
    path = tmp_path / "checkpoint.pt"
    state = torch.load(path, weights_only=True)
    for key, value, match in (
        ("symbols", ["q"], "symbols"),
        ("world", "maze", "world='maze'"),
        ("format_version", 99, "format_version=99"),
    ):
        bad = dict(state, **{key: value})
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(CheckpointError, match=match):
            Trainer(small_cfg(checkpoint={"resume": str(tmp_path / "bad.pt")}))
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cannot be read"):
        Trainer(small_cfg(checkpoint={"resume": str(tmp_path / "cut.pt")}))
    # a write interrupted half-way leaves the previous checkpoint intact (atomic rename)
    (tmp_path / "checkpoint.pt.tmp").write_bytes(data[:100])
    ok = Trainer(small_cfg(checkpoint={"resume": str(path)}))
    assert ok.updates == 1


def test_warm_start_maps_the_linear_critic_by_task_name(tmp_path):
    few = {"tasks": ["make plank", "get gem"]}
    src = Trainer(small_cfg(env=few, collector={"max_updates": 1}), run_dir=tmp_path)
    src.train()
    dst = Trainer(small_cfg(checkpoint={"init": str(tmp_path / "checkpoint.pt")}))
    assert dst.warm_start_info["tasks"] == ["make plank", "get gem"]
    names = list(dst.env.task_names)
    c_src, c_dst = src.critic.module, dst.critic.module
    for i, name in enumerate(["make plank", "get gem"]):
        j = names.index(name)
        assert torch.equal(c_dst.weight[j], c_src.weight[i])
        assert torch.equal(c_dst.bias[j], c_src.bias[i])
    for a, b in zip(dst.policy.parameters(), src.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    # init_fresh_stop: the STOP logits keep this run's initialisation, the rest comes over
    ckpt = str(tmp_path / "checkpoint.pt")
    fs = Trainer(small_cfg(checkpoint={"init": ckpt, "init_fresh_stop": True}))
    fresh = Trainer(small_cfg())
    assert fs.warm_start_info["fresh_stop"] and not dst.warm_start_info["fresh_stop"]
    s_fs, s_src, s_fresh = fs.policy.stack, src.policy.stack, fresh.policy.stack
    assert torch.equal(s_fs.b2[:, -1], s_fresh.b2[:, -1])
    assert not torch.equal(s_fs.b2[:, -1], s_src.b2[:, -1])  # one update moved the source's
    assert torch.equal(s_fs.w2[..., -1], s_fresh.w2[..., -1])
    assert torch.equal(s_fs.w2[..., :-1], s_src.w2[..., :-1])
    assert torch.equal(s_fs.w1, s_src.w1) and torch.equal(s_fs.b2[:, :-1], s_src.b2[:, :-1])
    with pytest.raises(ValueError, match="init_fresh_stop=True needs checkpoint.init"):
        Trainer(small_cfg(checkpoint={"init_fresh_stop": True}))
    with pytest.raises(ValueError, match=r"'sure'.*\n.*checkpoint.init_fresh_stop"):
        Trainer(small_cfg(checkpoint={"init": ckpt, "init_fresh_stop": "sure"}))
    with pytest.raises(CheckpointError, match="world='craft'"):
        Trainer(
            small_cfg(env={"name": "maze"}, checkpoint={"init": str(tmp_path / "checkpoint.pt")})
        )


def test_nan_loss_stops_naming_the_update_and_keeps_the_last_checkpoint(tmp_path):
    t = Trainer(small_cfg(collector={"max_updates": 6}, checkpoint={"every": 2}), run_dir=tmp_path)
    real = t.loss.forward
    calls = {"n": 0}

    def poisoned(td):
        calls["n"] += 1
        out = real(td)
        if calls["n"] == 3:
            out["loss_actor"] = out["loss_actor"] * float("nan")
        return out

    t.loss.forward = poisoned
    with pytest.raises(TrainingDiverged, match="update 3") as err:
        t.train()
    assert "checkpoint.pt" in str(err.value)
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["counters"]["updates"] == 2


def test_unknown_agent_env_and_options():
    with pytest.raises(ValueError, match=r"unknown agent 'joint'; valid agents: \['modular'\]"):
        Trainer(small_cfg(agent={"name": "joint"}))
    with pytest.raises(
        ValueError, match=r"unknown env 'doom'; valid envs: \[.*'craft'.*'maze'.*\]"
    ):
        Trainer(small_cfg(env={"name": "doom"}))
    with pytest.raises(ValueError, match="multiple of env.n_envs"):
        Trainer(small_cfg(collector={"frames_per_batch": 81}))
    with pytest.raises(ValueError, match="critic variant 'deep'"):
        Trainer(small_cfg(agent={"critic": "deep"}))


def test_logging_csv_and_learning_curve(tmp_path):
    t = Trainer(
        small_cfg(
            collector={"max_updates": 2},
            eval={"every": 1, "episodes_per_task": 2, "n_envs": 50},
            logger={"backend": "csv"},
        ),
        run_dir=tmp_path,
    )
    summary = t.train()
    assert len(summary["history"]) == 2 and 0 <= summary["completion"] <= 1
    assert (tmp_path / "learning_curve.png").stat().st_size > 1000
    logged = list((tmp_path / "logs").rglob("*.csv"))
    assert any("completion" in p.name for p in logged)


# ---------------------------------------------------------------------- reuse in plain TorchRL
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


class _QuickWinsEnv:
    """Duck-typed stand-in: a success ends its episode after 1 step, a failure after 10."""

    task_names = ["a", "b"]

    def __init__(self, n: int) -> None:
        self.batch_size = torch.Size([n])
        self.device = torch.device("cpu")
        self.task_probs = torch.ones(2)
        self.gen = torch.Generator().manual_seed(0)

    def _new(self, rows):
        if not rows.any():
            return
        self.task[rows] = torch.multinomial(
            self.task_probs, int(rows.sum()), True, generator=self.gen
        )
        self.win[rows] = torch.rand(int(rows.sum()), generator=self.gen) < 0.5
        self.left[rows] = torch.where(self.win[rows], 1, 10)

    def reset(self):
        n = self.batch_size[0]
        self.task, self.win, self.left = (
            torch.zeros(n, dtype=torch.long),
            torch.zeros(n, dtype=torch.bool),
            torch.zeros(n, dtype=torch.long),
        )
        self._new(torch.ones(n, dtype=torch.bool))
        return TensorDict({"task": self.task.clone()}, batch_size=self.batch_size)

    def step_and_maybe_reset(self, td):
        self.left -= 1
        done = self.left == 0
        data = td.clone()
        data["next"] = TensorDict(
            {"done": done[:, None], "reward": (done & self.win).float()[:, None]},
            batch_size=self.batch_size,
        )
        self._new(done)
        return data, TensorDict({"task": self.task.clone()}, batch_size=self.batch_size)


def test_evaluation_is_not_biased_towards_quick_episodes():
    from torchrl_sketch.trainer import evaluate

    completion = evaluate(_QuickWinsEnv(200), lambda td: td, episodes_per_task=400)
    # counting episodes as they finish would report about 0.9 (ten quick wins per slow loss)
    assert torch.allclose(completion, torch.full((2,), 0.5), atol=0.06), completion


def test_sparse_layers_read_the_worlds_nonzeros_and_nothing_searches_for_them(monkeypatch):
    """Data flows one way: with the sparse first layer the crafting world emits its non-zero
    features, the policy and the critic read them, and no dense observation is searched."""
    cfg = small_cfg(
        loss={"epochs": 2, "minibatches": 4, "clip_epsilon": 0.2},
        agent={"first_layer": "sparse", "critic_hidden": [8]},
        collector={"max_updates": 2},
    )
    calls = []
    real = torch.Tensor.nonzero

    def counting(self, *a, **k):
        calls.append(tuple(self.shape))
        return real(self, *a, **k)

    monkeypatch.setattr(torch.Tensor, "nonzero", counting)
    trainer = Trainer(cfg)
    assert trainer.env.world.emit_index
    assert trainer.actor.in_keys[:2] == ["observation_index", "observation_value"]
    assert trainer.critic.in_keys[:2] == ["observation_index", "observation_value"]
    before = [p.detach().clone() for p in trainer.policy.parameters()]
    calls.clear()
    trainer.train()
    assert not [c for c in calls if c and c[-1] == 1024], calls
    assert any(not torch.equal(a, b) for a, b in zip(before, trainer.policy.parameters()))
    dense = Trainer(small_cfg(agent={"first_layer": "dense", "sparse_critic": False}))
    assert not dense.env.world.emit_index and dense.actor.in_keys[0] == "observation"
    with pytest.raises(ValueError, match=r"MazeEnv does not emit them: use first_layer=dense"):
        Trainer(small_cfg(env={"name": "maze"}, agent={"first_layer": "sparse"}))


def test_learning_rate_decays_linearly_over_env_steps_and_follows_the_config_on_resume(tmp_path):
    cfg = small_cfg(optim={"lr": 1e-3, "lr_final": 2e-4, "anneal_frames": 160})
    trainer = Trainer(cfg, run_dir=tmp_path / "a")
    seen = []
    real = trainer._update

    def spy(batch):
        out = real(batch)
        seen.append(out["lr"])
        return out

    trainer._update = spy
    trainer.train()  # 4 updates of 80 env steps each: lr after 80, 160, 240, 320 steps
    assert seen == pytest.approx([6e-4, 2e-4, 2e-4, 2e-4])
    resumed = Trainer(
        small_cfg(
            optim={"lr": 5e-4},
            checkpoint={"resume": str(tmp_path / "a" / "checkpoint.pt")},
            collector={"max_updates": 5},
        )  # fmt: skip
    )
    resumed.train()
    assert resumed.optim.param_groups[0]["lr"] == pytest.approx(5e-4)
    with pytest.raises(ValueError, match="give both"):
        Trainer(small_cfg(optim={"lr_final": 1e-4}))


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


def test_evaluation_samples_or_takes_the_mode_as_asked():
    from torchrl.envs.utils import ExplorationType, exploration_type

    from torchrl_sketch.trainer import Trainer, evaluate

    seen = []

    def actor(td):
        seen.append(exploration_type())
        return td

    for mode, expected in (
        ("sample", ExplorationType.RANDOM),
        ("mean", ExplorationType.DETERMINISTIC),
    ):
        seen.clear()
        evaluate(_QuickWinsEnv(8), actor, episodes_per_task=4, mode=mode)
        assert seen and set(seen) == {expected}
    with pytest.raises(ValueError, match=r"eval.mode='best'.*'sample', 'mean'"):
        evaluate(_QuickWinsEnv(8), actor, episodes_per_task=4, mode="best")
    with pytest.raises(ValueError, match=r"eval.mode='best'"):  # at construction, not later
        Trainer(
            {"env": {"n_envs": 4}, "collector": {"frames_per_batch": 8}, "eval": {"mode": "best"}}
        )

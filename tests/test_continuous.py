"""Continuous subpolicies (cliff world): routing, the joint log-prob, the loss, save/load/freeze,
the trainer and the CLI on ``env=cliff``."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl_sketch.envs import CliffEnv

from torchrl_sketch.continuous import (
    ClippedNormalStop,
    ContinuousSketchActor,
    ContinuousSketchLoss,
    ContinuousSketchPolicy,
    RunningNorm,
    TaskMLPCritic,
)
from torchrl_sketch.critic import make_critic
from torchrl_sketch.sketch_continuous import ContinuousSketchEnv
from torchrl_sketch.trainer import CheckpointError, Trainer, make_sketch_env

SYMBOLS = ["north", "east", "south", "west"]


def batch(n=16, in_dim=6, symbol=None, seed=0):
    g = torch.Generator().manual_seed(seed)
    sym = torch.randint(0, 4, (n,), generator=g) if symbol is None else torch.full((n,), symbol)
    return TensorDict(
        {"observation": torch.randn(n, in_dim, generator=g), "symbol": sym}, batch_size=[n]
    )


# ---------------------------------------------------------------------- routing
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


# ---------------------------------------------------------------------- the distribution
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


# ---------------------------------------------------------------------- loss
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


# ---------------------------------------------------------------------- save / load / freeze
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


# ---------------------------------------------------------------------- trainer and CLI
def cliff_cfg(**over):
    cfg = {
        "seed": 0,
        "threads": 1,
        "env": {"name": "cliff", "n_envs": 4, "n_threads": 1, "max_steps": 1000,
                "max_subtask_steps": 500, "tasks": ["path 0", "path 4"], "progress_reward": 0.2},
        "agent": {"hidden": [16], "critic_hidden": [16]},
        "loss": {"clip_epsilon": 0.2, "lmbda": 0.95, "gamma": 0.99, "epochs": 2, "minibatches": 2,
                 "normalize_advantage": True},
        "optim": {"name": "adam", "lr": 3e-4},
        "collector": {"frames_per_batch": 32, "max_updates": 2},
        "eval": {"every": 2, "episodes_per_task": 1, "n_envs": 2},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 0},
    }  # fmt: skip
    for k, v in over.items():
        cfg[k] = {**cfg.get(k, {}), **v}
    return cfg


def test_one_task_name_as_a_string_is_one_task_not_its_letters():
    env = make_sketch_env(cliff_cfg(env={"tasks": "path 1"}), 2, 0)
    assert list(env.task_names) == ["path 1"]
    with pytest.raises(ValueError, match=r"unknown task\(s\) \['all'\]"):
        make_sketch_env(cliff_cfg(env={"tasks": "all"}), 2, 0)


def test_the_config_sets_the_quit_penalty_of_the_sketch_layer():
    assert make_sketch_env(cliff_cfg(), 2, 0).quit_penalty == 0.0
    env = make_sketch_env(cliff_cfg(env={"quit_penalty": 3.0}), 2, 0)
    td = env.reset(TensorDict({"task": torch.tensor([0, 0])}, batch_size=[2]))  # path 0: 1 symbol
    td["action"], td["stop"] = torch.zeros(2, 8), torch.tensor([1, 0])
    reward = env.step(td)["next", "reward"].reshape(-1)
    assert reward[0].item() == pytest.approx(-3.0)  # quit: nothing walked, the penalty charged
    with pytest.raises(ValueError, match="quit_penalty=-1.0"):
        make_sketch_env(cliff_cfg(env={"quit_penalty": -1.0}), 2, 0)


def test_trainer_two_updates_on_cliff(tmp_path):
    threads = torch.get_num_threads()
    try:
        t = Trainer(cliff_cfg(checkpoint={"every": 1}), run_dir=tmp_path)
        assert isinstance(t.env, ContinuousSketchEnv) and t.env.world.reward_config.progress == 0.2
        before = [p.detach().clone() for p in t.params]
        summary = t.train()
        assert summary["updates"] == 2 and summary["frames"] == 64
        assert any(not torch.equal(a, p) for a, p in zip(before, t.params))
        assert t.policy.norm.count == 64  # the observation statistics saw both batches
        row = t.history[-1]
        assert set(row["per_task"]) == {"path 0", "path 4"} and 0 <= row["completion"] <= 1
        resumed = Trainer(cliff_cfg(checkpoint={"resume": str(tmp_path / "checkpoint.pt")}))
        assert resumed.updates == 2 and torch.equal(resumed.policy.norm.mean, t.policy.norm.mean)
    finally:
        torch.set_num_threads(threads)


def test_warm_start_takes_the_policy_and_the_critic_of_the_shared_tasks(tmp_path):
    threads = torch.get_num_threads()
    try:
        per_step = {"hidden": [16], "critic_hidden": [16], "critic_per_step": True}
        src = Trainer(
            cliff_cfg(agent=per_step, collector={"max_updates": 1}, checkpoint={"every": 1}),
            run_dir=tmp_path / "src",
        )
        src.train()
        ckpt = str(tmp_path / "src" / "checkpoint.pt")
        tasks = {"tasks": ["path 4", "path 1", "path 5"]}  # path 5: 3 segments, path 4: 2
        fresh = Trainer(cliff_cfg(env=tasks, agent=per_step))
        dst = Trainer(cliff_cfg(env=tasks, agent=per_step, checkpoint={"init": ckpt}))
        info = dst.warm_start_info
        assert info["tasks"] == ["path 4"] and info["frames"] == 32 and info["path"] == ckpt
        assert dst.updates == dst.frames == 0 and dst.curriculum.l_max == 1
        for a, b in zip(dst.policy.parameters(), src.policy.parameters()):
            assert torch.equal(a, b)
        assert torch.equal(dst.policy.norm.mean, src.policy.norm.mean)
        w_src, w_dst = src.critic.module.net[-1].weight, dst.critic.module.net[-1].weight
        assert w_src.shape == (2 * 2, 16) and w_dst.shape == (3 * 3, 16)
        for step in range(3):  # path 4 is task 1 of 2 there, task 0 of 3 here
            assert torch.equal(w_dst[step], w_src[2 + min(step, 1)])
        assert torch.equal(w_dst[3:], fresh.critic.module.net[-1].weight[3:])  # the new tasks'
        assert torch.equal(dst.critic.module.net[0].weight, src.critic.module.net[0].weight)
        # init_fresh_stop: every subpolicy keeps this run's initial [go, stop] logits
        fs = Trainer(
            cliff_cfg(env=tasks, agent=per_step,
                      checkpoint={"init": ckpt, "init_fresh_stop": True})
        )  # fmt: skip
        assert fs.warm_start_info["fresh_stop"] and not info["fresh_stop"]
        d = fs.policy.stack.action_dim
        for p_fs, p_src, p_fresh in zip(
            fs.policy.stack.stop_head(),
            src.policy.stack.stop_head(),
            fresh.policy.stack.stop_head(),
        ):
            (a, cols), (b, _), (c, _) = p_fs, p_src, p_fresh
            assert torch.equal(a[..., cols], c[..., cols])
            assert not torch.equal(a[..., cols], b[..., cols])  # one update moved the source's
            assert torch.equal(a[..., :d], b[..., :d])  # the torques' come over
        assert torch.equal(fs.policy.stack.weights[0], src.policy.stack.weights[0])
        # the run goes on from there, and its own checkpoints keep where it started
        run = Trainer(
            cliff_cfg(env=tasks, agent=per_step, collector={"max_updates": 1},
                      checkpoint={"init": ckpt, "every": 1}),
            run_dir=tmp_path / "dst",
        )  # fmt: skip
        assert run.train()["warm_start"]["frames"] == 32
        again = Trainer(
            cliff_cfg(env=tasks, agent=per_step,
                      checkpoint={"resume": str(tmp_path / "dst" / "checkpoint.pt")})
        )  # fmt: skip
        assert again.updates == 1 and again.warm_start_info == run.warm_start_info
        # a chain of warm starts adds up
        chained = Trainer(
            cliff_cfg(agent=per_step, checkpoint={"init": str(tmp_path / "dst" / "checkpoint.pt")})
        )
        assert chained.warm_start_info["frames"] == 64 and chained.warm_start_info["tasks"] == [
            "path 4"
        ]
        with pytest.raises(CheckpointError, match="policy does not fit"):
            Trainer(cliff_cfg(agent={"hidden": [8]}, checkpoint={"init": ckpt}))
        with pytest.raises(CheckpointError, match="critic parameter net.0.weight has shape"):
            Trainer(cliff_cfg(agent={**per_step, "critic_hidden": [8]}, checkpoint={"init": ckpt}))
        with pytest.raises(ValueError, match="give one"):
            Trainer(cliff_cfg(checkpoint={"init": ckpt, "resume": ckpt}))
        with pytest.raises(CheckpointError, match="does not exist"):
            Trainer(cliff_cfg(checkpoint={"init": str(tmp_path / "nope.pt")}))
    finally:
        torch.set_num_threads(threads)


def test_cli_runs_env_cliff(tmp_path):
    cmd = [sys.executable, "-m", "torchrl_sketch.train", "env=cliff", "agent=modular",
           "recipe=cliff", "logger=none", "threads=1", "env.n_threads=1", "env.n_envs=4",
           "collector.frames_per_batch=32", "collector.max_updates=2", "eval.every=0",
           "eval.episodes_per_task=1", "eval.n_envs=8", "env.tasks=[path 0,path 1]",
           "checkpoint.every=0", f"hydra.run.dir={tmp_path}"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "updates 2" in res.stdout and "env steps 64" in res.stdout
    assert "path 1" in res.stdout and (tmp_path / "learning_curve.png").exists()


# ---------------------------------------------------------------------- learning
def progress_rate(trainer, cfg, steps=150):
    """Mean reward per env step (progress along the path, in tiles) of the actor on fresh ants."""
    env = make_sketch_env(cfg, 16, seed=123)
    total = 0.0
    with torch.random.fork_rng(), torch.no_grad():
        torch.manual_seed(5)
        td = env.reset()
        for _ in range(steps):
            data, td = env.step_and_maybe_reset(trainer.actor(td))
            total += float(data["next", "reward"].sum())
    return total / (16 * steps)


def test_short_training_moves_the_ant_along_its_path():
    """~35 s of PPO on the single-segment path "east": the progress reward goes up."""
    cfg = cliff_cfg(
        env={"n_envs": 16, "tasks": ["path 1"], "progress_reward": 1.0, "fall_penalty": 0.0},
        agent={"hidden": [64, 64], "critic_hidden": [64, 64], "stop_bias": -7.0},
        loss={"epochs": 10, "minibatches": 4, "entropy_coef": 0.0, "critic_coef": 0.5},
        optim={"max_grad_norm": 0.5},
        collector={"frames_per_batch": 1024, "max_updates": 60},
        eval={"every": 0},
    )
    threads = torch.get_num_threads()
    try:
        trainer = Trainer(cfg)
        before = progress_rate(trainer, cfg)
        start = time.perf_counter()
        trainer.train()
        minutes = (time.perf_counter() - start) / 60
        after = progress_rate(trainer, cfg)
    finally:
        torch.set_num_threads(threads)
    print(f"progress per step {before:.4f} -> {after:.4f} tiles in {trainer.frames} steps, "
          f"{minutes:.2f} min")  # fmt: skip
    assert before < 1e-3  # the untrained ant wobbles about its start
    assert after > before + 1.5e-3  # ~0.09 m/s more along the path, averaged over fresh ants


def test_cliff_benchmark_outcome_table_adds_up():
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from cliff_multitask import outcomes, print_outcomes

    threads = torch.get_num_threads()
    try:
        cfg = cliff_cfg(env={"max_steps": 30, "max_subtask_steps": 20}, agent={"stop_bias": -7.0})
        t = Trainer(cfg, run_dir=None)
        env = make_sketch_env(cfg, 4, 1)
        env.task_probs = torch.tensor([1.0, 0.0])  # as an evaluation may leave it
        out = outcomes(env, t.actor, 16)
        table = out["paths"]
        assert all(row["episodes"] > 0 for row in table.values())
        assert set(table) == {"path 0", "path 4"}
        episodes = sum(row["episodes"] for row in table.values())
        assert episodes >= 8
        for row in table.values():
            if row["episodes"]:
                kinds = ("goal", "tipped over", "fell off", "quit", "subtask limit", "timed out")
                assert sum(row[k] for k in kinds) == pytest.approx(1.0)
                assert 0.0 <= row["path walked"] <= 1.0
        # 30 steps (1.5 s) are too few to walk a path, and the untrained ants rarely STOP
        # (stop_bias -7: p ~ 1e-3 per step): on path 0 (1 segment) the STOP forced after 20 steps ends the sketch;
        # on path 4 it moves on to the second segment, and the 30-step limit ends the episode
        assert table["path 0"]["subtask limit"] > 0.5 and table["path 0"]["timed out"] == 0
        assert table["path 4"]["timed out"] > 0.5 and table["path 4"]["subtask limit"] == 0
        # path 0 (1 segment) has 1-3 tiles past the start, path 4 (2 segments) 2-6
        lengths = out["lengths"]
        assert sum(v["episodes"] for v in lengths.values()) == episodes
        assert set(lengths) <= set(range(1, 7)) and all(
            0 <= v["goal"] <= 1 for v in lengths.values()
        )
        print_outcomes(out)  # the printed table takes the same structure
    finally:
        torch.set_num_threads(threads)


def test_cliff_benchmark_runs_end_to_end_and_reports_both_evaluation_modes(tmp_path, capsys):
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from cliff_multitask import main

    threads = torch.get_num_threads()
    small = ["--tasks", "path 0", "--eval-episodes", "4", "--eval-envs", "4", "threads=1",
             "env.n_threads=1", "env.n_envs=4", "env.max_steps=20", "env.max_subtask_steps=10",
             "collector.frames_per_batch=64", "eval.every=0", "checkpoint.every=0",
             "eval.mode=mean", "agent.hidden=[16]", "agent.critic_hidden=[16]"]  # fmt: skip
    try:
        result = main(
            ["--minutes", "0.01", "--out", str(tmp_path / "a"), *small, "checkpoint.every=1"]
        )
        ckpt = tmp_path / "a" / "path0" / "checkpoint.pt"
        # --minutes 0 on a resumed run: no more training, the checkpoint's counters reported
        again = main(["--minutes", "0", "--out", str(tmp_path / "b"), *small,
                      f"checkpoint.resume={ckpt}"])  # fmt: skip
        out = capsys.readouterr().out
        # a warm start on other paths: its env steps and minutes count in the totals
        small[1] = "path 0,path 4"
        warm = main(["--minutes", "0.01", "--out", str(tmp_path / "c"), *small,
                     f"checkpoint.init={ckpt}"])  # fmt: skip
        warm_out = capsys.readouterr().out
    finally:
        torch.set_num_threads(threads)
    assert warm["warm_start"]["frames"] == result["frames"]
    assert warm["warm_start"]["tasks"] == ["path 0"] and warm["frames"] > result["frames"]
    assert warm["minutes"] > warm["warm_start"]["minutes"] == pytest.approx(result["minutes"])
    assert f"warm start (checkpoint.init) from {ckpt}: {result['frames']:,} env steps" in warm_out
    assert warm["history"][-1]["frames_total"] == warm["frames"]
    last = warm_out.strip().splitlines()[-1]
    assert last.startswith(
        f"cliff multitask: mean completion {warm['mean']:.2f} after {warm['frames']} "
    )
    assert result["frames"] > 0 and again["frames"] == result["frames"]
    assert again["minutes"] == pytest.approx(result["minutes"]) and result["minutes"] > 0
    assert result["eval_mode"] == "mean" and result["other_mode"]["mode"] == "sample"
    assert set(result["other_mode"]["per_task"]) == {"path 0"}
    assert "with eval.mode=sample: mean completion" in out
    assert out.strip().splitlines()[-1].startswith("cliff multitask: mean completion ")
    assert (tmp_path / "a" / "path0" / "learning_curve_steps.png").stat().st_size > 0
    assert (tmp_path / "b" / "path0" / "result.json").is_file()

"""Runs stepped as one batch of worlds (torchrl_sketch/trainer/population.py): each run gets
its own block's episodes and counters, the fused actor computes each run's actor, and a
population resumes exactly."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl_sketch.envs import CraftEnv

from torchrl_sketch import SketchEnv
from torchrl_sketch.modules.policy import SketchPolicy, make_actor
from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.checkpoint import CheckpointError
from torchrl_sketch.trainer.population import (
    PopulationCollector,
    SlicePopulationCollector,
    fuse_actors,
    train_population,
)

N = 4  # worlds per run


def _env(runs: int = 2, seed: int = 0) -> SketchEnv:
    return SketchEnv(CraftEnv(batch_size=[runs * N], seed=seed), max_steps=12)


def _actor(env: SketchEnv, seed: int, favourite: int | None = None, first_layer: str = "dense"):
    torch.manual_seed(seed)
    actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions, hidden=16,
                                    first_layer=first_layer))  # fmt: skip
    if favourite is not None:  # this run always takes one action (never STOP)
        with torch.no_grad():
            b2 = actor.module[0].stack.b2
            b2.fill_(-50.0)
            b2[:, favourite] = 50.0
    return actor


@pytest.mark.parametrize("fuse", [True, False])
def test_each_run_gets_its_own_blocks_episodes(fuse):
    env = _env()
    actors = [_actor(env, 0, favourite=0), _actor(env, 1, favourite=2)]
    pop = PopulationCollector(env, actors, frames_per_batch=30, gamma=0.9, seed=3, fuse=fuse)
    assert (pop.fused is not None) == fuse
    probs = [torch.eye(len(env.task_names))[i] for i in (0, 3)]  # run 0: task 0, run 1: task 3
    for _ in range(3):
        with set_exploration_type(ExplorationType.RANDOM):
            batches = pop.next_batches([0, 1], probs)
        for s, favourite, task in ((0, 0, 0), (1, 2, 3)):
            batch, m = batches[s], pop.members[s]
            assert batch.shape == (30,)
            assert (batch["action"] == favourite).all()  # acted with its own actor
            assert (batch["task"] == task).all() and (m.episode_ends["task"] == task).all()
            assert m.episodes == N * m.rounds == m.episode_ends.shape[0]
            # as its own collector: the episodes of the rounds it needed, the rest discarded
            assert m.episode_steps == int(m.episode_ends["length"].sum())
            assert 0 <= m.discarded < m.episode_steps
            assert m.env_steps == N * m.rounds * 12  # never STOPs: every episode runs 12 steps
            ids = batch["collector", "traj_ids"]
            assert ids.min() >= m.next_traj - N * m.rounds and ids.max() < m.next_traj


def test_a_run_that_holds_enough_records_nothing_more():
    env = _env()
    actors = [_actor(env, 0, favourite=0), _actor(env, 1, favourite=0)]
    pop = PopulationCollector(env, actors, frames_per_batch=30, gamma=0.9, seed=3)
    with set_exploration_type(ExplorationType.RANDOM):
        batches = pop.next_batches([1], [env.task_probs] * 2)  # run 0 is not asking
    assert list(batches) == [1] and pop.members[0].rounds == 0
    assert pop.members[1].rounds == 1 and pop.members[1].discarded == N * 12 - 30


@pytest.mark.parametrize("layer", ["dense", "sparse"])
def test_fused_actor_is_each_runs_actor_on_its_rows(layer):
    env = _env()
    if layer == "sparse":  # the world's non-zeros; the fused stack's heads run per run block
        env.world.set_emit_index(True)
    actors = [_actor(env, 0, first_layer=layer), _actor(env, 1, first_layer=layer)]
    td = env.reset()
    with torch.no_grad():
        before = [a.module[0](td[s * N : (s + 1) * N].clone())["logits"] for s, a in
                  enumerate(actors)]  # fmt: skip
    fused = fuse_actors(actors)
    per = len(env.symbols)
    shifted = td.clone()
    shifted["symbol"] = td["symbol"] + per * (torch.arange(2 * N) // N)
    with torch.no_grad():
        logits = fused.module[0](shifted)["logits"]
        for s, a in enumerate(actors):  # the runs' own forward is unchanged by the fusion
            assert torch.equal(a.module[0](td[s * N : (s + 1) * N].clone())["logits"], before[s])
    torch.testing.assert_close(logits, torch.cat(before), rtol=1e-5, atol=1e-5)
    with torch.no_grad():  # an in-place update of a run's weights (an optimizer step)
        actors[1].module[0].stack.b2.add_(1.0)
        moved = fused.module[0](shifted)["logits"]
    torch.testing.assert_close(moved[N:], logits[N:] + 1.0, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(moved[:N], logits[:N])
    # a run's saved weights are its own, not the fused storage
    w1 = actors[0].module[0].stack.w1
    assert w1.untyped_storage().nbytes() == 2 * w1.numel() * 4
    saved = {k: v.clone() for k, v in actors[0].module[0].state_dict().items()}
    assert saved["module.w1"].untyped_storage().nbytes() == w1.numel() * 4


def _trainer(seed: int, run_dir, updates: int, *extra: str) -> Trainer:
    overrides = ["recipe=faithful", "logger=none", "threads=1", f"seed={seed}", "env.n_envs=10",
                 "env.max_steps=30", "collector.frames_per_batch=100", "collector.max_episodes=null",
                 f"collector.max_updates={updates}", "curriculum.period=2", "eval.every=0",
                 "checkpoint.every=2", f"checkpoint.resume={'auto' if run_dir else 'null'}",
                 *extra]  # fmt: skip
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = OmegaConf.to_container(compose("config", overrides=overrides), resolve=True)
    return Trainer(cfg, run_dir=run_dir)


def _weights(trainer: Trainer) -> dict:
    return {k: v.clone() for k, v in trainer.policy.state_dict().items()}


def _oc_trainer(seed: int, run_dir, updates: int, *extra: str) -> Trainer:
    """The option-critic's faithful config: slices of the running worlds
    (``collector.mode=steps``), the paper's curriculum for it."""
    return _trainer(seed, run_dir, updates, "agent=option_critic", "curriculum=no_length",
                    *extra)  # fmt: skip


@pytest.mark.parametrize("make", [_trainer, _oc_trainer], ids=["episodes", "slices"])
def test_population_resumes_exactly(tmp_path, make):
    straight = [make(s, tmp_path / f"a{s}", 4) for s in (0, 1)]
    out = train_population(straight, tmp_path / "a.pt", seed=7)
    assert [o["updates"] for o in out] == [4, 4]
    first = [make(s, tmp_path / f"b{s}", 2) for s in (0, 1)]
    train_population(first, tmp_path / "b.pt", seed=7)
    resumed = [make(s, tmp_path / f"b{s}", 4) for s in (0, 1)]
    assert [t.updates for t in resumed] == [2, 2]
    train_population(resumed, tmp_path / "b.pt", seed=7)
    for a, b in zip(straight, resumed):
        assert (a.updates, a.episodes, a.frames) == (b.updates, b.episodes, b.frames)
        for part in ("policy", "critic"):
            wa, wb = getattr(a, part).state_dict(), getattr(b, part).state_dict()
            assert all(torch.equal(wa[k], wb[k]) for k in wa), part
    assert not all(torch.equal(v, _weights(straight[1])[k]) for k, v in
                   _weights(straight[0]).items() if k.endswith("w1"))  # fmt: skip
    if make is _oc_trainer:  # slices: each run's batches are its 10 worlds x 10 steps
        assert [o["frames"] for o in out] == [400, 400]
        return
    # a checkpoint holds its run's weights alone (not the fused storage)
    assert (tmp_path / "a0" / "checkpoint.pt").stat().st_size < 1.5 * (
        sum(v.numel() * 4 for v in straight[0].policy.state_dict().values()) * 2 + 4e6
    )


def test_a_stop_between_the_checkpoints_and_the_state_file_resumes_from_the_previous_ones(
    tmp_path, capsys
):
    """A process stopped after its runs wrote their checkpoints and before the population's
    state file: the runs ahead of the state file resume from their previous checkpoints,
    exactly as the straight run went on."""
    import shutil

    straight = [_trainer(s, tmp_path / f"a{s}", 6) for s in (0, 1)]
    train_population(straight, tmp_path / "a.pt", seed=7)
    train_population([_trainer(s, tmp_path / f"b{s}", 2) for s in (0, 1)], tmp_path / "b.pt", 7)
    shutil.copy(tmp_path / "b.pt", tmp_path / "b_at_2.pt")
    train_population([_trainer(s, tmp_path / f"b{s}", 4) for s in (0, 1)], tmp_path / "b.pt", 7)
    # the stop: run 0 wrote its checkpoint at 4, run 1 did not, the state file stayed at 2
    shutil.copy(tmp_path / "b_at_2.pt", tmp_path / "b.pt")
    shutil.copy(tmp_path / "b1" / "checkpoint.prev.pt", tmp_path / "b1" / "checkpoint.pt")
    resumed = [_trainer(s, tmp_path / f"b{s}", 6) for s in (0, 1)]
    assert [t.updates for t in resumed] == [4, 2]
    train_population(resumed, tmp_path / "b.pt", seed=7)
    assert "seed 0 resumes from" in capsys.readouterr().err
    for a, b in zip(straight, resumed):
        assert (a.updates, a.episodes, a.frames) == (b.updates, b.episodes, b.frames)
        wa, wb = _weights(a), _weights(b)
        assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_population_refuses_what_it_cannot_share(tmp_path):
    resetting = [_trainer(0, None, 2), _trainer(1, None, 2, "collector.reset_finished=true")]
    with pytest.raises(ValueError, match="reset_finished=false"):
        train_population(resetting)
    other_env = [_trainer(0, None, 2), _trainer(1, None, 2, "env.n_envs=20")]
    with pytest.raises(ValueError, match="differ in their collection"):
        train_population(other_env)
    train_population([_trainer(s, tmp_path / f"r{s}", 2) for s in (0, 1)], tmp_path / "p.pt")
    (tmp_path / "r1" / "checkpoint.pt").unlink()  # run 1 starts again, run 0 resumes at 2
    with pytest.raises(CheckpointError, match="at updates"):
        train_population([_trainer(s, tmp_path / f"r{s}", 4) for s in (0, 1)],
                         tmp_path / "p.pt")  # fmt: skip
    with pytest.raises(CheckpointError, match="without the population's state file"):
        train_population([_trainer(0, tmp_path / "r0", 4), _trainer(1, None, 4)])


def test_a_run_that_ends_first_saves_its_last_update_at_once(tmp_path, monkeypatch):
    """Runs of one population may end at different updates: the one that ends first writes
    its final checkpoint then, so every state file written while the others go on matches
    the checkpoints on disk (a stop at any save resumes)."""
    import torchrl_sketch.trainer.population as population

    seen, save = [], population._save

    def recording(path, pop, trainers):
        save(path, pop, trainers)
        on_disk = [torch.load(tmp_path / f"r{s}" / "checkpoint.pt", weights_only=False)
                   ["counters"]["updates"] for s in (0, 1)]  # fmt: skip
        seen.append((torch.load(path, weights_only=False)["updates"], on_disk))

    monkeypatch.setattr(population, "_save", recording)
    train_population([_trainer(0, tmp_path / "r0", 3), _trainer(1, tmp_path / "r1", 6)],
                     tmp_path / "p.pt")  # fmt: skip
    assert seen and all(state == disk for state, disk in seen), seen
    assert seen[-1][0] == [3, 6]


# ---------------------------------------------------------------------------- slices
@pytest.mark.parametrize("fuse", [True, False])
def test_a_slice_population_gives_each_run_its_block_of_every_slice(fuse):
    env = _env()
    actors = [_actor(env, 0, favourite=0), _actor(env, 1, favourite=2)]
    probs = [torch.eye(len(env.task_names))[i] for i in (0, 3)]  # run 0: task 0, run 1: task 3
    pop = SlicePopulationCollector(env, actors, frames_per_batch=N * 5, fuse=fuse, probs=probs)
    assert (pop.fused is not None) == fuse
    done = [0, 0]
    for _ in range(4):  # 20 steps: every world's episode (12 steps, never a STOP) ends once
        batches = pop.next_batches([0, 1], probs)
        for s, favourite, task in ((0, 0, 0), (1, 2, 3)):
            batch = batches[s]
            assert batch.shape == (N, 5)  # what its own StepCollector of N worlds yields
            assert (batch["action"] == favourite).all()  # acted with its own actor
            assert (batch["task"] == task).all() and (batch["next", "task"] == task).all()
            done[s] += int(batch["next", "done"].sum())
    assert done == [N, N]
    only = pop.next_batches([1], probs)  # run 0 has ended: its worlds step on, it takes none
    assert list(only) == [1] and only[1].shape == (N, 5)


@pytest.mark.parametrize("layer", ["sparse", "dense"])
def test_a_fused_option_critic_actor_is_each_runs_actor_on_its_rows(layer):
    from torchrl_sketch.trainer.builders import make_sketch_env
    from torchrl_sketch.trainer.population import fuse_option_actors

    runs = [_oc_trainer(s, None, 2, f"agent.first_layer={layer}") for s in (0, 1)]
    assert runs[0].actor._lean() == (layer == "sparse")
    assert runs[0].actor._dense_lean() == (layer == "dense")
    actors = [t.actor for t in runs]
    env = make_sketch_env(runs[0].cfg, 20, 3)
    td = env.reset()
    k = actors[0].policy.n_options
    td["option"] = torch.arange(20) % (k + 1) - 1  # some rows start, others hold an option
    greedy = set_exploration_type(ExplorationType.DETERMINISTIC)

    def own(a, s):
        with greedy:
            return a(td[s * 10 : (s + 1) * 10].clone())

    before = [own(a, s) for s, a in enumerate(actors)]
    fused = fuse_option_actors(actors)
    assert fused is not None and fused.runs == 2
    with greedy:
        out = fused(td.clone())
    for key in ("option", "option_terminated", "action"):
        assert torch.equal(out[key], torch.cat([b[key] for b in before])), key
    torch.testing.assert_close(out["action_log_prob"],
                               torch.cat([b["action_log_prob"] for b in before]))  # fmt: skip
    assert (out["option_terminated"] & (td["option"] >= 0)).any()  # some terminations fired
    for s, a in enumerate(actors):  # the runs' own forward is unchanged by the fusion
        assert torch.equal(own(a, s)["action"], before[s]["action"])
    with torch.no_grad():  # an optimizer's in-place step on run 1's intra-option heads
        actors[1].policy.intra.b2[:, 1].add_(100.0)
        actors[1].policy.termination.b2.fill_(-100.0)  # never terminates
    with greedy:
        moved = fused(td.clone())
    held = td["option"][10:] >= 0
    assert (moved["action"][10:] == 1).all()
    assert torch.equal(moved["action"][:10], out["action"][:10])
    assert torch.equal(moved["option"][10:][held], td["option"][10:][held])
    with set_exploration_type(ExplorationType.RANDOM):  # sampling: one draw over all rows
        sampled = fused(td.clone())
    assert sampled["action"].shape == (20,) and (sampled["action_log_prob"] <= 0).all()
    bad = td[:15].clone()
    with pytest.raises(ValueError, match="2 runs got 15 rows"):
        fused(bad)
    assert fuse_option_actors([actors[0], _actor(env, 0)]) is None  # not all option-critics


def test_a_population_refuses_runs_that_collect_differently():
    mixed = [_oc_trainer(0, None, 2), _trainer(1, None, 2)]  # slices beside whole episodes
    with pytest.raises(ValueError, match="every run on collector.mode=steps"):
        train_population(mixed)
    overlapping = [_trainer(s, None, 2, "collector.mode=steps", "loss.estimator=gae",
                            "collector.overlap=true") for s in (0, 1)]  # fmt: skip
    with pytest.raises(ValueError, match=r"OverlapCollector; .*collector.overlap=false"):
        train_population(overlapping)
    other = [_oc_trainer(0, None, 2), _oc_trainer(1, None, 2, "collector.frames_per_batch=200")]
    with pytest.raises(ValueError, match="differ in their collection"):
        train_population(other)

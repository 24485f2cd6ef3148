"""The whole-episode collector of the authors' trainer (torchrl_sketch/trainer/episodes.py):
first episodes only, Monte Carlo returns, no forced STOP, exact batch size, counters."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Unbounded
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp
from torchrl_sketch.envs import TaskWorld

from torchrl_sketch import SketchEnv
from torchrl_sketch.curriculum import CurriculumSampler
from torchrl_sketch.modules.policy import SketchPolicy, make_actor
from torchrl_sketch.trainer.episodes import EpisodeCollector, discounted_returns

GAMMA = 0.9
SKETCHES = {"once": ["x"], "twice": ["x", "y"]}


class Counter(TaskWorld):
    """Task ``i``: take action 1 more than ``i`` times. Observation: (count, task)."""

    def __init__(self, batch: int = 6, seed: int = 0) -> None:
        super().__init__(task_names=list(SKETCHES), n_actions=2, batch_size=[batch], seed=seed)
        self.count = torch.zeros(batch, dtype=torch.long)
        self._make_specs()

    def world_observation_specs(self):
        return {"observation": Unbounded(shape=(*self.batch_size, 2), dtype=torch.float32)}

    def reset_rows(self, rows, task, tensordict=None) -> None:
        self.count[rows] = 0

    def advance(self, action, active=None) -> None:
        hit = action == 1
        self.count += hit if active is None else hit & active

    def goal(self) -> torch.Tensor:
        return self.count > self.task

    def observe(self, rows=None):
        count, task = (
            (self.count, self.task) if rows is None else (self.count[rows], self.task[rows])
        )
        return {"observation": torch.stack([count, task], -1).float()}


class NextOption(torch.nn.Module):
    def forward(self, option: torch.Tensor) -> torch.Tensor:
        return option + 1


def make(carry=None, seed=0):
    """The toy sketch env (6 rows, STOP forced after 2 steps) and a sampling actor."""
    env = SketchEnv(Counter(seed=seed), SKETCHES, max_steps=40, max_subtask_steps=2, carry=carry)
    torch.manual_seed(seed)
    actor = make_actor(SketchPolicy(env.symbols, 2, env.n_actions, hidden=8, stop_bias=-1.0))
    if carry:  # the agent state the env carries: steps taken in the episode
        actor = TensorDictSequential(
            actor, TensorDictModule(NextOption(), in_keys=["option"], out_keys=["option"])
        )
    return env, actor


@torch.no_grad()
def reference(env, policy, frames, max_steps, gamma=GAMMA, reset_finished=True):
    """The authors' loop, row by row: transitions of each row's first episode, returns by a
    reverse sum, forced STOPs dropped, the first ``frames`` kept (``reset_finished``: the env
    resets a finished row, else it steps on unreset)."""
    kept, ends, env_steps, B = [], [], 0, env.batch_size[0]
    stats = {"forced": 0, "early": 0, "cut": 0}
    while len(kept) < frames:
        with set_exploration_type(ExplorationType.RANDOM):
            td = env.reset()
            episodes, done = [[] for _ in range(B)], [False] * B
            for _ in range(max_steps):
                if reset_finished:
                    out, td = env.step_and_maybe_reset(policy(td))
                else:
                    out = env.step(policy(td))
                    td = step_mdp(out, keep_other=True)
                env_steps += B
                for b in range(B):
                    if not done[b]:
                        episodes[b].append(out[b].clone())
                        done[b] = bool(out["next", "done"][b])
                if all(done):
                    break
        T = max(len(ep) for ep in episodes)
        for b, ep in enumerate(episodes):
            rewards = [float(tr["next", "reward"]) for tr in ep]
            running, returns = 0.0, []
            for r in reversed(rewards):
                running = running * gamma + r
                returns.append(running)
            for tr, ret in zip(ep, reversed(returns)):
                if bool(tr["force_stop"]):
                    stats["forced"] += 1
                else:
                    kept.append((tr, ret))
            ends.append((int(ep[0]["task"]), sum(rewards), len(ep), not done[b]))
            stats["early"] += len(ep) < T
            stats["cut"] += not done[b]
    return kept[:frames], ends, env_steps, stats


def test_discounted_returns_equal_a_reverse_python_sum():
    g = torch.Generator().manual_seed(0)
    reward = torch.randn(5, 7, generator=g)
    length = torch.tensor([7, 1, 4, 0, 6])
    out = discounted_returns(reward, length, 0.8)
    for b in range(5):
        running, want = 0.0, [0.0] * 7
        for t in reversed(range(int(length[b]))):
            running = running * 0.8 + float(reward[b, t])
            want[t] = running
        assert torch.allclose(out[b], torch.tensor(want), atol=1e-6)


@pytest.mark.parametrize("reset_finished", [True, False])
@pytest.mark.parametrize("carry", [None, {"option": -1}])
def test_batches_are_the_first_episodes_with_their_returns_and_no_forced_stop(carry,
                                                                              reset_finished):  # fmt: skip
    frames, max_steps = 47, 5
    env, actor = make(carry)
    collector = EpisodeCollector(env, actor, frames, gamma=GAMMA, max_steps=max_steps,
                                 reset_finished=reset_finished)  # fmt: skip
    torch.manual_seed(4)  # a seed whose rounds collect more than `frames` (some discarded)
    batch = next(iter(collector))
    env, actor = make(carry)
    torch.manual_seed(4)
    kept, ends, env_steps, stats = reference(env, actor, frames, max_steps,
                                             reset_finished=reset_finished)  # fmt: skip
    # the check says something: rows restarted inside a round, STOPs were forced, episodes cut
    assert stats["early"] and stats["forced"] and stats["cut"]
    assert sum(r > 0 for _, r, _, _ in ends) > 0

    assert batch.shape == (frames,) and not batch["force_stop"].any()
    for key in ["observation", "task", "sketch_step", "action", "action_log_prob",
                ("next", "observation"), ("next", "reward")]:  # fmt: skip
        want = torch.stack([tr[key] for tr, _ in kept])
        assert torch.equal(batch[key], want), key
    want = torch.tensor([[ret] for _, ret in kept])
    assert torch.allclose(batch["value_target"], want, atol=1e-6)
    assert collector.env_steps == env_steps
    assert collector.episodes == len(ends) == collector.rounds * 6
    assert collector.episode_steps == sum(n for _, _, n, _ in ends)
    kept_total = collector.episode_steps - stats["forced"]
    assert collector.discarded == kept_total - frames > 0
    if carry:  # the env carries what the actor wrote: the step index within the episode
        ids = batch["collector", "traj_ids"]
        for i in ids.unique():
            option = batch["option"][ids == i]
            assert option[0] == 0 and (option.diff() > 0).all()
            assert torch.equal(batch["next", "option"][ids == i], option)


def test_cut_episodes_end_truncated_and_are_not_bootstrapped():
    env, actor = make()  # no STOP is forced within 2 steps: a cut episode keeps both
    collector = EpisodeCollector(env, actor, 40, max_steps=2)
    batch = next(iter(collector))
    ends = collector.episode_ends
    cut = ends["next", "truncated"].squeeze(-1) & ~ends["next", "terminated"].squeeze(-1)
    assert cut.any() and (ends["length"][cut] == 2).all()
    ids, checked = batch["collector", "traj_ids"], 0
    for i in ends["collector", "traj_ids"][cut]:
        rows = batch[ids == i]
        if rows.shape[0] == 2:  # not discarded: the last step is done, truncated, unbootstrapped
            assert not rows[0]["next", "done"].any() and rows[1]["next", "truncated"].all()
            assert rows[1]["next", "done"].all()
            r = rows["next", "reward"]
            assert torch.allclose(rows["value_target"], torch.stack([r[0] + GAMMA * r[1], r[1]]))
            checked += 1
    assert checked


def test_every_episode_feeds_the_curriculum_also_those_discarded():
    frames = 50
    env, actor = make()
    collector = EpisodeCollector(env, actor, frames, max_steps=6)
    torch.manual_seed(1)
    batch = next(iter(collector))
    env2, actor2 = make()
    torch.manual_seed(1)
    _, ends, _, _ = reference(env2, actor2, frames, 6)
    ended = collector.episode_ends
    trained = set(batch["collector", "traj_ids"].tolist())
    assert set(ended["collector", "traj_ids"].tolist()) > trained  # some wholly discarded

    cur = CurriculumSampler([1, 2], window=100, min_episodes=1, length_bound=False)
    assert cur.update(ended) == collector.episodes == len(ends)
    for task in (0, 1):
        totals = [r for t, r, _, _ in ends if t == task]
        assert cur.count[task] == len(totals)
        assert torch.allclose(cur.history[task, : len(totals)], torch.tensor(totals))
    assert torch.equal(ended["task"], torch.tensor([t for t, _, _, _ in ends]))
    assert torch.equal(ended["length"], torch.tensor([n for _, _, n, _ in ends]))


def test_each_batch_starts_a_fresh_round_and_reads_the_task_distribution_then():
    env, actor = make()
    collector = EpisodeCollector(env, actor, 20, max_steps=6)
    it = iter(collector)
    first = next(it)
    rounds = collector.rounds
    env.task_probs = [0.0, 1.0]  # as the trainer sets it between batches
    second = next(it)
    assert second["collector", "traj_ids"].min() == rounds * 6  # the remainder was dropped
    assert first.shape == second.shape == (20,)
    assert (collector.episode_ends["task"] == 1).all() and (second["task"] == 1).all()


def test_bad_arguments_fail_with_the_value():
    env, actor = make()
    with pytest.raises(ValueError, match="frames_per_batch=0"):
        EpisodeCollector(env, actor, 0)
    with pytest.raises(ValueError, match="gamma=1.5"):
        EpisodeCollector(env, actor, 10, gamma=1.5)
    assert EpisodeCollector(env, actor, 10).max_steps == env.max_steps == 40


def test_without_resets_the_first_round_is_the_same_and_only_later_draws_differ():
    # the resets inside a round draw random numbers only for rows no longer recorded: the
    # first round's episodes are those of the resetting collector; later rounds differ. (With
    # the faithful recipe's sparse first layer each row's sums are its own; a dense routed
    # layer multiplies each symbol's rows together, so other rows change its last bits.)
    from torchrl_sketch.envs import CraftEnv

    rounds = {}
    for reset_finished in (True, False):
        world = CraftEnv(batch_size=[16], seed=2, emit_index=True)
        env = SketchEnv(world, max_steps=30, max_subtask_steps=4)
        torch.manual_seed(0)
        actor = make_actor(SketchPolicy(env.symbols, 1024, env.n_actions, hidden=8,
                                        stop_bias=1.0, first_layer="sparse"))  # fmt: skip
        collector = EpisodeCollector(env, actor, 100, max_steps=30,
                                     reset_finished=reset_finished)  # fmt: skip
        rounds[reset_finished] = [collector.round() for _ in range(2)]
    (first, ends), (second, _) = rounds[True]
    (first_, ends_), (second_, _) = rounds[False]
    assert ends["length"].min() < 30  # rows finished early, and were reset (or not)
    assert set(first.keys(True, True)) == set(first_.keys(True, True))
    for key in first.keys(True, True):
        assert torch.equal(first[key], first_[key]), key
    assert torch.equal(ends["length"], ends_["length"])
    assert not torch.equal(second["observation"][:10], second_["observation"][:10])


def test_without_resets_finished_ants_stand_where_the_env_takes_partial_steps():
    from torchrl_sketch.envs import CliffEnv

    from torchrl_sketch.sketch import ContinuousSketchEnv

    world = CliffEnv(batch_size=[6], seed=3, n_threads=1)
    sketches = {t: world.rules.sketches[t] for t in ("path 0", "path 4")}
    env = ContinuousSketchEnv(world, sketches, max_steps=40, max_subtask_steps=8)
    g = torch.Generator().manual_seed(0)

    def actor(td):  # stands, and STOPs now and then
        td["action"] = torch.zeros(6, 8)
        td["stop"] = (torch.rand(6, generator=g) < 0.2).long()
        return td

    collector = EpisodeCollector(env, actor, 10, max_steps=40, reset_finished=False)
    kept, ends = collector.round()
    length = ends["length"]
    assert length.min() < length.max()  # some ants finished while others went on
    assert torch.equal(env.steps, length)  # ... and took no step after their episode's end
    assert collector.env_steps == int(length.sum()) and "_step" not in kept.keys()

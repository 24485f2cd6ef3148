"""Curriculum (Algorithm 2) and its ablations."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from torchrl_sketch.curriculum import CurriculumSampler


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


def test_period_mode_recomputes_every_period_from_its_episodes():
    # the authors' code: fixed for `period` updates, then rates over the period's episodes
    cur = CurriculumSampler([1, 1, 2], period=3, r_good=0.8)
    assert cur.probs().tolist() == [0.5, 0.5, 0.0]
    cur.record(torch.tensor([0, 0, 1, 1]), torch.tensor([1.0, 1.0, 0.0, 1.0]))
    cur.step()
    cur.step()
    assert cur.probs().tolist() == [0.5, 0.5, 0.0] and cur.l_max == 1  # not yet recomputed
    cur.step()
    assert cur.r_hat.tolist() == [1.0, 0.5, 0.0]
    w = torch.tensor([0.01, 0.51])
    assert torch.allclose(cur.probs()[:2], w / w.sum()) and cur.l_max == 1
    # a rate of exactly r_good does not advance (strictly above, as in the authors' code)
    cur.record(torch.tensor([0] * 5 + [1] * 5), torch.tensor([1.0] * 5 + [1.0] * 4 + [0.0]))
    for _ in range(3):
        cur.step()
    assert cur.r_hat.tolist()[:2] == pytest.approx([1.0, 0.8]) and cur.l_max == 1
    cur.record(torch.tensor([0, 1]), torch.tensor([1.0, 1.0]))  # only this period counts
    for _ in range(3):
        cur.step()
    assert cur.l_max == 2 and torch.allclose(cur.probs(), torch.full((3,), 1 / 3))
    state = cur.state_dict()
    again = CurriculumSampler([1, 1, 2], period=3)
    again.load_state_dict(state)
    assert again.updates == 9 and torch.equal(again.probs(), cur.probs())
    with pytest.raises(ValueError, match="period=0"):
        CurriculumSampler([1, 2], period=0)


@settings(max_examples=60, deadline=None)
@given(
    calls=st.lists(
        st.lists(st.tuples(st.integers(0, 2), st.sampled_from([0.0, 0.5, 1.0])), max_size=25),
        min_size=1, max_size=6,
    ),
    period=st.sampled_from([None, 2]),
)  # fmt: skip
def test_record_equals_one_episode_at_a_time(calls, period):
    """A batch of episodes is recorded as if they came one by one, in order (ring buffer,
    counts, period sums, the length bound's advance)."""
    fast = CurriculumSampler([1, 1, 2], r_good=0.5, window=4, min_episodes=2, period=period)
    slow = CurriculumSampler([1, 1, 2], r_good=0.5, window=4, min_episodes=2, period=period)
    for episodes in calls:
        task = torch.tensor([t for t, _ in episodes], dtype=torch.long)
        reward = torch.tensor([r for _, r in episodes])
        fast.record(task, reward)
        for t, r in episodes:  # the reference: one episode at a time, then one advance check
            slow.history[t, slow.count[t] % slow.window] = r
            slow.count[t] += 1
            slow.period_sum[t] += r
            slow.period_count[t] += 1
        slow.episodes += len(episodes)
        if period is None:
            slow._maybe_advance()
        fast.step(), slow.step()
        for key in ("history", "count", "period_sum", "period_count", "period_rate"):
            assert torch.equal(getattr(fast, key), getattr(slow, key)), key
        assert (fast.l_max, fast.episodes) == (slow.l_max, slow.episodes)

"""The evaluation's rounds: the episodes still owed dealt evenly among the rows."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_sketch.trainer.evaluate import deal_tasks


@settings(max_examples=200, deadline=None)
@given(n_tasks=st.integers(1, 30), per=st.integers(1, 60), n_rows=st.integers(1, 300))
def test_dealing_takes_as_few_rounds_as_the_rows_allow(n_tasks, per, n_rows):
    count = torch.zeros(n_tasks)
    rounds = 0
    while (count < per).any():
        task = deal_tasks(count, per, n_rows)
        assert task.shape == (n_rows,) and task.dtype == torch.long
        owed = (per - count).clamp_min(0)
        got = torch.bincount(task, minlength=n_tasks).float()
        if owed.sum() >= n_rows:  # a full round: only owed episodes, never more than owed
            assert (got <= owed).all(), (count, got)
            # evenly: every task dealt one is at most one episode ahead of any other owed one
            after = count + got
            dealt, short = got > 0, (after < per)
            if dealt.any() and short.any():
                assert after[dealt].max() <= after[short].min() + 1
        else:  # the last round: every owed episode dealt
            assert (got >= owed).all()
        count += got
        rounds += 1
    assert rounds == math.ceil(n_tasks * per / n_rows)


def test_the_first_round_of_the_crafting_evaluation_is_its_only_one():
    task = deal_tasks(torch.zeros(10), 100, 1000)
    assert torch.bincount(task).tolist() == [100] * 10


def test_dealing_with_nothing_owed_is_an_error():
    with pytest.raises(ValueError, match=r"no task owes an episode \(counts \[3, 4\]\)"):
        deal_tasks(torch.tensor([3.0, 4.0]), 3, 8)

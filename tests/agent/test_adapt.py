"""Adaptation (paper §4.5): a high-level policy over a trained run's frozen subpolicies."""

from __future__ import annotations

import pytest
import torch

from torchrl_sketch.trainer import Trainer

HELD = ["make bed", "make axe"]
BASE = {"seed": 7, "threads": 1, "collector": {"frames_per_batch": 320, "max_updates": 2},
        "eval": {"every": 0}, "logger": {"backend": "none"}}  # fmt: skip


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A (briefly) trained modular run on the paper's split."""
    run = tmp_path_factory.mktemp("source")
    Trainer({**BASE, "env": {"n_envs": 16, "holdout": "paper"}, "checkpoint": {"every": 2}},
            run_dir=run).train()  # fmt: skip
    return str(run / "checkpoint.pt")


def adapt_cfg(source, **agent):
    return {**BASE, "env": {"n_envs": 16, "tasks": HELD}, "checkpoint": {"every": 0},
            "agent": {"name": "adapt", "source": source, **agent}}  # fmt: skip


def test_frozen_subpolicies_stay_bit_identical_and_choices_change_only_at_a_stop(source):
    t = Trainer(adapt_cfg(source))
    low = [p.detach().clone() for p in t.actor.low.parameters()]
    high = [p.detach().clone() for p in t.actor.high.parameters()]
    t.train()
    assert all(torch.equal(a, b) for a, b in zip(low, t.actor.low.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(high, t.actor.high.parameters()))
    batch = next(iter(t.collector))
    choice, decided, step = batch["choice"], batch["decided"], batch["sketch_step"]
    first = torch.cat(
        [torch.ones_like(step[:, :1], dtype=torch.bool), batch["next", "done"].squeeze(-1)[:, :-1]],
        1,
    )  # an episode's first step
    moved = torch.cat(
        [torch.zeros_like(step[:, :1], dtype=torch.bool), step[:, 1:] != step[:, :-1]], 1
    )
    # the first column continues the previous batch: check from the second on
    assert torch.equal(decided[:, 1:], (first | moved)[:, 1:])
    assert bool((choice[:, 1:] == choice[:, :-1])[~decided[:, 1:]].all())
    end = choice == t.actor.end
    assert bool((batch["action"][end] == t.env.stop_action).all())


def test_subpolicies_may_keep_training(source):
    t = Trainer(adapt_cfg(source, train_subpolicies=True))
    with torch.no_grad():  # values away from the (zero) returns: non-zero advantages
        for p in t.critic.parameters():
            p.normal_()
    low = [p.detach().clone() for p in t.actor.low.parameters()]
    t.train()
    assert not all(torch.equal(a, b) for a, b in zip(low, t.actor.low.parameters()))


def test_resume_is_exact(source, tmp_path):
    full = Trainer({**adapt_cfg(source), "collector": {"frames_per_batch": 320, "max_updates": 4}})
    full.train()
    part = Trainer({**adapt_cfg(source), "checkpoint": {"every": 2}}, run_dir=tmp_path)
    part.train()
    resumed = Trainer({**adapt_cfg(source), "collector": {"frames_per_batch": 320, "max_updates": 4},
                       "checkpoint": {"every": 0, "resume": str(tmp_path / "checkpoint.pt")}})  # fmt: skip
    resumed.train()
    for a, b in zip(resumed.actor.high.parameters(), full.actor.high.parameters()):
        assert torch.equal(a, b)


def test_bad_sources_are_refused(source, tmp_path):
    with pytest.raises(ValueError, match="agent=adapt needs agent.source"):
        Trainer(adapt_cfg(None))
    with pytest.raises(ValueError, match="no such checkpoint"):
        Trainer(adapt_cfg(str(tmp_path / "nope.pt")))
    maze = tmp_path / "maze"
    Trainer({**BASE, "env": {"name": "maze", "n_envs": 8}, "checkpoint": {"every": 2}},
            run_dir=maze).train()  # fmt: skip
    with pytest.raises(ValueError, match=r"trained on the 'maze' world, this run is on 'craft'"):
        Trainer(adapt_cfg(str(maze / "checkpoint.pt")))
    with pytest.raises(
        ValueError, match=r"defined for the worlds \['craft', 'maze'\], not for 'cliff'"
    ):
        Trainer({**adapt_cfg(source), "env": {"name": "cliff"}})

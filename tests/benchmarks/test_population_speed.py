"""benchmarks/population_speed.py: the same runs alone and as one population, whole-episode
runs and runs on slices (the option-critic's), and the ratio named on the last line."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

TINY = ["env.n_envs=8", "collector.frames_per_batch=96", "env.max_steps=20"]


@pytest.mark.parametrize(
    "extra, unit",
    [([], "episode steps"), (["agent=option_critic", "curriculum=no_length"], "env steps")],
    ids=["episodes", "slices"],
)
def test_both_ways_train_the_same_updates_and_the_ratio_is_printed(extra, unit, capsys):
    import torch
    from population_speed import main

    threads = torch.get_num_threads()
    try:
        ratio = main(["--runs", "2", "--updates", "2", "--rounds", "1", *TINY, *extra])
    finally:
        torch.set_num_threads(threads)
    lines = capsys.readouterr().out.strip().splitlines()
    (round_line,) = [line for line in lines if line.startswith("round 1:")]
    assert f"{unit}/CPU s" in round_line and "2 runs x 2 updates" in round_line
    assert ratio > 0 and lines[-1].startswith(f"population_speed: 2 runs together {ratio:.2f}x")
    assert f"the recorded {unit} per CPU second" in lines[-1]

"""benchmarks/craft_multitask.py with every agent: a tiny run end to end, its last line and
its result file (with the best periodic evaluation, which the paper reports for the Q
automaton)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from torchrl_sketch.agents import AGENTS  # noqa: E402

TINY = ["threads=1", "env.n_envs=8", "collector.frames_per_batch=80", "collector.max_updates=2",
        "eval.every=1", "eval.episodes_per_task=1", "eval.n_envs=10", "checkpoint.every=0",
        "agent.learn_starts=32"]  # fmt: skip


@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_every_agent_runs_the_crafting_benchmark(agent, tmp_path, capsys):
    from craft_multitask import main

    over = [o for o in TINY if agent == "q_automaton" or "learn_starts" not in o]
    threads = torch.get_num_threads()
    try:
        result = main(["--agent", agent, "--recipe", "fast", "--minutes", "1",
                       "--eval-episodes", "1", "--out", str(tmp_path / "out"),
                       "--results", str(tmp_path / "results"), *over])  # fmt: skip
    finally:
        torch.set_num_threads(threads)
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith(f"craft multitask [{agent}]: mean completion {result['mean']:.2f} after ")
    saved = json.loads((tmp_path / "results" / f"{agent}_fast.json").read_text())
    assert saved["agent"] == agent and saved["frames"] == 160
    assert saved["best"]["update"] in (1, 2) and len(saved["per_task"]) == 10

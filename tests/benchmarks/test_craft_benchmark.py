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


# every agent that learns the multitask setting (adapt learns held-out tasks over a source run)
@pytest.mark.parametrize("agent", sorted(a for a in AGENTS if a != "adapt"))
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
    assert last.startswith(
        f"craft multitask [{agent}]: mean completion {result['mean']:.2f} after "
    )
    saved = json.loads((tmp_path / "results" / f"{agent}_fast.json").read_text())
    assert saved["agent"] == agent and saved["frames"] == 160
    assert saved["best"]["update"] in (1, 2) and len(saved["per_task"]) == 10


def test_the_comparison_table_and_its_readme_block(tmp_path):
    from compare_agents import table, write_readme

    for agent, mean in (("modular", 0.5), ("q_automaton", 0.25)):
        result = {"agent": agent, "mean": mean, "per_task": {"make plank": mean, "get gem": 0.0},
                  "frames": 1000, "episodes": 10, "minutes": 1.5,
                  "best": {"update": 2, "frames": 800, "episodes": 8, "completion": mean + 0.1}}  # fmt: skip
        (tmp_path / f"{agent}_fast.json").write_text(json.dumps(result))
    lines = table("craft", "fast", tmp_path).splitlines()
    assert lines[0].split("|")[1:-1] == [" agent ", " mean ", " paper ", " best periodic ",
                                         " env steps ", " episodes ", " minutes ",
                                         " make plank ", " get gem "]  # fmt: skip
    assert lines[2].split("|")[1:4] == [" modular ", " 0.50 ", " 0.89 "]
    assert lines[3].split("|")[1:5] == [" q_automaton ", " 0.25 ", " - ", " 0.35 (800) "]
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- agents:craft:fast -->\nold\n<!-- /agents:craft:fast -->\nend\n")
    write_readme("craft", "fast", tmp_path, readme)
    text = readme.read_text()
    assert "old" not in text and text.startswith("intro\n") and text.endswith("end\n")
    block = text.split("<!-- agents:craft:fast -->\n")[1].split("<!--")[0].splitlines()
    assert len(block) == 4 and block[2].startswith("| modular | 0.50 | 0.89 |")
    assert "make plank" not in block[0]  # the README keeps the summary columns

"""benchmarks/experiment_figures.py: what a figure's legend says about its arms."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from experiment_figures import plot_curves  # noqa: E402
from experiments import EXPERIMENTS  # noqa: E402


def test_the_figure_names_each_arms_reward_where_the_arms_are_not_rewarded_alike(tmp_path):
    exp = EXPERIMENTS["fig3b"]

    def runs(reward, n=1):
        return [{"frames": 1e6, "episodes": 1e4, "config": {"env": {"reward_on": reward}}}] * n

    def svg(table, name):
        curves = pd.DataFrame([{"arm": a, exp.x: x, "mean": 0.5, "mean_low": 0.4,
                                "mean_high": 0.6} for a in table for x in (1e3, 1e4)])  # fmt: skip
        plot_curves(exp, "faithful", "full", curves, table, tmp_path / name)
        return (tmp_path / f"{name}.svg").read_text()

    mixed = svg({"modular": runs("sketch_end", 3), "option_critic": runs("goal", 3)}, "mixed")
    assert "modular (3 seeds; rewarded at the final STOP)" in mixed
    assert "option-critic (3 seeds; rewarded at the goal)" in mixed
    alike = svg({"modular": runs("goal"), "option_critic": runs("goal")}, "alike")
    assert "modular (1 seed)" in alike and "rewarded" not in alike

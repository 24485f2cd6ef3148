"""benchmarks/cliff_multitask.py: its outcome table and an end-to-end run."""

from __future__ import annotations

import sys

import pytest
import torch
from helpers import cliff_cfg

from torchrl_sketch.trainer import Trainer, make_sketch_env


def test_cliff_benchmark_outcome_table_adds_up():
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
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

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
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
        again = main(["--minutes", "0", "--out", str(tmp_path / "b"),
                      "--figure", str(tmp_path / "fig" / "cliff.png"), *small,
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
        f"cliff multitask [modular]: mean completion {warm['mean']:.2f} after {warm['frames']} "
    )
    assert result["frames"] > 0 and again["frames"] == result["frames"]
    assert again["minutes"] == pytest.approx(result["minutes"]) and result["minutes"] > 0
    assert result["eval_mode"] == "mean" and result["other_mode"]["mode"] == "sample"
    assert set(result["other_mode"]["per_task"]) == {"path 0"}
    assert "with eval.mode=sample: mean completion" in out
    assert out.strip().splitlines()[-1].startswith("cliff multitask [modular]: mean completion ")
    assert (tmp_path / "a" / "path0" / "learning_curve_steps.png").stat().st_size > 0
    assert (tmp_path / "b" / "path0" / "result.json").is_file()
    for name in ("a/path0/completion_by_segments", "fig/cliff"):
        assert all((tmp_path / f"{name}.{ext}").stat().st_size > 0 for ext in ("png", "svg"))


def test_the_segments_figure_draws_each_group_and_the_final_as_a_star(tmp_path):
    from pathlib import Path

    import matplotlib

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from cliff_multitask import plot_by_segments

    segments = {"path 0": 1, "path 1": 1, "path 4": 2}
    history = [{"update": 1, "frames": 10, "episodes": 2, "l_max": 1,
                "per_task": {"path 0": 0.5, "path 1": 0.0, "path 4": 0.0}},
               {"frames": 20, "episodes": 4,
                "per_task": {"path 0": 1.0, "path 1": 0.5, "path 4": 0.25}}]  # fmt: skip
    seen = {}
    real = matplotlib.figure.Figure.savefig

    def spy(fig, out, **kw):
        ax = fig.axes[0]
        seen["lines"] = {ln.get_label(): (list(ln.get_xdata()), list(ln.get_ydata()))
                         for ln in ax.get_lines()}  # fmt: skip
        real(fig, out, **kw)

    matplotlib.figure.Figure.savefig = spy
    try:
        written = plot_by_segments(history, segments, tmp_path / "f.png", "t")
    finally:
        matplotlib.figure.Figure.savefig = real
    assert [p.suffix for p in written] == [".png", ".svg"]
    lines = seen["lines"]
    assert lines["all paths (3)"] == ([10], [pytest.approx(0.5 / 3)])
    assert lines["1-segment paths (2)"] == ([10], [0.25])
    stars = [v for k, v in lines.items() if k.startswith("_") and v[0] == [20]]
    assert [0.25] in [v[1] for v in stars] and [pytest.approx(1.75 / 3)] in [v[1] for v in stars]
    assert plot_by_segments([], segments, tmp_path / "none.png", "t") == []

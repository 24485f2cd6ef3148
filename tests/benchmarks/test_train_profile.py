"""benchmarks/train_profile.py: every part is timed, the parts add up to the run, and the
last line names the end-to-end rate per thread count."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))


def test_profile_parts_add_up(capsys):
    from train_profile import PARTS, main

    out = main(["--updates", "2", "--threads", "1", "--eval-every", "2", "--overlap",
                "--single-learner", "env.n_envs=16",
                "collector.frames_per_batch=256", "eval.n_envs=40", "eval.episodes_per_task=2"])  # fmt: skip
    r, single = out["results"]  # the recipe (the critic's thread), then the one-thread loss
    assert single["label"] == ", one-thread loss"
    for run in (r, single):
        assert run["frames"] == 512 and run["torch_threads"] == 1
        assert set(run["parts"]) == set(PARTS)
        measured = {k: v for k, v in run["parts"].items() if k != "evaluation (amortised)"}
        assert abs(sum(measured.values()) - run["wall"]) < 1e-6 * max(1.0, run["wall"])
        assert all(v >= 0 for k, v in measured.items() if k != "collector rest")
        assert run["parts"]["world"] > 0
    assert r["parts"]["loss, actor ‖ critic threads"] > 0 and r["parts"]["loss backward"] == 0
    assert single["parts"]["loss backward"] > 0 and single["parts"]["loss forward"] > 0
    assert single["parts"]["loss, actor ‖ critic threads"] == 0
    (o,) = out["overlap"]  # the same updates with collection beside the learner
    assert o["frames"] == 512 and o["collecting"] > 0 and 0 <= o["waited"] <= o["wall"]
    printed = capsys.readouterr().out.strip().splitlines()
    assert any("collector.overlap=true" in line and "x the synchronous run" in line
               for line in printed)  # fmt: skip
    assert any("the critic's thread" in line and "one-thread loss" in line for line in printed)
    last = printed[-1]
    assert last.startswith("train_profile: ") and "end to end with 1 thread(s)" in last

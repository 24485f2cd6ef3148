"""benchmarks/generalization.py: the whole pipeline (train on the split, zero-shot,
adaptation) on a tiny budget, its table, its last line and its result files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

TINY = ["threads=1", "env.n_envs=16", "collector.frames_per_batch=320", "collector.max_frames=640",
        "eval.episodes_per_task=2", "eval.n_envs=20"]  # fmt: skip


def test_the_pipeline_fills_the_cells_each_agent_has(tmp_path, capsys):
    from generalization import main

    threads = torch.get_num_threads()
    try:
        table = main(["--budget", "smoke", "--agents", "modular,joint,independent,option_critic",
                      "--out", str(tmp_path / "out"), "--results", str(tmp_path / "res"), *TINY])  # fmt: skip
    finally:
        torch.set_num_threads(threads)
    out = capsys.readouterr().out.strip().splitlines()
    m = table["modular"][0]
    assert out[-1] == (f"generalization: modular multitask {m['multitask']:.2f} zero-shot "
                       f"{m['zero-shot']:.2f} adaptation {m['adaptation']:.2f}")  # fmt: skip
    assert m["holdout"] == ["make bed", "make axe"] and set(m["zero-shot_per_task"]) == set(
        m["holdout"]
    )
    assert m["train"]["frames"] == 640 and m["adapt"]["frames"] == 640
    assert table["joint"][0]["adaptation"] is None and table["joint"][0]["zero-shot"] is not None
    assert table["independent"][0]["zero-shot"] is None
    oc = table["option_critic"][0]
    assert oc["zero-shot"] is None and oc["adaptation"] is not None and oc["adapt"]["frames"] == 640
    assert "independent zero-shot: — (a policy per task" in "\n".join(out)
    saved = json.loads((tmp_path / "res" / "modular_seed0.json").read_text())
    assert saved["multitask"] == m["multitask"] and len(saved["multitask_per_task"]) == 8
    # the authors' measure beside ours: the training episodes' success per training task
    assert set(saved["multitask_authors_per_task"]) == set(saved["multitask_per_task"])
    assert 0.0 <= saved["multitask_authors"] <= 1.0
    assert (tmp_path / "out" / "modular_seed0" / "adaptation_curve.png").stat().st_size > 0


def test_a_rerun_continues_the_training_phase_from_its_checkpoint(tmp_path, monkeypatch):
    from generalization import main

    from torchrl_sketch.trainer import Trainer

    loaded, load = [], Trainer.load_checkpoint

    def recording(self, path, *args, **kwargs):
        loaded.append(Path(path))
        return load(self, path, *args, **kwargs)

    monkeypatch.setattr(Trainer, "load_checkpoint", recording)
    argv = ["--budget", "smoke", "--agents", "modular", "--out", str(tmp_path / "out"),
            "--results", str(tmp_path / "res"), *TINY, "collector.max_frames=320"]  # fmt: skip
    threads = torch.get_num_threads()
    try:
        first = main(argv)["modular"][0]
        assert not loaded
        (tmp_path / "res" / "modular_seed0.json").unlink()  # as if stopped before the end
        second = main([*argv[:-1], "collector.max_frames=640"])["modular"][0]  # a longer budget
    finally:
        torch.set_num_threads(threads)
    assert tmp_path / "out" / "modular_seed0" / "train" / "checkpoint.pt" in loaded
    assert first["train"]["frames"] == 320 and second["train"]["frames"] == 640


def test_the_faithful_full_budget_counts_the_authors_episodes():
    """With the faithful recipe the full budget is the authors' 3M training episodes (and 500k
    of adaptation), evaluated every 500 updates; the improved recipe keeps its env steps."""
    from generalization import phase_bounds
    from hydra import compose, initialize_config_dir

    from torchrl_sketch.train import CONF

    assert phase_bounds("full", "faithful", "train") == [
        "collector.max_episodes=3000000", "collector.max_frames=null", "eval.every=500"]  # fmt: skip
    assert phase_bounds("full", "faithful", "adapt")[0] == "collector.max_episodes=500000"
    assert phase_bounds("full", "fast", "train") == [
        "collector.max_frames=30000000", "collector.max_episodes=null"]  # fmt: skip
    assert phase_bounds("full", "fast", "adapt")[-1] == "eval.every=25"
    assert phase_bounds("smoke", "faithful", "train")[0] == "collector.max_frames=300000"
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):  # the overrides compose
        cfg = compose("config", ["recipe=faithful", "agent=modular",
                                 *phase_bounds("full", "faithful", "train")])  # fmt: skip
    assert cfg.collector.max_episodes == 3_000_000 and cfg.collector.max_frames is None


def test_population_trains_the_seeds_together_then_each_adapts(tmp_path, monkeypatch):
    """``--population``: the seeds' training phases as one population (the faithful recipe's
    whole episodes), then each seed's cells; a rerun of an interrupted evaluation trains
    nothing more; the improved recipe's slices train as a population too, and runs that
    collect in a thread beside the learner are refused, naming why."""
    import generalization
    from generalization import main

    argv = ["--budget", "smoke", "--recipe", "faithful", "--agents", "modular", "--seeds", "0,1",
            "--population", "--out", str(tmp_path / "out"), "--results", str(tmp_path / "res"),
            "threads=1", "env.n_envs=8", "collector.frames_per_batch=96", "collector.max_episodes=null",
            "collector.max_frames=null", "collector.max_updates=2", "eval.episodes_per_task=2",
            "eval.n_envs=20", "curriculum.period=1"]  # fmt: skip
    seen, after = [], generalization.after_training

    def recording(agent, seed, *args):  # which result files exist as each seed's cells begin
        seen.append((seed, sorted(f.name for f in (tmp_path / "res").glob("*_seed*.json"))))
        return after(agent, seed, *args)

    monkeypatch.setattr(generalization, "after_training", recording)
    threads = torch.get_num_threads()
    try:
        rows = main(argv)["modular"]
        assert seen == [(0, []), (1, ["modular_seed0.json"])]  # each row written when done
        monkeypatch.undo()
        assert [r["seed"] for r in rows] == [0, 1]
        assert [r["train"]["population"] for r in rows] == [[0, 1], [0, 1]]
        assert (tmp_path / "out" / "modular_population_seeds0-1.pt").is_file()
        assert rows[0]["multitask_per_task"] != rows[1]["multitask_per_task"] or (
            rows[0]["multitask_authors_per_task"] != rows[1]["multitask_authors_per_task"]
        )
        assert all(r["adaptation"] is not None and r["adapt"]["frames"] > 0 for r in rows)
        # as if stopped during seed 1's adaptation: its training is spent, nothing is retrained
        (tmp_path / "res" / "modular_seed1.json").unlink()
        import torchrl_sketch.trainer.population as population

        def refuse(*args, **kwargs):
            raise AssertionError("a spent training phase was trained again")

        monkeypatch.setattr(population, "train_population", refuse)
        again = main(argv)["modular"]
        assert [r["seed"] for r in again] == [0, 1] and again[0] == rows[0]
        for key in ("train", "multitask_authors_per_task", "multitask_per_task"):  # the same run
            assert {
                k: v for k, v in again[1][key].items() if k not in ("calls", "call_minutes")
            } == {
                k: v for k, v in rows[1][key].items() if k not in ("calls", "call_minutes")
            }  # its training minutes too: the run's own, over its calls
        assert again[1]["train"]["calls"] == rows[1]["train"]["calls"] + 1
        monkeypatch.undo()

        def fast(name, *extra):
            return ["--budget", "smoke", "--agents", "modular", "--seeds", "0,1", "--population",
                    "--out", str(tmp_path / name), "--results", str(tmp_path / f"{name}_res"),
                    *TINY, *extra]  # fmt: skip

        sliced = main(fast("fast"))["modular"]  # the improved recipe's slices: a population too
        assert [r["train"]["population"] for r in sliced] == [[0, 1], [0, 1]]
        with pytest.raises(SystemExit, match="--population, modular: .*overlap=false"):
            main(fast("overlap", "collector.overlap=true"))
    finally:
        torch.set_num_threads(threads)

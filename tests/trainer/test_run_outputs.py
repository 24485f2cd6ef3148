"""What a run leaves behind and tells the user: the final evaluation (final.json, its time
limit, its place on the learning curve), the loggers' outputs (TensorBoard, wandb, CSV), the
progress bar's bound, the recipe/world check, and the evaluate command."""

from __future__ import annotations

import json

import pytest
import torch
from hydra import compose, initialize_config_dir

from torchrl_sketch import evaluate as cli
from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import ConfigError
from torchrl_sketch.trainer.logging import curve_data, flat_config, log_scalars


def small_cfg(**over):
    cfg = {
        "seed": 5,
        "env": {"n_envs": 8},
        "collector": {"frames_per_batch": 80, "max_updates": 3},
        "eval": {"every": 2, "episodes_per_task": 2, "n_envs": 40},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 3},
    }
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v) if isinstance(v, dict) else cfg.__setitem__(k, v)
    return cfg


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A run of 3 updates (evaluated at update 2) and its final evaluation."""
    run = tmp_path_factory.mktemp("run")
    t = Trainer(small_cfg(), run_dir=run)
    t.train()
    return t, t.finish(), run


def test_final_evaluation_is_written_and_drawn_at_its_own_x(finished):
    t, row, run = finished
    saved = json.loads((run / "final.json").read_text())
    assert saved == row and row["final"] and row["update"] == 3 and row["complete"]
    assert set(row["per_task"]) == set(t.env.task_names)
    assert all(n >= 2 for n in row["eval_episodes"].values())
    periodic = [h for h in t.history if not h.get("final")]
    assert len(periodic) == 1 and periodic[0]["update"] == 2
    assert row["episodes"] == t.episodes > periodic[0]["episodes"]
    data = curve_data(t.history, t.env.task_names)
    assert data["mean"]["x"] == [periodic[0]["episodes"]]
    assert data["mean"]["final_x"] == [t.episodes]
    assert data["mean"]["final_y"] == [row["completion"]]
    name = t.env.task_names[0]
    assert data[name]["y"] == [periodic[0]["per_task"][name]]
    assert (run / "learning_curve.png").stat().st_size > 5000


def test_final_evaluation_keeps_its_time_limit(tmp_path):
    t = Trainer(small_cfg(collector={"max_updates": 1}, eval={"every": 0, "final_minutes": 1e-9,
                                                              "episodes_per_task": 50}),
                run_dir=tmp_path)  # fmt: skip
    t.train()
    row = t.finish()
    assert not row["complete"] and sum(row["eval_episodes"].values()) < 50 * len(t.env.task_names)
    bounded = Trainer(small_cfg(collector={"max_updates": None, "max_minutes": 30.0}))
    assert bounded.final_minutes() == 3.0
    assert Trainer(small_cfg()).final_minutes() is None


def test_progress_follows_the_binding_bound():
    t = Trainer(small_cfg(collector={"max_updates": None, "max_frames": 400, "max_episodes": None},
                          eval={"every": 0}))  # fmt: skip
    assert t._progress() == 0.0
    t.train()
    assert t._progress() == 1.0 and t.frames == 400
    t.frames, t.updates = 100, 1
    assert t._progress() == 0.25
    unbounded = Trainer(small_cfg(collector={"max_updates": None, "max_episodes": None},
                                  eval={"target_completion": 0.5}))  # fmt: skip
    assert unbounded._progress() is None


def test_tensorboard_logs_config_scalars_and_the_final_table(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    t = Trainer(small_cfg(logger={"backend": "tensorboard"}), run_dir=tmp_path)
    t.train()
    t.finish()
    (events,) = [p.parent for p in (tmp_path / "tb").rglob("events.out.tfevents.*")][:1]
    acc = EventAccumulator(str(events), size_guidance={"tensors": 0})
    acc.Reload()
    scalars = acc.Tags()["scalars"]
    assert "eval/completion" in scalars and "final/completion" in scalars
    assert "train/loss_actor" in scalars
    tags = acc.Tags()["tensors"]
    assert any("final/per_task" in tag for tag in tags)  # the table, as text
    hparams = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert len(hparams) >= 2  # add_hparams writes its own run beside the scalars'


def test_wandb_logs_the_full_config_and_finishes_cleanly(tmp_path, monkeypatch):
    import wandb

    monkeypatch.setenv("WANDB_MODE", "offline")
    t = Trainer(small_cfg(logger={"backend": "wandb"}, collector={"max_updates": 1},
                          eval={"every": 0}), run_dir=tmp_path)  # fmt: skip
    t.train()
    logged = dict(t.logger.experiment.config)
    assert logged["loss"]["gamma"] == t.cfg.loss.gamma and logged["seed"] == 5
    assert logged["env"]["n_envs"] == 8 and logged["eval"]["episodes_per_task"] == 2
    summary = dict(t.logger.experiment.summary)  # the update's scalars, in one history row
    assert summary["train/episodes"] == t.episodes and summary["train/step"] == t.frames
    assert {"train/fps", "train/loss_actor"} <= summary.keys()
    t.finish()
    assert wandb.run is None and t.logger is None  # finished, not abandoned
    (run,) = list((tmp_path / "wandb").glob("offline-run-*"))
    assert list((run / "files" / "media" / "table").rglob("*.table.json"))  # the final table
    log = (tmp_path / "wandb" / "debug.log").read_text()
    assert "finishing run" in log and "got exitcode: 0" in log
    assert "abandon" not in log.lower() and "error" not in log.lower()


def test_an_updates_scalars_go_to_the_logger_in_one_call():
    calls = []

    class Recorder:
        def log_metrics(self, metrics, step=None):
            calls.append((dict(metrics), step))

    log_scalars(Recorder(), {"train/a": torch.tensor(1.5), "train/b": 2}, step=7)
    assert calls == [({"train/a": 1.5, "train/b": 2.0}, 7)]
    log_scalars(None, {"train/a": 1.0}, step=8)  # no logger: nothing
    assert len(calls) == 1


def test_csv_logger_writes_the_config_and_final_table(tmp_path):
    t = Trainer(small_cfg(logger={"backend": "csv"}, collector={"max_updates": 1},
                          eval={"every": 0}), run_dir=tmp_path)  # fmt: skip
    t.train()
    t.finish()
    texts = {p.name: p.read_text() for p in (tmp_path / "logs").rglob("*.txt")}
    assert any("loss.gamma: 0.9" in v for v in texts.values())
    assert any("| make plank |" in v for v in texts.values())
    assert any(p.parent.name == "final" for p in (tmp_path / "logs").rglob("*.csv"))


def test_flat_config_has_scalar_values():
    flat = flat_config({"a": {"b": 1, "c": [1, 2], "d": None}, "e": "x"})
    assert flat == {"a.b": 1, "a.c": "[1, 2]", "a.d": "None", "e": "x"}


def test_a_recipe_for_another_world_is_refused():
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=["env=cliff", "logger=none"])
        ok = compose("config", overrides=["recipe=cliff", "logger=none"])
        maze = compose("config", overrides=["env=maze", "logger=none"])
    assert cfg.recipe == "fast" and ok.recipe == "cliff" and ok.env.name == "cliff"
    with pytest.raises(ConfigError, match="recipe=fast is made for the craft and maze worlds, "
                                          "not env=cliff: add recipe=cliff"):  # fmt: skip
        Trainer(cfg)
    assert maze.recipe == "fast" and maze.env.n_envs == 1024  # maze keeps the fast recipe


# ---------------------------------------------------------------------- evaluate command
def test_evaluate_command_end_to_end(finished, tmp_path, capsys):
    t, row, run = finished
    out = tmp_path / "eval"
    argv = [f"checkpoint={run / 'checkpoint.pt'}", "episodes=3", "n_envs=40", f"out={out}",
            "record=mp4", "record_tasks=[make plank]", "max_frames=12", "threads=1"]  # fmt: skip
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    table = json.loads((out / "evaluation.json").read_text())
    assert table["update"] == 3 and table["agent"] == "modular" and table["world"] == "craft"
    assert set(table["per_task"]) == set(t.env.task_names) and table["episodes_per_task"] == 3
    assert "make plank" in printed and "completion" in printed
    (video,) = table["recordings"]
    import imageio.v3 as iio

    frames = iio.imread(video)
    assert frames.ndim == 4 and 2 <= frames.shape[0] <= 12


def test_evaluate_runs_new_tasks_zero_shot_and_refuses_bad_input(finished, tmp_path):
    _, _, run = finished
    ckpt = str(run / "checkpoint.pt")
    res = cli.evaluate_checkpoint(cli.parse_args([f"checkpoint={ckpt}", "episodes=2",
                                                  "n_envs=20", "tasks=[make plank,get gold]"]),
                                  progress=False)  # fmt: skip
    assert list(res["per_task"]) == ["make plank", "get gold"]
    with pytest.raises(ValueError, match="checkpoint=PATH is required"):
        cli.parse_args(["episodes=3"])
    with pytest.raises(ValueError, match="record='avi'"):
        cli.parse_args([f"checkpoint={ckpt}", "record=avi"])
    with pytest.raises(ValueError, match="bad argument.*epsiodes"):
        cli.parse_args([f"checkpoint={ckpt}", "epsiodes=3"])
    with pytest.raises(ValueError, match="key=value"):
        cli.parse_args([ckpt])
    assert cli.main(["episodes=3"]) == 2
    # a checkpoint without its config: the run folder's Hydra config, else a clear error
    state = torch.load(ckpt, weights_only=True)
    state.pop("config")
    old = tmp_path / "old"
    old.mkdir()
    torch.save(state, old / "checkpoint.pt")
    with pytest.raises(ValueError, match="holds no config"):
        cli.load_run(old / "checkpoint.pt")
    (old / ".hydra").mkdir()
    import yaml

    (old / ".hydra" / "config.yaml").write_text(yaml.safe_dump(small_cfg()))
    assert cli.load_run(old / "checkpoint.pt").updates == 3


def test_progress_bar_shows_the_run_folder_a_total_and_the_final_evaluation(tmp_path, capsys):
    t = Trainer(small_cfg(collector={"max_updates": None, "max_frames": 160}, eval={"every": 0}),
                run_dir=tmp_path, progress=True)  # fmt: skip
    t.train()
    t.finish()
    captured = capsys.readouterr()
    shown = captured.out + captured.err
    assert f"run folder: {tmp_path}" in shown
    assert "100%|" in shown and "<00:00" in shown  # the fraction of the bound, with an ETA
    assert "final evaluation" in shown and f"/{2 * len(t.env.task_names)}" in shown


def test_resume_auto_continues_the_run_folder_and_refuses_another_config(tmp_path):
    from torchrl_sketch.trainer import CheckpointError

    auto = {"checkpoint": {"every": 1, "resume": "auto"}, "eval": {"every": 0}}
    first = Trainer(small_cfg(collector={"max_updates": 2}, **auto), run_dir=tmp_path)
    assert first.updates == 0  # nothing to resume yet
    first.train()
    second = Trainer(small_cfg(collector={"max_updates": 4}, threads=1, **auto), run_dir=tmp_path)
    assert second.updates == 2 and second.calls == 1
    assert second.train()["calls"] == 2 and second.updates == 4
    with pytest.raises(CheckpointError, match=r"another config \(loss.gamma: 0.9 -> 0.5\)"):
        Trainer(small_cfg(loss={"gamma": 0.5}, **auto), run_dir=tmp_path)
    with pytest.raises(ValueError, match="needs a run folder"):
        Trainer(small_cfg(**auto))
    # a checkpoint written before an option existed resumes while the option is at its default
    path = tmp_path / "checkpoint.pt"
    state = torch.load(path, weights_only=True)
    del state["config"]["collector"]["overlap"]
    torch.save(state, path)
    assert Trainer(small_cfg(collector={"max_updates": 4}, **auto), run_dir=tmp_path).updates == 4
    with pytest.raises(CheckpointError, match=r"collector.overlap: None -> True"):
        Trainer(small_cfg(collector={"max_updates": 4, "overlap": True}, **auto), run_dir=tmp_path)

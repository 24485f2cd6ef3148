"""The launchers of ``experiments.py``: the arms as a Hydra config group, each job's
overrides, the config check of a checkpoint against its job, and the two ways of running the
grid (a Hydra multirun hosted in this process, or each arm's seeds as one population).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from experiment_specs import Experiment, ExperimentError, hydra_recipe

__all__ = ["check_job_configs", "job_overrides", "launch", "launch_pending",
           "launch_population", "launcher_overrides", "write_arms"]  # fmt: skip


def write_arms(exp: Experiment, folder: Path) -> Path:
    """The config group ``arm``: one file per arm, so one multirun sweeps ``+arm=a,b,...``."""
    from omegaconf import OmegaConf

    (folder / "arm").mkdir(parents=True, exist_ok=True)
    for name, arm in exp.arms.items():
        lines = ["# @package _global_", f"# {exp.name}, arm {name}: written by experiments.py",
                 "defaults:", *(f"  - override /{g}: {c}" for g, c in arm.groups.items()),
                 "  - _self_"]  # fmt: skip
        if arm.values:
            values = OmegaConf.from_dotlist([f"{k}={v}" for k, v in arm.values.items()])
            lines.append(OmegaConf.to_yaml(values).rstrip())
        (folder / "arm" / f"{name}.yaml").write_text("\n".join(lines) + "\n")
    return folder


def job_overrides(exp: Experiment, recipe: str, arms_dir: Path, overrides: list[str]) -> list[str]:
    return [f"hydra.searchpath=['file://{arms_dir}']", f"env={exp.world}",
            f"recipe={hydra_recipe(exp, recipe)}", "checkpoint.resume=auto", "logger=csv",
            "threads=1", *overrides]  # fmt: skip


def check_job_configs(exp: Experiment, recipe: str, overrides: list[str],
                      jobs: list[tuple[str, int, Path]]) -> None:  # fmt: skip
    """Refuses any ``(arm, seed, path)`` whose run was trained with another config than that
    job of the sweep: ``path`` a checkpoint, or (``.json``) a finished run's result file."""
    import json
    import tempfile

    from hydra import compose, initialize_config_dir

    from torchrl_sketch.train import CONF
    from torchrl_sketch.trainer.checkpoint import (
        CheckpointError,
        check_same_config,
        config_differences,
        shown_differences,
    )
    from torchrl_sketch.trainer.config import make_config

    if not jobs:
        return
    _fresh_hydra()
    with tempfile.TemporaryDirectory() as tmp, initialize_config_dir(CONF, version_base="1.3"):
        arms_dir = write_arms(exp, Path(tmp))
        for arm, seed, path in jobs:
            cfg = make_config(compose("config", job_overrides(exp, recipe, arms_dir, overrides)
                                      + [f"+arm={arm}", f"seed={seed}"]))  # fmt: skip
            if path.suffix == ".json":
                diff = config_differences(json.loads(path.read_text())["config"], cfg)
                if diff:
                    raise ExperimentError(
                        f"{exp.name}: --adopt {arm}:{seed}={path}: that run was trained with "
                        f"another config ({shown_differences(diff)}); it is not this job's run"
                    )
                continue
            try:
                check_same_config(path, cfg)
            except CheckpointError as err:
                raise ExperimentError(f"{exp.name}: {err}") from None


def launcher_overrides(launcher: str, jobs: int | None) -> list[str]:
    if launcher == "joblib":
        return ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs or os.cpu_count() or 1}"]
    if launcher == "slurm":  # conf/hydra/launcher/slurm.yaml
        return ["hydra/launcher=slurm"] + (
            [f"hydra.launcher.array_parallelism={jobs}"] if jobs else []
        )
    return []  # Hydra's basic launcher: one job after another, in this process


def launch(exp: Experiment, recipe: str, seeds, overrides, runs: Path, launcher, jobs) -> None:
    """``python -m torchrl_sketch.train -m`` over the arms and seeds, hosted in this process."""
    from torchrl_sketch import train

    arms_dir = write_arms(exp, runs / ".arms")
    argv = [train.__file__, "--multirun", f"hydra.sweep.dir='{runs}'",
            "hydra.sweep.subdir=${hydra:runtime.choices.arm}_seed${seed}",
            *launcher_overrides(launcher, jobs), f"+arm={','.join(exp.arms)}",
            f"seed={','.join(map(str, seeds))}", *job_overrides(exp, recipe, arms_dir, overrides)]  # fmt: skip
    saved, sys.argv = sys.argv, argv
    try:
        train.main()
    except SystemExit as err:  # Hydra reports a failed job, then exits
        if err.code not in (0, None):
            raise ExperimentError(
                f"{exp.name}: a job of the sweep in {str(runs)!r} failed (its error is printed "
                "above); the finished runs are kept: rerun the same command to resume"
            ) from None
    finally:
        sys.argv = saved


def launch_pending(exp: Experiment, recipe: str, todo: dict[str, list[int]], overrides,
                   runs: Path, launcher, jobs, population: bool = False) -> None:  # fmt: skip
    """Each arm's seeds still to run (``todo``): one multirun (or, with ``population``, one
    population per arm) per group of arms that run the same seeds."""
    from dataclasses import replace

    groups: dict[tuple, list[str]] = {}
    for arm, seeds in todo.items():
        if seeds:
            groups.setdefault(tuple(seeds), []).append(arm)
    for seeds, arms in groups.items():
        part = replace(exp, arms={a: exp.arms[a] for a in arms})
        if population:
            launch_population(part, recipe, list(seeds), overrides, runs)
        else:
            launch(part, recipe, list(seeds), overrides, runs, launcher, jobs)


def launch_population(exp: Experiment, recipe: str, seeds, overrides, runs: Path) -> None:
    """Each arm's seeds as one population in this process (``train_together``: their worlds
    stepped as one batch), in the same run folders as the sweep's jobs."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchrl_sketch.train import CONF, train_together

    arms_dir = write_arms(exp, runs / ".arms")
    for arm in exp.arms:
        _fresh_hydra()
        with initialize_config_dir(CONF, version_base="1.3"):
            cfgs = [OmegaConf.to_container(compose("config", job_overrides(
                exp, recipe, arms_dir, overrides) + [f"+arm={arm}", f"seed={s}"]), resolve=True)
                for s in seeds]  # fmt: skip
        state = runs / f"{arm}_population_seeds{'-'.join(map(str, seeds))}.pt"
        try:
            train_together(cfgs, [runs / f"{arm}_seed{s}" for s in seeds], state,
                           seed=104_729 + min(seeds))  # fmt: skip
        except ValueError as err:  # not a whole-episode recipe, or runs that cannot share
            raise ExperimentError(f"{exp.name} --population, arm {arm}: {err}") from None


def _fresh_hydra() -> None:
    """Forgets a config composition an earlier sweep's job left in this process."""
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()

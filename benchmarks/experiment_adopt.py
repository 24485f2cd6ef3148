"""Runs made outside a sweep, made its jobs' (``experiments.py --adopt``): a checkpoint the
sweep resumes, or a finished run's result file the sweep counts without running the job; and
which jobs are still to run."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from experiment_launch import check_job_configs
from experiment_results import trim
from experiment_specs import Experiment, ExperimentError

__all__ = ["adopt", "parse_adoption", "pending"]


def _result_of(arm: str, seed: int, path: Path) -> dict:
    """The finished run's result file at ``path``, or an error naming what it lacks."""
    try:
        result = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ExperimentError(f"--adopt {arm}:{seed}={path}: not a JSON file ({err})") from None
    missing = [k for k in ("config", "final", "curve") if k not in result]
    if missing:
        raise ExperimentError(
            f"--adopt {arm}:{seed}={path}: not the result file of a finished run (no "
            f"{', '.join(map(repr, missing))}); adopt its checkpoint instead"
        )
    return result


def adopt(exp: Experiment, recipe: str, seeds, overrides: list[str], runs: Path,
          results: Path, given: list[tuple[str, int, Path]]) -> None:  # fmt: skip
    """Makes each given run that job's (``<arm>_seed<N>``) after checking that the job would
    have trained it: an arm and seed of the sweep, nothing there yet, the same config (all of
    them checked before anything is written). A checkpoint (``.pt``) is copied into the job's
    run folder and the sweep resumes it; a result file (``.json``: a run's ``result.json``, or
    another experiment's copy of it) of a finished run goes to the results folder as the
    job's result, and the sweep does not run that job."""
    found = {}
    for arm, seed, path in given:
        if arm not in exp.arms or seed not in seeds:
            raise ExperimentError(
                f"--adopt {arm}:{seed}: {exp.name} runs the arms {', '.join(exp.arms)} with "
                f"the seeds {seeds}"
            )
        is_json = path.suffix == ".json"
        if not path.is_file():
            what = "result file" if is_json else "checkpoint"
            raise ExperimentError(f"--adopt {arm}:{seed}={path}: no such {what}")
        for held in (
            runs / f"{arm}_seed{seed}" / "checkpoint.pt",
            results / f"{arm}_seed{seed}.json",
        ):
            if held.exists():
                raise ExperimentError(
                    f"--adopt {arm}:{seed}: {str(held)!r} already holds that job's run; "
                    "nothing is replaced"
                )
        if is_json:
            found[arm, seed] = _result_of(arm, seed, path)
    check_job_configs(exp, recipe, overrides, given)
    for arm, seed, path in given:
        if (arm, seed) not in found:
            job = runs / f"{arm}_seed{seed}"
            job.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, job / "checkpoint.pt")
            print(f"{exp.name}: the run of {path} is {arm} seed {seed}")
            continue
        result = found[arm, seed]
        row = (dict(result) if "experiment" in result  # already an experiment's copy
               else trim(result, exp, arm, seed, path.parent))  # fmt: skip
        src = {k: row.get(k) for k in ("experiment", "arm", "seed")}
        row.update(experiment=exp.name, arm=arm, seed=seed,
                   adopted_from={"path": str(path), **src})  # fmt: skip
        results.mkdir(parents=True, exist_ok=True)
        (results / f"{arm}_seed{seed}.json").write_text(json.dumps(row, indent=1))
        print(f"{exp.name}: the finished run of {path} is {arm} seed {seed} (its result file)")


def pending(exp: Experiment, seeds, runs: Path, results: Path) -> dict[str, list[int]]:
    """Per arm, the seeds whose job is to run: all but those finished elsewhere (a result file
    in the results folder, no run folder with a checkpoint to resume)."""
    return {arm: [s for s in seeds
                  if not (results / f"{arm}_seed{s}.json").is_file()
                  or (runs / f"{arm}_seed{s}" / "checkpoint.pt").is_file()]
            for arm in exp.arms}  # fmt: skip


def parse_adoption(text: str) -> tuple[str, int, Path]:
    """``ARM:SEED=PATH`` as ``(arm, seed, path)`` (argparse's ``type`` of ``--adopt``)."""
    try:
        job, path = text.split("=", 1)
        arm, seed = job.split(":")
        return arm.strip(), int(seed), Path(path)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected ARM:SEED=CHECKPOINT or ARM:SEED=RESULT.json, e.g. "
            "modular:0=outputs/run/checkpoint.pt"
        ) from None

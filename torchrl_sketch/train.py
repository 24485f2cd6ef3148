"""Hydra CLI: ``python -m torchrl_sketch.train env=craft agent=modular seed=3 ...``.

Config groups live in ``conf/`` (env, agent, loss, optim, curriculum, collector, eval, logger,
recipe) over the schemas of :mod:`torchrl_sketch.trainer.config`. Each run writes its outputs
(checkpoint, learning curve, logs, ``final.json`` and ``result.json``) to Hydra's run
folder; ``checkpoint.resume=auto`` continues the run folder's own run (a sweep's jobs resume
where an earlier call stopped), and a run that already ended at its budget with its
``result.json`` written is left as it is (no second final evaluation, no call counted),
unless its final evaluation had fewer episodes per task than the config now asks for: then
that call only evaluates again.
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_sketch.perf import tune_malloc
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import config_dir
from torchrl_sketch.trainer.logging import close_logger

CONF = config_dir()


def format_table(names: list[str], values: list[float]) -> str:
    width = max(len(n) for n in names)
    lines = [f"{'task':<{width}}  completion"]
    lines += [f"{n:<{width}}  {v:10.3f}" for n, v in zip(names, values)]
    lines.append(f"{'mean':<{width}}  {sum(values) / len(values):10.3f}")
    return "\n".join(lines)


def write_result(trainer: Trainer, summary: dict, final: dict, path: Path,
                 population: list[int] | None = None) -> Path:  # fmt: skip
    """The run's result file: its config, budget used (env steps, episodes, updates, minutes,
    the calls it took), the evaluation curve, the best and the final per-task tables; for a
    run trained in a population, the seeds of its population (its minutes are then the
    population's wall-clock, shared by all its runs)."""
    from omegaconf import OmegaConf

    result = {
        "config": OmegaConf.to_container(trainer.cfg, resolve=True),
        "updates": trainer.updates, "frames": trainer.frames, "episodes": trainer.episodes,
        "minutes": trainer.elapsed / 60, "calls": trainer.calls, "fps": summary["fps"],
        "curve": [h for h in trainer.history if not h.get("final")],
        "best": trainer.best(), "final": final,
        **({} if population is None else {"population": population}),
    }  # fmt: skip
    path.write_text(json.dumps(result, indent=1))
    return path


def finished_result(trainer: Trainer, path: Path) -> dict | None:
    """The result file at ``path`` if ``trainer`` resumed a run that had already ended at its
    budget and written it (same updates and env steps) with a final evaluation of at least
    the episodes per task this config asks for, else None (a final evaluation of fewer
    episodes is run again)."""
    if not (trainer.budget_spent() and path.is_file()):
        return None
    result = json.loads(path.read_text())
    same = (result.get("updates"), result.get("frames")) == (trainer.updates, trainer.frames)
    final = result.get("final")
    if not same or final is None:
        return None
    counts = final.get("eval_episodes") or {}
    enough = bool(counts) and min(counts.values()) >= trainer.final_episodes()
    return result if enough and final.get("complete", True) else None


def train_together(cfgs: list, run_dirs: list[Path], state_path: Path, seed: int = 0) -> list:
    """The runs of ``cfgs`` (one env config, one way of collecting) as one population
    (:func:`~torchrl_sketch.trainer.population.train_population`), each in its run folder as
    a job of :func:`main` would be: resumed from its checkpoint, its final evaluation and
    ``result.json`` written; runs already ended are left out. Returns the final completions."""
    from omegaconf import OmegaConf

    from torchrl_sketch.trainer.population import train_population

    done, todo = {}, []
    for i, (cfg, run_dir) in enumerate(zip(cfgs, run_dirs)):
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / ".hydra").mkdir(exist_ok=True)
        (run_dir / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
        trainer = Trainer(cfg, run_dir=run_dir, progress=not todo)  # one bar: the first run's
        result = finished_result(trainer, run_dir / "result.json")
        if result is not None:
            close_logger(trainer.logger)
            done[i] = result["final"]["completion"]
        else:
            todo.append((i, trainer, run_dir))
    if todo:
        summaries = train_population([t for _, t, _ in todo], state_path, seed)
        for (i, trainer, run_dir), summary in zip(todo, summaries):
            final = trainer.finish()
            write_result(trainer, summary, final, run_dir / "result.json",
                         population=[t.seed for _, t, _ in todo])  # fmt: skip
            done[i] = final["completion"]
            print(f"{run_dir}: completion {final['completion']:.3f} after {summary['episodes']} "
                  f"episodes, {summary['minutes']:.1f} min (the population's)")  # fmt: skip
    return [done[i] for i in range(len(cfgs))]


@hydra.main(config_path=CONF, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    tune_malloc()
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    trainer = Trainer(cfg, run_dir=run_dir, progress=True)
    done = finished_result(trainer, run_dir / "result.json")
    if done is not None:  # a sweep's rerun: nothing to train, the final evaluation is written
        close_logger(trainer.logger)
        print(f"the run in {run_dir} ended at its budget ({trainer.updates} updates, "
              f"{trainer.calls} calls); its result.json is left as it is")  # fmt: skip
        return done["final"]["completion"]
    summary = trainer.train()
    final = trainer.finish()  # evaluated, plotted, logged, written to final.json
    write_result(trainer, summary, final, run_dir / "result.json")
    curve = run_dir / "learning_curve.png"
    print(format_table(list(final["per_task"]), list(final["per_task"].values())))
    print(
        f"updates {summary['updates']}, episodes {summary['episodes']}, env steps "
        f"{summary['frames']}, {summary['minutes']:.1f} min, {summary['fps']:,.0f} env steps/s; "
        f"outputs in {run_dir}" + (f" (learning curve: {curve.name})" if curve.is_file() else "")
    )
    return final["completion"]


if __name__ == "__main__":
    main()

"""Evaluate a checkpoint: ``python -m torchrl_sketch.evaluate checkpoint=PATH [key=value ...]``
(or the ``torchrl-sketch-evaluate`` command).

Loads any checkpoint of ``torchrl_sketch.train`` (its config travels inside it; for a
checkpoint written before that, the run folder's ``.hydra/config.yaml`` is read), evaluates
the policy on fresh worlds under the training evaluation's protocol (every task to at least
``episodes`` episodes, sampled actions by default), also the held-out tasks from their
sketches when the run held tasks out and the agent reads sketches, prints the per-task table,
writes it as JSON and, with ``record=gif`` or ``record=mp4``, records one rollout per chosen
task.

Options (``key=value``): ``checkpoint`` (required), ``episodes`` (per task, 500),
``n_envs`` (worlds stepped together, 1000), ``mode`` (``sample`` | ``mean``, default: the
run's), ``seed`` (of the fresh worlds, 0), ``tasks`` (a list of the world's task names to
evaluate instead of the run's; new tasks run zero-shot from their sketches), ``record``
(``gif`` | ``mp4``), ``record_tasks`` (default: every evaluated task), ``fps`` (8),
``max_frames`` (per recording, 500), ``out`` (the output folder; default: the checkpoint's
folder), ``threads``, and ``run.<key>=<value>`` to override the run's own config (e.g.
``run.env.data=my_tasks.yaml tasks=[...]`` for tasks of a user's task file).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

__all__ = ["EvaluateConfig", "load_run", "evaluate_checkpoint", "record_rollouts", "main"]

RECORD_FORMATS = ("gif", "mp4")


@dataclass
class EvaluateConfig:
    """The options of ``torchrl_sketch.evaluate`` (see the module's docstring)."""

    checkpoint: str | None = None
    episodes: int = 500
    n_envs: int = 1000
    mode: str | None = None
    seed: int = 0
    tasks: list[str] | None = None
    record: str | None = None
    record_tasks: list[str] | None = None
    fps: float = 8.0
    max_frames: int = 500
    out: str | None = None
    threads: int | None = None
    run: dict[str, Any] = field(default_factory=dict)  # overrides of the run's config


def parse_args(argv: list[str]) -> EvaluateConfig:
    """``key=value`` arguments as an :class:`EvaluateConfig`; unknown keys and wrong types
    raise ``ValueError`` naming them."""
    bad = [a for a in argv if "=" not in a]
    if bad:
        raise ValueError(
            f"arguments must be key=value, got {bad}; e.g. checkpoint=run/checkpoint.pt"
        )
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(EvaluateConfig), OmegaConf.from_dotlist(argv))
    except OmegaConfBaseException as err:
        raise ValueError(f"bad argument: {err}") from None
    out = EvaluateConfig(**OmegaConf.to_container(cfg))
    if not out.checkpoint:
        raise ValueError("checkpoint=PATH is required (a checkpoint.pt of torchrl_sketch.train)")
    if out.record is not None and out.record not in RECORD_FORMATS:
        raise ValueError(f"record={out.record!r}: expected one of {list(RECORD_FORMATS)}")
    if out.episodes < 1 or out.n_envs < 1 or out.max_frames < 1:
        raise ValueError(
            f"episodes={out.episodes}, n_envs={out.n_envs}, max_frames={out.max_frames}: "
            "expected positive numbers"
        )
    return out


def _run_config(path: Path, state: dict) -> dict:
    """The training config of the checkpoint at ``path``: the one inside it, else its run
    folder's ``.hydra/config.yaml``."""
    if state.get("config") is not None:
        return state["config"]
    hydra_cfg = path.parent / ".hydra" / "config.yaml"
    if hydra_cfg.is_file():
        return OmegaConf.to_container(OmegaConf.load(hydra_cfg), resolve=True)
    raise ValueError(
        f"checkpoint {str(path)!r} holds no config (written by an older torchrl-sketch) and "
        f"its folder has no .hydra/config.yaml; retrain or copy the run's config there"
    )


def load_run(checkpoint: str | Path, threads: int | None = None):
    """A :class:`~torchrl_sketch.trainer.Trainer` holding the checkpoint's run exactly as it
    was saved (no training, no logger, no run folder)."""
    from torchrl_sketch.trainer import Trainer
    from torchrl_sketch.trainer.checkpoint import CheckpointError

    path = Path(checkpoint)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read ({err})") from err
    if not isinstance(state, dict) or "format_version" not in state:
        raise CheckpointError(f"{str(path)!r} is not a torchrl-sketch checkpoint")
    cfg = OmegaConf.create(_run_config(path, state))
    cfg.logger.backend = "none"
    cfg.checkpoint.resume, cfg.checkpoint.init = str(path), None
    if threads is not None:
        cfg.threads = threads
    return Trainer(cfg, run_dir=None)


def evaluate_checkpoint(opts: EvaluateConfig, progress: bool = True) -> dict[str, Any]:
    """The per-task completion of ``opts.checkpoint`` (and of its held-out tasks, zero-shot),
    as the JSON-ready table that :func:`main` prints and writes."""
    from tqdm.auto import tqdm

    from torchrl_sketch.trainer import NoZeroShot, evaluate, make_sketch_env, zero_shot

    trainer = load_run(opts.checkpoint, threads=opts.threads)
    cfg = trainer.cfg
    mode = opts.mode or cfg.eval.mode
    if opts.tasks is not None or opts.run:  # the same agent on another task table
        tasks = {} if opts.tasks is None else {"env": {"tasks": list(opts.tasks), "holdout": None}}
        cfg = OmegaConf.merge(OmegaConf.to_container(cfg, resolve=True), opts.run, tasks)
        cfg.checkpoint.resume = None
    torch.manual_seed(opts.seed)
    env = make_sketch_env(cfg, opts.n_envs, opts.seed, evaluation=True)
    if list(env.symbols) != list(trainer.env.symbols):
        raise ValueError(
            f"tasks={opts.tasks}: their sketch layer has the symbols {list(env.symbols)}, this "
            f"checkpoint's agent was trained on {list(trainer.env.symbols)} (an agent with a "
            "policy per task runs only the tasks it was trained on)"
        )
    total = len(env.task_names) * opts.episodes
    with tqdm(total=total, unit="ep", desc="evaluation", disable=not progress) as bar:
        per_task = evaluate(env, trainer.eval_actor, opts.episodes, mode=mode,
                            progress=lambda n: bar.update(n - bar.n))  # fmt: skip
    table = dict(zip(env.task_names, per_task.tolist()))
    result: dict[str, Any] = {
        "checkpoint": str(opts.checkpoint), "world": cfg.env.name, "agent": cfg.agent.name,
        "update": trainer.updates, "frames": trainer.frames, "episodes": trainer.episodes,
        "episodes_per_task": opts.episodes, "mode": mode, "seed": opts.seed,
        "per_task": table, "completion": float(per_task.mean()),
    }  # fmt: skip
    if opts.tasks is None and trainer.holdout:
        try:
            held = zero_shot(trainer, opts.episodes, opts.n_envs, seed=opts.seed + 1, mode=mode)
            result["held_out"] = held
            result["held_out_completion"] = sum(held.values()) / len(held)
        except NoZeroShot as err:
            result["held_out_why"] = str(err)
    result["_env"], result["_trainer"], result["_cfg"] = env, trainer, cfg
    return result


def record_rollouts(
    trainer, cfg, tasks: list[str], out: Path, fmt: str, fps: float, max_frames: int, seed: int
) -> list[Path]:
    """One rollout per task of ``tasks`` on a fresh world, its annotated frames (board, task,
    sketch with the current subtask, inventory, legend) written to ``out/<task>.<fmt>``."""
    from torchrl.envs.utils import set_exploration_type, step_mdp

    from torchrl_sketch.envs.render import write_frames
    from torchrl_sketch.trainer import make_sketch_env
    from torchrl_sketch.trainer.evaluate import exploration_for

    env = make_sketch_env(cfg, 1, seed, evaluation=True)
    unknown = [t for t in tasks if t not in env.task_names]
    if unknown:
        raise ValueError(f"record_tasks: {unknown} are not evaluated; tasks: {env.task_names}")
    written = []
    for task in tasks:
        env = make_sketch_env(cfg, 1, seed, evaluation=True)
        probs = torch.zeros(len(env.task_names))
        probs[env.task_names.index(task)] = 1.0
        env.task_probs = probs
        frames = []
        with torch.no_grad(), set_exploration_type(exploration_for(cfg.eval.mode)):
            td = env.reset()
            frames.append(torch.as_tensor(env.render("frame")))
            for _ in range(max_frames - 1):
                td = env.step(trainer.eval_actor(td))
                frames.append(torch.as_tensor(env.render("frame")))
                if bool(td["next", "done"].any()):
                    break
                td = step_mdp(td)
        name = task.replace(" ", "_").replace("/", "_")
        written += write_frames(torch.stack(frames), out / f"{name}.{fmt}", fps=fps)
    return written


def format_result(result: dict[str, Any]) -> str:
    from torchrl_sketch.train import format_table

    lines = [format_table(list(result["per_task"]), list(result["per_task"].values()))]
    if "held_out" in result:
        lines += ["held-out tasks, zero-shot:"]
        lines += [format_table(list(result["held_out"]), list(result["held_out"].values()))]
    elif "held_out_why" in result:
        lines += [f"held-out tasks: no zero-shot cell ({result['held_out_why']})"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """The command line: prints the table, writes ``evaluation.json`` (and the recordings)
    into ``out`` (default: the checkpoint's folder)."""
    from torchrl_sketch.perf import tune_malloc

    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    try:
        opts = parse_args(argv)
    except ValueError as err:
        print(f"torchrl_sketch.evaluate: {err}", file=sys.stderr)
        return 2
    tune_malloc()
    result = evaluate_checkpoint(opts)
    env, trainer, cfg = result.pop("_env"), result.pop("_trainer"), result.pop("_cfg")
    out = Path(opts.out) if opts.out else Path(opts.checkpoint).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    print(format_result(result))
    if opts.record:
        tasks = opts.record_tasks or list(env.task_names)
        files = record_rollouts(trainer, cfg, tasks, out / "rollouts", opts.record, opts.fps,
                                opts.max_frames, opts.seed)  # fmt: skip
        result["recordings"] = [str(f) for f in files]
        print(f"recorded {len(files)} rollouts in {out / 'rollouts'}")
    path = out / "evaluation.json"
    path.write_text(json.dumps(result, indent=1))
    print(
        f"evaluation of {opts.checkpoint}: completion {result['completion']:.3f}; table in {path}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

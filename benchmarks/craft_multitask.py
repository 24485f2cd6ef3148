"""An agent (the modular one by default) on the 10 crafting tasks (paper Table 1, "multitask"
column).

Trains with a Hydra recipe until a target completion or a time budget, then evaluates every
task on at least 500 fresh episodes and prints the per-task table, the episodes used, the
wall-clock and the end-to-end env steps per second.

Usage:
    python benchmarks/craft_multitask.py [--recipe faithful|slices|fast]
        [--agent modular|independent|joint|option_critic|q_automaton]
        [--minutes 30] [--frames N] [--target 0.89] [--results DIR] [overrides ...]

Extra arguments are Hydra overrides (e.g. ``env.n_envs=200 seed=1``). The last line reads
``craft multitask [<agent>]: mean completion <M> after <E> episodes in <T> min``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_sketch.perf import tune_malloc
from torchrl_sketch.train import CONF, format_table
from torchrl_sketch.trainer import Trainer, evaluate, make_sketch_env


def main(argv: list[str] | None = None, env: str = "craft", doc: str | None = None) -> dict:
    """Trains on every task of ``env`` and prints the table (shared by the maze benchmark)."""
    p = argparse.ArgumentParser(description=(doc or __doc__).split("\n")[0])
    p.add_argument("--recipe", default="faithful")
    p.add_argument("--agent", default="modular", help="the agent (modular, independent, ...)")
    p.add_argument("--minutes", type=float, default=30.0, help="training time budget")
    p.add_argument("--frames", type=int, default=None, help="env-step budget (none: no limit)")
    p.add_argument(
        "--results", default=None, help="also write result.json as <results>/<agent>_<recipe>.json"
    )
    p.add_argument(
        "--target", type=float, default=0.89, help="stop once the periodic eval reaches it"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=500, help="final evaluation episodes per task"
    )
    p.add_argument("--out", default=f"outputs/bench_{env}_multitask")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    tune_malloc()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[
                f"env={env}",
                f"recipe={args.recipe}",
                f"agent={args.agent}",
                f"seed={args.seed}",
                "logger=csv",
                f"collector.max_minutes={args.minutes}",
                f"eval.target_completion={args.target}",
                "collector.max_episodes=null",
                f"collector.max_frames={'null' if args.frames is None else args.frames}",
                *args.overrides,
            ],  # fmt: skip
        )
    cfg = OmegaConf.to_container(cfg, resolve=True)
    out = (
        Path(args.out) / args.recipe
        if args.agent == "modular"
        else Path(args.out) / (f"{args.agent}_{args.recipe}")
    )
    trainer = Trainer(cfg, run_dir=out, progress=True)
    start = time.perf_counter()
    summary = trainer.train()
    train_minutes = (time.perf_counter() - start) / 60
    final_env = make_sketch_env(cfg, 1000, args.seed + 12345, evaluation=True)
    per_task = evaluate(
        final_env, trainer.eval_actor, args.eval_episodes, mode=trainer.cfg.eval.mode
    ).tolist()
    mean = sum(per_task) / len(per_task)
    best = trainer.best()  # of the periodic evaluations: the paper reports the Q automaton's best
    trainer.history.append(
        {
            "episodes": trainer.episodes,
            "completion": mean,
            "per_task": dict(zip(trainer.env.task_names, per_task)),
        }
    )
    trainer.plot()
    print(format_table(trainer.env.task_names, per_task))
    print(
        f"recipe {args.recipe}: {summary['updates']} updates, {summary['episodes']:,} episodes, "
        f"{summary['frames']:,} env steps in {train_minutes:.1f} min ({summary['fps']:,.0f} env steps/s end to end, "
        f"evaluations included); final evaluation: {args.eval_episodes} episodes per task"
    )
    result = {"recipe": args.recipe, "agent": args.agent, "mean": mean, "per_task": dict(zip(trainer.env.task_names, per_task)),
              "episodes": summary["episodes"], "frames": summary["frames"], "minutes": train_minutes,
              "fps": summary["fps"], "history": trainer.history}  # fmt: skip
    result["best"] = best
    (out / "result.json").write_text(json.dumps(result, indent=1))
    if args.results:
        dest = Path(args.results) / f"{args.agent}_{args.recipe}.json"
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(json.dumps(result, indent=1))
    if best is not None:
        print(
            f"best periodic evaluation: {best['completion']:.2f} at update {best['update']} "
            f"({best['frames']:,} env steps, {best['episodes']:,} episodes); final {mean:.2f}"
        )
    print(
        f"{env} multitask [{args.agent}]: mean completion {mean:.2f} after {summary['episodes']} "
        f"episodes in {train_minutes:.1f} min"
    )
    return result


if __name__ == "__main__":
    main()

"""Modular agent on the cliff world's paths (paper §4.2, Fig. 2b).

Trains the continuous modular agent (``recipe=cliff``: clipped-Normal torques and a STOP head
per direction symbol, PPO + GAE + Adam) until a target completion or a time budget, then
evaluates every path on fresh episodes and prints the per-path completion table, the env
steps used and the wall-clock, and writes the learning curve (completion against env steps).

Usage:
    python benchmarks/cliff_multitask.py [--tasks all|single|"path 0,path 1"] [--minutes 10]
        [--target 0.8] [--figure benchmarks/figures/cliff_all_paths.png] [overrides ...]

``--tasks single`` trains on the four single-segment paths (north, east, south, west) only.
Extra arguments are Hydra overrides (e.g. ``threads=1 env.n_threads=1 seed=1``);
``checkpoint.init=PATH`` starts from another run's policy (a curriculum stage: the single-segment
paths, then all of them), whose env steps and minutes then count in the totals. The last line
reads ``cliff multitask [<agent>]: mean completion <M> after <S> env steps in <T> min``
(``--agent`` picks modular, independent, joint or option_critic). Besides the per-path curves
(``learning_curve_steps.png``), ``completion_by_segments.png`` (and ``--figure``) shows the mean
over all paths and over the paths of each segment count, with the curriculum's ℓ_max.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl_sketch.envs import load_cliff_rules

from torchrl_sketch.perf import tune_malloc
from torchrl_sketch.train import CONF, format_table
from torchrl_sketch.trainer import Trainer, evaluate, make_sketch_env
from torchrl_sketch.trainer.logging import plot_learning_curve


def select_tasks(spec: str, rules_path: str | None = None) -> list[str] | None:
    """``all`` -> None (every path); ``single`` -> the 1-segment paths; else comma-separated names."""
    rules = load_cliff_rules(rules_path)
    names = [t.name for t in rules.tasks]
    if spec == "all":
        return None
    if spec == "single":
        return [t.name for t in rules.tasks if len(t.sketch) == 1]
    chosen = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [c for c in chosen if c not in names]
    if unknown or not chosen:
        raise SystemExit(f"--tasks: unknown path(s) {unknown or chosen}; paths: {names}")
    return chosen


KINDS = ("goal", "tipped over", "fell off", "quit", "subtask limit", "timed out")


def outcomes(env, actor, episodes: int, mode: str = "sample") -> dict[str, dict]:
    """How the episodes of ``actor`` end, per path and per path length.

    ``"paths"``: per path, the fractions that reach the goal, tip over on the path (torso
    tilted past ``upright_min``), fall off it (torso below the tiles), end the sketch short of
    the goal by their own STOP ("quit") or by the STOP that ``max_subtask_steps`` forces
    ("subtask limit"), and time out; and the mean share of the path walked. ``"lengths"``:
    per path length in tiles past the start tile (all segments together), the episodes and
    the share that reach the goal. One episode per ant per round (as
    :func:`torchrl_sketch.trainer.evaluate`), ``episodes`` in all, tasks drawn uniformly;
    the world's state is read before the auto-reset. ``mode``: sampled actions or their mode (``eval.mode``).
    """
    import torch
    from torchrl.envs.utils import set_exploration_type

    from torchrl_sketch.trainer import exploration_for

    world, names = env.world, env.task_names
    n = len(names)
    tally = torch.zeros(n, len(KINDS))
    walked = torch.zeros(n)
    by_length = torch.zeros(world.rules.max_tiles, 2)  # (episodes, goals) per path length
    env.task_probs = torch.ones(n)  # uniform, whatever an earlier evaluation left there
    with torch.no_grad(), set_exploration_type(exploration_for(mode)):
        while tally.sum() < episodes:
            td = env.reset()
            pending = torch.ones(env.batch_size[0], dtype=torch.bool)
            while pending.any():
                forced = env.subtask_steps >= env.max_subtask_steps  # before this step
                # the ants that have finished stand (TorchRL's partial steps)
                data = env.step(actor(td).set("_step", pending.clone()))
                nxt = data["next"]
                done = nxt["done"].reshape(-1) & pending
                if done.any():
                    won = nxt["success"].reshape(-1)
                    fell = world.failed().reshape(-1) & ~won
                    low = world.physics_state()["qpos"][:, 2] < world.fall_height
                    timeout = nxt["truncated"].reshape(-1) & ~won & ~fell
                    task = data["task"].reshape(-1)
                    # the sketch ended short of the goal: a quit unless the limit forced STOP
                    kind = torch.full_like(task, 3)
                    kind[forced.reshape(-1) & (data["stop"].reshape(-1) == 0)] = 4
                    kind[timeout] = 5
                    kind[fell] = torch.where(low, 2, 1)[fell]
                    kind[won] = 0
                    length = world.n_tiles - 1
                    share = world.progress.float() / length.clamp_min(1).float()
                    ones = torch.ones(int(done.sum()))
                    tally.index_put_((task[done], kind[done]), ones, True)
                    walked.index_add_(0, task[done], share.clamp(0, 1)[done])
                    by_length.index_add_(0, length[done], torch.stack([ones, won[done].float()], 1))
                    pending &= ~done
                td = env.maybe_reset(env.step_mdp(data))
    count = tally.sum(1).clamp_min(1)
    paths = {
        name: {**{k: float(tally[i, j] / count[i]) for j, k in enumerate(KINDS)},
               "path walked": float(walked[i] / count[i]), "episodes": int(tally[i].sum())}
        for i, name in enumerate(names)
    }  # fmt: skip
    lengths = {
        int(k): {"episodes": int(e), "goal": float(g / e)}
        for k, (e, g) in enumerate(by_length.tolist())
        if e > 0
    }
    return {"paths": paths, "lengths": lengths}


def print_outcomes(table: dict[str, dict]) -> None:
    cols = (*KINDS, "path walked")
    print(f"{'path':<10}" + "".join(f"{c:>14}" for c in cols))
    for name, row in table["paths"].items():
        print(f"{name:<10}" + "".join(f"{row[c]:>14.3f}" for c in cols))
    print("goal reached by path length (tiles past the start tile):")
    print(
        "  "
        + "   ".join(f"{k}: {v['goal']:.2f} ({v['episodes']})" for k, v in table["lengths"].items())
    )


def plot_by_segments(history: list[dict], segments: dict[str, int], path: Path, title: str,
                     x: str = "frames_total") -> list[Path]:  # fmt: skip
    """Writes ``path`` (PNG) and its SVG: the evaluations' mean completion against env steps
    over every path and over the paths of each segment count (``segments``: path name ->
    sketch length), the final evaluation as stars, the curriculum's ℓ_max on the right axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [h for h in history if h.get("per_task")]
    if not rows:
        return []
    xs = [h.get(x, h["frames"]) for h in rows]
    periodic = [i for i, h in enumerate(rows) if "update" in h]  # the last row may be the final
    final = [i for i in range(len(rows)) if i not in periodic]
    groups = [("all paths", list(segments))] + [
        (f"{n}-segment paths", [t for t, k in segments.items() if k == n])
        for n in sorted(set(segments.values()))
    ]
    fig, ax = plt.subplots(figsize=(8, 4.6))
    colours = ["black", "tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
    for (label, names), colour in zip(groups, colours):
        ys = [sum(h["per_task"][t] for t in names) / len(names) for h in rows]
        wide = 2.2 if label == "all paths" else 1.2
        ax.plot([xs[i] for i in periodic], [ys[i] for i in periodic], "-", lw=wide, color=colour,
                label=f"{label} ({len(names)})")  # fmt: skip
        ax.plot([xs[i] for i in final], [ys[i] for i in final], "*", ms=12, color=colour)
    if final:
        ax.plot([], [], "k*", ms=10, ls="none", label="final evaluation")
    ax.set_xlabel("env steps (0.05 s each)")
    ax.set_ylabel("completion (fresh episodes, paper's start)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if any("l_max" in rows[i] for i in periodic):
        right = ax.twinx()
        right.step([xs[i] for i in periodic], [rows[i].get("l_max", 0) for i in periodic],
                   where="post", color="grey", ls=":", lw=1.2)  # fmt: skip
        right.set_ylabel("curriculum ℓ_max (segments)", color="grey")
        right.set_ylim(0, max(segments.values()) + 0.5)
        ax.plot([], [], color="grey", ls=":", label="curriculum ℓ_max (right)")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(f"{title}\n{max(xs):,} env steps, {rows[-1].get('episodes', 0):,} episodes",
                 fontsize=10)  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for out in (path.with_suffix(".png"), path.with_suffix(".svg")):
        fig.savefig(out, dpi=110, bbox_inches="tight")
        written.append(out)
    plt.close(fig)
    return written


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", default="all", help="all | single | comma-separated path names")
    p.add_argument("--recipe", default="cliff")
    p.add_argument(
        "--agent",
        default="modular",
        help="modular | independent | joint | option_critic (no q_automaton here)",
    )
    p.add_argument("--frames", type=int, default=None, help="env-step budget (none: no limit)")
    p.add_argument(
        "--minutes",
        type=float,
        default=10.0,
        help="training time budget (with checkpoint.resume=PATH, the checkpoint's minutes count: "
        "0 evaluates the checkpoint without training; a checkpoint.init run's do not)",
    )
    p.add_argument(
        "--target", type=float, default=None, help="stop once the periodic eval reaches it"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=100, help="final evaluation episodes per path"
    )
    p.add_argument(
        "--eval-envs", type=int, default=64, help="ants stepped together in the final evaluation"
    )
    p.add_argument("--out", default="outputs/bench_cliff_multitask")
    p.add_argument(
        "--figure",
        default=None,
        help="also write the completion-by-segments figure here (PNG and SVG), e.g. "
        "benchmarks/figures/cliff_all_paths.png",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    tune_malloc()
    target = [] if args.target is None else [f"eval.target_completion={args.target}"]
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[
                "env=cliff",
                f"recipe={args.recipe}",
                f"agent={args.agent}",
                f"seed={args.seed}",
                "logger=csv",
                f"collector.max_minutes={args.minutes}",
                "collector.max_episodes=null",
                f"collector.max_frames={'null' if args.frames is None else args.frames}",
                *target,
                *args.overrides,
            ],
        )
    cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg["env"]["tasks"] = select_tasks(args.tasks, cfg["env"].get("rules"))
    out = Path(args.out) / args.tasks.replace(",", "_").replace(" ", "")
    if args.agent != "modular":
        out = out.with_name(f"{out.name}_{args.agent}")
    trainer = Trainer(cfg, run_dir=out, progress=True)
    start = time.perf_counter()
    summary = trainer.train()
    call_minutes = (time.perf_counter() - start) / 60
    train_minutes = float(summary["minutes"])  # with checkpoint.resume: the resumed run's too
    # with checkpoint.init: the warm start's env steps and minutes count (reported apart too)
    warm = summary.get("warm_start") or {"frames": 0, "episodes": 0, "minutes": 0.0}
    frames = summary["frames"] + warm["frames"]
    total_minutes = train_minutes + warm["minutes"]
    for h in trainer.history:
        h["frames_total"] = h["frames"] + warm["frames"]
    final_env = make_sketch_env(cfg, args.eval_envs, args.seed + 12345, evaluation=True)
    per_task = evaluate(
        final_env, trainer.eval_actor, args.eval_episodes, mode=trainer.cfg.eval.mode
    ).tolist()
    names = list(trainer.env.task_names)
    mean = sum(per_task) / len(per_task)
    # the same policy under the other evaluation mode (sampled torques and STOPs, or their modes)
    other = "mean" if trainer.cfg.eval.mode == "sample" else "sample"
    other_per_task = evaluate(
        final_env, trainer.eval_actor, args.eval_episodes, mode=other
    ).tolist()
    other_mean = sum(other_per_task) / len(other_per_task)
    trainer.history.append({"frames": trainer.frames, "frames_total": frames,
                            "episodes": trainer.episodes, "completion": mean,
                            "per_task": dict(zip(names, per_task))})  # fmt: skip
    ends = outcomes(
        final_env,
        trainer.eval_actor,
        max(64, args.eval_episodes * len(names) // 2),
        trainer.cfg.eval.mode,
    )
    curve = out / "learning_curve_steps.png"
    plot_learning_curve(
        trainer.history, names, curve, f"{args.agent} agent, cliff world ({args.tasks} paths)",
        x="frames_total", xlabel="env steps (0.05 s each)", legend="upper left",
    )  # fmt: skip
    rules = load_cliff_rules(cfg["env"].get("rules"))
    segments = {t.name: len(t.sketch) for t in rules.tasks if t.name in names}
    title = f"{args.agent} agent, cliff world ({args.tasks} paths)"
    figures = plot_by_segments(trainer.history, segments, out / "completion_by_segments.png", title)
    if args.figure:
        figures += plot_by_segments(trainer.history, segments, Path(args.figure), title)
    print(format_table(names, per_task))
    print(
        f"evaluated with eval.mode={trainer.cfg.eval.mode}; with eval.mode={other}: mean completion "
        f"{other_mean:.3f} (" + ", ".join(f"{v:.2f}" for v in other_per_task) + ")"
    )
    print("how episodes end (fractions) and the share of the path walked:")
    print_outcomes(ends)
    print("learning curve (env steps: mean completion):")
    for h in trainer.history:
        print(f"  {h['frames_total']:>10,}: {h['completion']:.3f}")
    if summary.get("warm_start"):
        print(
            f"warm start (checkpoint.init) from {warm['path']}: {warm['frames']:,} env steps, "
            f"{warm['episodes']:,} episodes, {warm['minutes']:.1f} min (its paths: "
            f"{', '.join(warm['tasks'])}); counted in the totals below"
        )
    print(
        f"{summary['updates']} updates, {summary['episodes'] + warm['episodes']:,} episodes, "
        f"{frames:,} env steps in {total_minutes:.1f} min ({call_minutes:.1f} in this call; "
        f"{summary['fps']:,.0f} env steps/s end to end, "
        f"evaluations included); final evaluation: {args.eval_episodes} episodes per path; "
        f"curves: {', '.join(str(f) for f in [curve, *figures])}"
    )
    result = {"agent": args.agent, "tasks": names, "mean": mean, "per_task": dict(zip(names, per_task)),
              "episodes": summary["episodes"] + warm["episodes"], "frames": frames,
              "minutes": total_minutes, "fps": summary["fps"], "outcomes": ends,
              "warm_start": summary.get("warm_start"),
              "eval_mode": trainer.cfg.eval.mode,
              "other_mode": {"mode": other, "mean": other_mean,
                             "per_task": dict(zip(names, other_per_task))},
              "history": trainer.history}  # fmt: skip
    (out / "result.json").write_text(json.dumps(result, indent=1))
    print(
        f"cliff multitask [{args.agent}]: mean completion {mean:.2f} after {frames} env steps in "
        f"{total_minutes:.1f} min"
    )
    return result


if __name__ == "__main__":
    main()

"""Table 1 of the paper (arXiv 1611.01796, §4.5): multitask, zero-shot and adaptation on the
crafting world's held-out tasks.

For each agent and seed: train on the split's training tasks (``env.holdout``, the paper's
``make bed`` and ``make axe`` by default), or take a checkpoint; evaluate the training tasks
(multitask) and the held-out ones from their sketches (zero-shot, no parameter update); then
adapt to the held-out tasks without their sketches: the modular agent by a high-level policy
over its frozen subpolicies (``agent=adapt``), the option-critic by new option values over its
frozen options, the Independent baseline by learning them from scratch on the same budget. Cells an agent does not have are the paper's "—", with the reason.
Writes ``results/generalization/<agent>_seed<k>.json``, the adaptation curves as a PNG, and
prints the table with mean and spread over seeds. The full budget is 30M env steps of training and
10M of adaptation, or with ``--recipe faithful`` the authors' 3M training episodes and 500k of
adaptation (``EPISODE_BUDGETS``).

Usage:
    python benchmarks/generalization.py [--agents modular,joint,independent,option_critic] [--seeds 0,1,2]
        [--budget smoke|full] [--checkpoint PATH] [--population] [--table-only] [--readme]
        [overrides ...]

``--population`` trains each agent's seeds as one population (``recipe=faithful``: their worlds
stepped as one batch, 1.4-1.8x the episodes per CPU second of separate runs, 1.4x for the
option-critic's slices); each seed's evaluations and adaptation then run on their own.

The last line reads ``generalization: modular multitask <M> zero-shot <Z> adaptation <A>``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_sketch.perf import tune_malloc
from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import NoZeroShot, Trainer, evaluate, make_sketch_env, zero_shot
from torchrl_sketch.trainer.builders import split_tasks
from torchrl_sketch.trainer.logging import plot_learning_curve

ROOT = Path(__file__).resolve().parents[1]
# env steps for training and for adaptation, final evaluation episodes per task, evaluation
# period (updates) of the adaptation run
BUDGETS = {
    "full": {"train": 30_000_000, "adapt": 10_000_000, "episodes": 500, "every": 25},
    "smoke": {"train": 300_000, "adapt": 100_000, "episodes": 50, "every": 2},
}
# the full budget of a recipe that counts episodes, as the authors' code does
# (jacobandreas/psketch): their multitask runs train 3M episodes before the held-out tasks are
# evaluated; their adaptation runs went on until stopped (the modular one's log: 470k episodes,
# level from about 110k), so adaptation here gets 500k; evaluations every 500 updates
EPISODE_BUDGETS = {"faithful": {"train": 3_000_000, "adapt": 500_000, "every": 500}}


def phase_bounds(budget: str, recipe: str, phase: str) -> list[str]:
    """The stop overrides of one phase (``"train"`` or ``"adapt"``): env steps, or episodes
    where the recipe counts them (the full budget of ``EPISODE_BUDGETS``); with the
    periodic evaluation's period where the episode budget sets one."""
    if budget == "full" and recipe in EPISODE_BUDGETS:
        b = EPISODE_BUDGETS[recipe]
        return [f"collector.max_episodes={b[phase]}", "collector.max_frames=null",
                f"eval.every={b['every']}"]  # fmt: skip
    b = BUDGETS[budget]
    bounds = [f"collector.max_frames={b[phase]}", "collector.max_episodes=null"]
    return bounds + ([f"eval.every={b['every']}"] if phase == "adapt" else [])


# the agent that adapts: a high-level policy over the modular run's subpolicies; new option
# values over the option-critic run's frozen options; Independent learns from scratch
ADAPTS = {"modular": "adapt", "option_critic": "option_critic", "independent": "independent"}
AGENT_OVERRIDES = {"option_critic": ["curriculum=no_length"]}  # the paper's curriculum for it
# Table 1 of the paper: multitask, 0-shot, adaptation (None: the paper's "—")
PAPER = {
    "modular": (0.89, 0.77, 0.76),
    "joint": (0.49, 0.01, None),
    "independent": (0.44, None, 0.01),
    "option_critic": (0.47, None, 0.42),
}
MARKS = ("<!-- table1 -->", "<!-- /table1 -->")
NO_CELL = {
    "zero-shot": {
        "independent": "a policy per task: none for a task it never saw",
        "option_critic": "it never reads a sketch",
    },  # fmt: skip
    "adaptation": {"joint": "one policy over sketches: no options to choose among (the paper's —)"},
}


def _compose(overrides: list[str]) -> dict:
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    return OmegaConf.to_container(cfg, resolve=True)


def _common(agent: str, seed: int, args) -> list[str]:
    return [f"seed={seed}", "logger=csv", "collector.max_minutes=null",
            "eval.target_completion=null", *AGENT_OVERRIDES.get(agent, []), *args.overrides]  # fmt: skip


def train_config(agent: str, seed: int, args) -> dict:
    """The training phase's config: the split's training tasks, resumed from its last
    checkpoint (a rerun continues it), or ``--checkpoint`` evaluated as it is."""
    cfg = _compose([f"recipe={args.recipe}", f"agent={agent}", f"env.holdout={args.holdout}",
                    *phase_bounds(args.budget, args.recipe, "train"), "checkpoint.every=100",
                    *_common(agent, seed, args)])  # fmt: skip
    if args.checkpoint:
        cfg["checkpoint"]["resume"] = args.checkpoint
        cfg["collector"]["max_frames"] = 0  # evaluate the checkpoint as it is
        cfg["collector"]["max_episodes"] = None
    else:
        cfg["checkpoint"]["resume"] = "auto"
    return cfg


def run(agent: str, seed: int, budget: dict, args, out: Path) -> dict:
    """One agent and seed: the three cells, their env steps and minutes."""
    start = time.perf_counter()
    trainer = Trainer(train_config(agent, seed, args), run_dir=out / f"{agent}_seed{seed}" / "train",
                      progress=True)  # fmt: skip
    trainer.train()
    return after_training(agent, seed, trainer, (time.perf_counter() - start) / 60, budget, args,
                          out)  # fmt: skip


def run_population(agent: str, seeds: list[int], budget: dict, args, out: Path):
    """The training phases of ``seeds`` as one population (their worlds stepped as one batch,
    :func:`~torchrl_sketch.trainer.population.train_population`: whole episodes or slices),
    resumable from the runs' checkpoints and the population's state file beside them; then
    each seed's evaluations and adaptation on its own. Yields each seed's row as it is done."""
    from torchrl_sketch.trainer.population import train_population

    if args.checkpoint:
        raise SystemExit("--population trains its runs; --checkpoint evaluates one: not both")
    start = time.perf_counter()
    trainers = [Trainer(train_config(agent, s, args), run_dir=out / f"{agent}_seed{s}" / "train",
                        progress=i == 0) for i, s in enumerate(seeds)]  # fmt: skip
    state = out / f"{agent}_population_seeds{'-'.join(map(str, seeds))}.pt"
    # which population each run trained in (an interrupted evaluation's rerun has fewer seeds)
    members = [out / f"{agent}_seed{s}" / "train" / "population.json" for s in seeds]
    if all(t.budget_spent() for t in trainers):  # trained before the evaluations stopped
        for t in trainers:
            t.train()  # a call that ends at once, as a rerun of a single run does
    else:
        try:
            train_population(trainers, state, seed=104_729 + min(seeds))
        except ValueError as err:  # not a whole-episode recipe, or runs that cannot share
            raise SystemExit(f"--population, {agent}: {err}") from None
        for f in members:
            f.write_text(json.dumps({"seeds": list(seeds)}))
    minutes = (time.perf_counter() - start) / 60  # the population's, shared by its runs
    for s, trainer, f in zip(seeds, trainers, members):
        row = after_training(agent, s, trainer, minutes, budget, args, out)
        row["train"]["population"] = json.loads(f.read_text())["seeds"] if f.is_file() else None
        yield row


def fresh_evaluation(trainer: Trainer, seed: int, episodes: int):
    """``trainer``'s evaluation policy on 1,000 fresh worlds seeded with ``seed``, its actions
    drawn from a stream seeded alike (whatever ran before in the process): ``(env, per-task
    completion)``."""
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        env = make_sketch_env(trainer.cfg, 1000, seed, evaluation=True)
        return env, evaluate(env, trainer.eval_actor, episodes, mode=trainer.cfg.eval.mode)


def after_training(agent: str, seed: int, trainer: Trainer, minutes: float, budget: dict, args,
                   out: Path) -> dict:  # fmt: skip
    """The cells after a training phase: multitask (ours and the authors' way), zero-shot,
    and the adaptation run where the agent has one."""
    common = _common(agent, seed, args)
    run_dir = out / f"{agent}_seed{seed}"
    row: dict = {"agent": agent, "seed": seed, "holdout": None}
    # the run's training minutes over all its calls (a resumed run's included), and this call's
    row["train"] = {"frames": trainer.frames, "episodes": trainer.episodes,
                    "minutes": trainer.elapsed / 60, "calls": trainer.calls,
                    "call_minutes": minutes}  # fmt: skip
    row["holdout"] = list(trainer.holdout)
    # the authors' measure beside ours: the training episodes' success over the last window
    authors = trainer.training_success()
    row["multitask_authors"] = authors["train_completion"]
    row["multitask_authors_per_task"] = authors["train_per_task"]
    env, per_task = fresh_evaluation(trainer, seed + 12345, budget["episodes"])
    row["multitask"] = float(per_task.mean())
    row["multitask_per_task"] = dict(zip(env.task_names, per_task.tolist()))
    try:
        held = zero_shot(trainer, budget["episodes"])
        row["zero-shot"], row["zero-shot_per_task"] = sum(held.values()) / len(held), held
    except NoZeroShot:
        row["zero-shot"], row["zero-shot_why"] = None, NO_CELL["zero-shot"].get(agent, "")
    if agent not in ADAPTS:
        row["adaptation"], row["adaptation_why"] = None, NO_CELL["adaptation"].get(agent, "")
        return row
    ckpt = run_dir / "train" / "checkpoint.pt"
    if agent in ("modular", "option_critic"):
        trainer.save_checkpoint(ckpt)
        extra = [f"agent.source={args.checkpoint or ckpt}"]
    else:
        extra = []
    _, held_tables = split_tasks(trainer.cfg, trainer.env.world.rules.sketches)
    tasks = "[" + ",".join(f"'{t}'" for t in held_tables) + "]"
    adapt_cfg = _compose([f"recipe={args.recipe}", f"agent={ADAPTS[agent]}", f"env.tasks={tasks}",
                          *phase_bounds(args.budget, args.recipe, "adapt"),
                          "checkpoint.every=0", *extra, *common])  # fmt: skip
    start = time.perf_counter()
    adapter = Trainer(adapt_cfg, run_dir=run_dir / "adapt", progress=True)
    adapter.train()
    env, per_task = fresh_evaluation(adapter, seed + 54321, budget["episodes"])
    row["adaptation"] = float(per_task.mean())
    row["adaptation_per_task"] = dict(zip(env.task_names, per_task.tolist()))
    row["adapt"] = {"frames": adapter.frames, "episodes": adapter.episodes,
                    "minutes": (time.perf_counter() - start) / 60,
                    "curve": [(h["frames"], h["completion"]) for h in adapter.history]}  # fmt: skip
    plot_learning_curve(adapter.history, env.task_names, run_dir / "adaptation_curve.png",
                        f"{agent}: adaptation to {', '.join(env.task_names)}", x="frames",
                        xlabel="env steps")  # fmt: skip
    return row


def _cell(rows: list[dict], key: str) -> str:
    values = [r[key] for r in rows if r.get(key) is not None]
    if not values:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{statistics.mean(values):.2f} ± {statistics.stdev(values):.2f}"


def _paper(agent: str, i: int) -> str:
    value = PAPER.get(agent, (None, None, None))[i]
    return "—" if value is None else f"{value:.2f}"


def markdown_table(table: dict[str, list[dict]]) -> list[str]:
    """Table 1 as Markdown lines: mean ± sd over the seeds, the paper's value beside each
    cell, the env steps and minutes per seed, then why a cell is "—"."""
    lines = ["| agent | multitask | 0-shot | adaptation | seeds | env steps (train / adapt) | "
             "minutes per seed (train / adapt) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for agent, rows in table.items():
        steps = f"{rows[0]['train']['frames']:,} / " + (
            f"{rows[0]['adapt']['frames']:,}" if "adapt" in rows[0] else "—"
        )
        train_min = statistics.mean(r["train"]["minutes"] for r in rows)
        adapt_min = [r["adapt"]["minutes"] for r in rows if "adapt" in r]
        minutes = f"{train_min:.0f} / " + (
            f"{statistics.mean(adapt_min):.0f}" if adapt_min else "—"
        )
        cells = [f"{_cell(rows, k)} ({_paper(agent, i)})"
                 for i, k in enumerate(("multitask", "zero-shot", "adaptation"))]  # fmt: skip
        lines.append(f"| {agent} | {' | '.join(cells)} | {len(rows)} | {steps} | {minutes} |")
    notes = []
    for agent, rows in table.items():
        for key in ("zero-shot", "adaptation"):
            why = rows[0].get(f"{key}_why")
            if why:
                notes.append(f"{agent} {key}: — ({why})")
    return lines + ([""] + notes if notes else [])


def write_readme(lines: list[str], readme: Path) -> None:
    """Replaces the README's block between the ``MARKS`` with ``lines``."""
    from readme_results import replace_block

    body = "\n".join(lines) + "\n\nIn brackets: the paper's Table 1."
    readme.write_text(replace_block(readme.read_text(), body, readme, *MARKS))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--agents", default="modular,joint,independent,option_critic")
    p.add_argument("--seeds", default="0", help="comma-separated seeds, e.g. 0,1,2")
    p.add_argument("--budget", default="full", choices=sorted(BUDGETS))
    p.add_argument("--recipe", default="fast")
    p.add_argument("--holdout", default="paper")
    p.add_argument("--checkpoint", default=None, help="a trained run to evaluate and adapt")
    p.add_argument("--out", default="outputs/generalization")
    p.add_argument("--results", default=str(ROOT / "results" / "generalization"))
    p.add_argument(
        "--population",
        action="store_true",
        help="each agent's seeds (those without a result file) train as one "
        "population: their worlds stepped as one batch (whole episodes or slices)",
    )
    p.add_argument("--table-only", action="store_true", help="the table of the result files there")
    p.add_argument("--readme", action="store_true", help="also write the table into the README")
    p.add_argument("--readme-file", default=str(ROOT / "README.md"))
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    tune_malloc()
    budget = BUDGETS[args.budget]
    results, out = Path(args.results), Path(args.out)
    results.mkdir(parents=True, exist_ok=True)
    table: dict[str, list[dict]] = {}
    seeds = [int(x) for x in args.seeds.split(",") if x]
    for agent in [a for a in args.agents.split(",") if a]:
        if args.population and not args.table_only:
            todo = [s for s in seeds if not (results / f"{agent}_seed{s}.json").is_file()]
            rows = run_population(agent, todo, budget, args, out) if todo else []
            for row in rows:  # each written as soon as its seed's cells are done
                row["budget"] = args.budget
                (results / f"{agent}_seed{row['seed']}.json").write_text(json.dumps(row, indent=1))
            table[agent] = [json.loads((results / f"{agent}_seed{s}.json").read_text())
                            for s in seeds]  # fmt: skip
            continue
        for seed in seeds:
            f = results / f"{agent}_seed{seed}.json"
            if args.table_only:
                if f.is_file():
                    table.setdefault(agent, []).append(json.loads(f.read_text()))
                continue
            row = run(agent, seed, budget, args, out)
            row["budget"] = args.budget
            f.write_text(json.dumps(row, indent=1))
            table.setdefault(agent, []).append(row)
    lines = markdown_table(table)
    print("\n".join(lines))
    if args.readme:
        write_readme(lines, Path(args.readme_file))
        print(f"wrote Table 1 into {args.readme_file}")
    m = table.get("modular")
    if m:
        print(f"generalization: modular multitask {_cell(m, 'multitask')} zero-shot "
              f"{_cell(m, 'zero-shot')} adaptation {_cell(m, 'adaptation')}")  # fmt: skip
    return table


if __name__ == "__main__":
    main()

"""How much a population saves: the faithful recipe's runs one after another against the same
runs as one population (``experiments.py --population``: their worlds stepped as one batch,
their actors as one forward), the same updates each, one thread, in one process.

Usage:
    python benchmarks/population_speed.py [--runs 3] [--updates 40] [--rounds 2] [overrides ...]

Prints, per round (alone, then together, interleaved), each way's CPU seconds and the runs'
recorded episode steps per CPU second (env steps, for runs on slices: ``agent=option_critic
curriculum=no_length``), then the machine's fill bandwidth and matmul rate. The last line reads
``population_speed: <R> runs together <X>x the recorded episode steps per CPU second of the
same runs alone``.
"""

from __future__ import annotations

import argparse
import time

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_sketch.perf import machine_reference, reference_line, tune_malloc
from torchrl_sketch.train import CONF
from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.population import train_population


def trainers(runs: int, updates: int, overrides: list[str]) -> list[Trainer]:
    out = []
    for seed in range(runs):
        with initialize_config_dir(config_dir=CONF, version_base="1.3"):
            cfg = compose("config", overrides=[
                "recipe=faithful", "logger=none", "threads=1", f"seed={seed}", "eval.every=0",
                "checkpoint.every=0", "checkpoint.resume=null", "collector.max_episodes=null",
                "collector.max_minutes=null", f"collector.max_updates={updates}", *overrides])  # fmt: skip
        out.append(Trainer(OmegaConf.to_container(cfg, resolve=True), run_dir=None))
    return out


def steps(ts: list[Trainer]) -> int:
    """The recorded episodes' steps of the runs' updates (the curriculum's episode lengths);
    for runs on slices (the option-critic's faithful config), their env steps."""
    return sum(int(t.curriculum_steps if t.episodic else t.frames) for t in ts)


def timed(ts: list[Trainer], together: bool) -> tuple[float, int]:
    for t in ts:  # count the recorded episode steps each update trains on
        if not t.episodic:
            continue
        t.curriculum_steps = 0
        update = t.curriculum.update

        def counting(ends, t=t, update=update):
            t.curriculum_steps += int(ends["length"].sum())
            return update(ends)

        t.curriculum.update = counting
    start = time.process_time()
    if together:
        train_population(ts, seed=104_729)
    else:
        for t in ts:
            t.train()
    return time.process_time() - start, steps(ts)


def main(argv: list[str] | None = None) -> float:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--updates", type=int, default=40)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    tune_malloc()
    torch.set_num_threads(1)
    print(f"before: {reference_line(machine_reference())}")
    ratios, unit = [], "episode steps"
    for r in range(args.rounds):
        alone = timed(trainers(args.runs, args.updates, args.overrides), together=False)
        trainers_run = trainers(args.runs, args.updates, args.overrides)
        together = timed(trainers_run, together=True)
        unit = "episode steps" if trainers_run[0].episodic else "env steps"
        ratio = (together[1] / together[0]) / (alone[1] / alone[0])
        ratios.append(ratio)
        print(f"round {r + 1}: {args.runs} runs x {args.updates} updates alone {alone[0]:.1f} CPU s "
              f"({alone[1] / alone[0]:,.0f} {unit}/CPU s), together {together[0]:.1f} "
              f"CPU s ({together[1] / together[0]:,.0f}): {ratio:.2f}x")  # fmt: skip
    print(f"after:  {reference_line(machine_reference())}")
    best = max(ratios)
    print(f"population_speed: {args.runs} runs together {best:.2f}x the recorded {unit} "
          f"per CPU second of the same runs alone (best of {args.rounds} rounds, 1 thread)")  # fmt: skip
    return best


if __name__ == "__main__":
    main()

"""Where the learner's time goes: the improved recipe (``recipe=fast``) on the crafting world
for a fixed number of updates, each part timed per env step, with one and with two threads.

Parts (µs per env step): the world's own step (``advance``, ``observe``, resets), the sketch
layer around it, the rest of ``step_and_maybe_reset`` (TensorDict work), the policy's forward
during collection, the collector's own bookkeeping (the rest of collection), the curriculum,
value estimation, the loss's forward, its backward, the optimizer, the rest of the update
(minibatch selection, gradient clipping, statistics), logging; and one periodic evaluation,
amortised over ``eval.every`` updates. Each thread count runs in its own process.

Usage:
    python benchmarks/train_profile.py [--updates 30] [--threads 1,2] [--overlap]
        [--overlap-values] [--single-learner] [overrides ...]

With ``loss.critic_thread`` (on in the recipe for the actor-critic agents) the loss's forward
and backward run in two threads at once and are one part, "loss, actor ‖ critic threads";
``--single-learner`` also runs each thread count with ``loss.critic_thread=false`` (the whole
loss in one thread, its forward and backward timed apart) and prints the ratio.

``--overlap`` also runs the same updates with ``collector.overlap=true`` (collection in a second
thread beside the learner; its parts overlap, so only its end-to-end rate is printed, with the
seconds the learner waited for the collector and the collector's own seconds);
``--overlap-values`` the same with ``collector.overlap_values=true`` (the collecting thread
also estimates the values).

The machine's fill bandwidth and matmul rate, measured before and after the runs, are printed
beside the table (machines of one class differ, and a busy neighbour slows every part). The
last line reads ``train_profile: <N> env steps/s end to end with 1 thread, <M> with 2``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARTS = (
    "world", "sketch layer", "step_and_maybe_reset rest", "policy (collection)",
    "collector rest", "curriculum", "value estimation", "loss forward", "loss backward",
    "loss, actor ‖ critic threads", "optimizer", "update rest", "logging", "evaluation (amortised)",
)  # fmt: skip


class Timers:
    """Accumulated seconds per part; ``wrap`` times an instance's method in place."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.phase = "collect"

    def wrap(self, obj, name: str, part: str | dict[str, str]) -> None:
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            key = part if isinstance(part, str) else part[self.phase]
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.total[key] += time.perf_counter() - start

        setattr(obj, name, timed)


def profile(updates: int, threads: int, overrides: list[str], eval_every: int = 50) -> dict:
    """Runs the recipe for ``updates`` updates with ``threads`` threads; seconds per part."""
    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import torchrl_sketch.trainer.loop as loop
    from torchrl_sketch.perf import tune_malloc
    from torchrl_sketch.train import CONF
    from torchrl_sketch.trainer import Trainer

    tune_malloc()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=[
            "recipe=fast", "logger=csv", f"threads={threads}", "checkpoint.every=0",
            "eval.every=0", "collector.max_minutes=null", "collector.max_episodes=null",
            f"collector.max_updates={updates}", *overrides])  # fmt: skip
    cfg = OmegaConf.to_container(cfg, resolve=True)
    import tempfile

    run_dir = Path(tempfile.mkdtemp(prefix="train_profile_"))
    trainer = Trainer(cfg, run_dir=run_dir)
    t = Timers()
    env, world = trainer.env, trainer.env.world
    for name in ("advance", "observe", "observe_with_spares", "reset_rows", "start_episodes"):
        if hasattr(world, name):
            t.wrap(world, name, "world")
    t.wrap(env, "_step", "sketch+world")
    t.wrap(env, "_reset", "sketch+world")
    t.wrap(env, "step_and_maybe_reset", "env")
    t.wrap(trainer.actor, "forward", {"collect": "policy (collection)", "update": "loss actor",
                                      "eval": "evaluation policy"})  # fmt: skip
    t.wrap(trainer.curriculum, "update", "curriculum")
    estimator = trainer.loss.value_estimator  # where no shared values
    if hasattr(estimator, "forward"):  # TorchRL's estimators, called through forward
        t.wrap(estimator, "forward", "value estimation")
    else:  # a plain callable (the option-critic's returns): the loss's attribute itself
        t.wrap(trainer.loss, "value_estimator", "value estimation")
    t.wrap(trainer, "_estimate_with_shared_values", "value estimation")
    t.wrap(trainer.loss, "forward", "loss forward")
    t.wrap(trainer.optim, "step", "optimizer")
    update = trainer._update

    def timed_update(batch):
        t.phase = "update"
        start = time.perf_counter()
        try:
            return update(batch)
        finally:
            t.total["update"] += time.perf_counter() - start
            t.phase = "collect"

    trainer._update = timed_update
    backward, log_scalars = torch.autograd.backward, loop.log_scalars
    two = loop.backward_in_two_threads
    if trainer.helper is not None:  # loss.critic_thread: forward and backward in two threads
        t.wrap(loop, "backward_in_two_threads", "loss, actor ‖ critic threads")
    else:
        t.wrap(torch.autograd, "backward", "loss backward")  # Tensor.backward calls it
    t.wrap(loop, "log_scalars", "logging")
    try:
        start = time.perf_counter()
        trainer.train()
        wall = time.perf_counter() - start
    finally:
        torch.autograd.backward = backward
        loop.log_scalars = log_scalars
        loop.backward_in_two_threads = two
    t.phase = "eval"
    start = time.perf_counter()
    trainer.evaluate()
    evaluation = time.perf_counter() - start
    frames = trainer.frames
    s = dict(t.total)
    sketch = s.pop("sketch+world", 0.0)
    env_total = s.pop("env", 0.0)
    update_total = s.pop("update", 0.0)
    s.pop("loss actor", None)  # inside the loss's forward
    s.pop("evaluation policy", None)  # inside the evaluation
    parts = {
        "world": s.get("world", 0.0),
        "sketch layer": sketch - s.get("world", 0.0),
        "step_and_maybe_reset rest": env_total - sketch,
        "policy (collection)": s.get("policy (collection)", 0.0),
        "curriculum": s.get("curriculum", 0.0),
        "value estimation": s.get("value estimation", 0.0),
        "loss forward": s.get("loss forward", 0.0),
        "loss backward": s.get("loss backward", 0.0),
        "loss, actor ‖ critic threads": s.get("loss, actor ‖ critic threads", 0.0),
        "optimizer": s.get("optimizer", 0.0),
        "logging": s.get("logging", 0.0),
    }
    parts["update rest"] = update_total - sum(parts[k] for k in (
        "value estimation", "loss forward", "loss backward", "loss, actor ‖ critic threads",
        "optimizer"))  # fmt: skip
    collect = wall - update_total - parts["curriculum"] - parts["logging"]
    parts["collector rest"] = collect - env_total - parts["policy (collection)"]
    parts["evaluation (amortised)"] = evaluation / eval_every * updates  # one per eval_every
    every = eval_every
    return {"threads": threads, "frames": frames, "wall": wall, "evaluation": evaluation,
            "eval_every": every, "parts": parts,
            "torch_threads": torch.get_num_threads()}  # fmt: skip


def overlapped(updates: int, threads: int, overrides: list[str], values: bool = False) -> dict:
    """The same run with ``collector.overlap=true`` (and ``collector.overlap_values=true``
    with ``values``): end to end only."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchrl_sketch.perf import tune_malloc
    from torchrl_sketch.train import CONF
    from torchrl_sketch.trainer import Trainer

    tune_malloc()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=[
            "recipe=fast", "logger=csv", f"threads={threads}", "checkpoint.every=0",
            "eval.every=0", "collector.max_minutes=null", "collector.max_episodes=null",
            f"collector.max_updates={updates}", "collector.overlap=true",
            f"collector.overlap_values={str(values).lower()}", *overrides])  # fmt: skip
    import tempfile

    trainer = Trainer(OmegaConf.to_container(cfg, resolve=True),
                      run_dir=Path(tempfile.mkdtemp(prefix="train_profile_")))  # fmt: skip
    start = time.perf_counter()
    trainer.train()
    wall = time.perf_counter() - start
    col = trainer.collector
    return {"threads": threads, "frames": trainer.frames, "wall": wall, "waited": col.wait_s,
            "collecting": col.collect_s, "values": values}  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--updates", type=int, default=30)
    p.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    p.add_argument("--eval-every", type=int, default=50, help="the recipe's evaluation period")
    p.add_argument("--overlap", action="store_true", help="also time collector.overlap=true")
    p.add_argument(
        "--overlap-values",
        action="store_true",
        help="also time collector.overlap=true collector.overlap_values=true",
    )
    p.add_argument(
        "--single-learner",
        action="store_true",
        help="also time loss.critic_thread=false (the whole loss in one thread) for a ratio",
    )
    p.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--child-overlap", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--child-values", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    if args.child is not None:  # one thread count, in its own process
        if args.child_overlap:
            result = overlapped(args.updates, args.child, args.overrides, args.child_values)
        else:
            result = profile(args.updates, args.child, args.overrides, args.eval_every)
        print("RESULT " + json.dumps(result))
        return {}
    from torchrl_sketch.perf import machine_reference, reference_line

    before = machine_reference()
    results, overlaps = [], []

    def child(n: int, *extra: str) -> dict:
        cmd = [sys.executable, __file__, "--child", str(n), "--updates", str(args.updates),
               "--eval-every", str(args.eval_every), *extra, *args.overrides]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
        line = next(x for x in out.stdout.splitlines() if x.startswith("RESULT "))
        return json.loads(line[len("RESULT ") :])

    for n in [int(x) for x in args.threads.split(",")]:
        results.append(child(n))
        if args.single_learner:  # the baseline: the whole loss in one thread
            results.append({**child(n, "loss.critic_thread=false"), "label": ", one-thread loss"})
        if args.overlap:  # the same sitting, right after the synchronous run
            overlaps.append(child(n, "--child-overlap"))
        if args.overlap_values:
            overlaps.append(child(n, "--child-overlap", "--child-values"))
    head = "| part | " + " | ".join(
        f"{r['threads']} thread(s){r.get('label', '')}: µs/step (share)" for r in results
    )
    print(head + " |")
    print("|---|" + "---|" * len(results))
    for part in PARTS:
        cells = []
        for r in results:
            us = 1e6 * r["parts"][part] / r["frames"]
            total = sum(r["parts"].values())
            cells.append(f"{us:.2f} ({100 * r['parts'][part] / total:.0f}%)")
        print(f"| {part} | " + " | ".join(cells) + " |")
    totals = [f"{1e6 * sum(r['parts'].values()) / r['frames']:.2f}" for r in results]
    print("| total | " + " | ".join(totals) + " |")
    for r in results:
        print(f"{r['threads']} thread(s){r.get('label', '')}: {r['frames']:,} env steps in "
              f"{r['wall']:.1f} s, "
              f"{r['frames'] / r['wall']:,.0f} env steps/s end to end (evaluation: "
              f"{r['evaluation']:.1f} s each, every {r['eval_every']} updates)")  # fmt: skip
    for r in results:
        if r.get("label"):
            base = next(x for x in results if x["threads"] == r["threads"] and not x.get("label"))
            print(f"{r['threads']} thread(s): the critic's thread {base['frames'] / base['wall']:,.0f}"
                  f" | one-thread loss {r['frames'] / r['wall']:,.0f} env steps/s: "
                  f"{(base['frames'] / base['wall']) / (r['frames'] / r['wall']):.2f}x")  # fmt: skip
    for o in overlaps:
        r = next(x for x in results if x["threads"] == o["threads"] and not x.get("label"))
        rate, sync = o["frames"] / o["wall"], r["frames"] / r["wall"]
        mode = "collector.overlap=true" + (" overlap_values=true" if o["values"] else "")
        print(f"{o['threads']} thread(s), {mode}: {rate:,.0f} env steps/s end "
              f"to end ({rate / sync:.2f}x the synchronous run; the learner waited "
              f"{o['waited']:.1f} s of {o['wall']:.1f} s for the collector, which collected "
              f"for {o['collecting']:.1f} s)")  # fmt: skip
    after = machine_reference()
    print("before the runs, " + reference_line(before))
    print("after the runs,  " + reference_line(after))
    main_runs = [r for r in results if not r.get("label")]
    rates = [f"{r['frames'] / r['wall']:,.0f}" for r in main_runs]
    print("train_profile: " + ", ".join(f"{rate} env steps/s end to end with {r['threads']} "
                                        f"thread(s)" for rate, r in zip(rates, main_runs)))  # fmt: skip
    return {"results": results, "overlap": overlaps, "machine": [before, after]}


if __name__ == "__main__":
    main()

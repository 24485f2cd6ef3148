"""Environment throughput: batched worlds through the TorchRL API against scalar references.

Random actions, observations computed, auto-resets included. Two ways through the API:
``step_and_maybe_reset`` in a loop (what collectors do) and ``env.rollout`` (which keeps every
step, so it also pays for stacking the trajectory). The scalar reference is the plain-Python
one-env world of :mod:`torchrl_sketch.envs.reference`, run on one core.

Usage:
    python benchmarks/env_throughput.py [--env craft] [--batches 1 64 1024 4096 16384] [--seconds 2]

The last line reads ``craft: <N> steps/s at batch 4096 (float32, <threads>, median), <R>x the
scalar reference``: the best thread setting of the thread table (1 thread, 2 torch threads, or
the world's kernels on 2 threads while torch keeps 1).
``--env cliff`` compares the MuJoCo world with a single-threaded Python loop of ``mj_step``
over the same model and paths, and ends ``cliff: <N> env steps/s at batch <B>, <R>x the
single-threaded loop`` (``--rounds``: best of how many interleaved rounds).
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import time

os.environ.setdefault(
    "OMP_WAIT_POLICY", "PASSIVE"
)  # before torch loads (torchrl_sketch's __init__)

import torch  # noqa: E402
from torchrl_sketch.envs import CraftEnv  # noqa: E402

from torchrl_sketch import SketchEnv  # noqa: E402
from torchrl_sketch.perf import tune_malloc  # noqa: E402


def make_craft(
    batch: int,
    sketch: bool,
    obs_dtype=torch.float32,
    emit_index: bool = False,
    dense: bool = True,
    n_threads: int | None = None,
):
    world = CraftEnv(batch_size=[batch], seed=0, obs_dtype=obs_dtype, emit_index=emit_index,
                     dense=dense, n_threads=n_threads)  # fmt: skip
    return SketchEnv(world) if sketch else world


def loop_rate(env, seconds: float) -> float:
    """Steps per second of ``step_and_maybe_reset`` with uniformly random actions."""
    B, n = env.batch_size[0], env.action_spec.n
    g = torch.Generator().manual_seed(0)
    actions = torch.randint(0, n, (64, B), generator=g)
    td = env.reset()
    for i in range(3):  # warm-up
        td["action"] = actions[i]
        _, td = env.step_and_maybe_reset(td)
    steps, start = 0, time.perf_counter()
    while True:
        td["action"] = actions[steps % 64]
        _, td = env.step_and_maybe_reset(td)
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed > seconds and steps >= 5:
            return steps * B / elapsed


def rollout_rate(env, seconds: float, length: int = 20) -> float:
    """Steps per second of ``env.rollout(length)`` with a random policy."""
    B, n = env.batch_size[0], env.action_spec.n
    g = torch.Generator().manual_seed(0)

    def policy(td):
        return td.set("action", torch.randint(0, n, (B,), generator=g))

    env.rollout(2, policy, break_when_any_done=False)
    steps, start = 0, time.perf_counter()
    while True:
        env.rollout(length, policy, break_when_any_done=False)
        steps += length
        elapsed = time.perf_counter() - start
        if elapsed > seconds:
            return steps * B / elapsed


def scalar_rate(generate, seconds: float) -> float:
    """Steps per second of a scalar reference world with random actions; ``generate(rng)``
    draws a fresh episode (a random task, then its board)."""
    rng = random.Random(0)
    env = generate(rng)
    steps, start = 0, time.perf_counter()
    while True:
        for _ in range(200):
            _, _, terminated, truncated = env.step(rng.randrange(5))
            if terminated or truncated:
                env = generate(rng)
        steps += 200
        elapsed = time.perf_counter() - start
        if elapsed > seconds:
            return steps / elapsed


def scalar_craft_rate(seconds: float) -> float:
    from torchrl_sketch.envs.reference import ScalarCraft

    goals = [t.goal for t in CraftEnv(batch_size=[1]).rules.tasks]
    return scalar_rate(lambda rng: ScalarCraft.generate(rng.choice(goals), rng), seconds)


def batch_table(make, ref: float, args) -> float | None:
    """Prints world loop / sketch loop / sketch rollout rates per batch; returns batch 4096's."""
    print(
        f"{'batch':>7} {'world loop':>14} {'sketch loop':>14} {'sketch rollout':>15} {'x scalar':>9}"
    )
    headline = None
    for b in args.batches:
        world = loop_rate(make(b, False), args.seconds)
        sketch = loop_rate(make(b, True), args.seconds)
        roll = rollout_rate(make(b, True), args.seconds) if b <= 4096 else float("nan")
        print(
            f"{b:>7} {world:>14,.0f} {sketch:>14,.0f} {roll:>15,.0f} {world / ref:>8.1f}x",
            flush=True,
        )
        if b == 4096:
            headline = world
    return headline


def grid_world_table(args, name: str, make, scalar_rate_fn) -> tuple[float, float | None]:
    """The scalar reference's rate and the batch table of a grid world; returns the reference
    rate and batch 4096's world-loop rate."""
    if args.batches is None:
        args.batches = [1, 64, 1024, 4096, 16384]
    ref = scalar_rate_fn(args.seconds)
    print(f"scalar reference (envs/reference/{name}.py, 1 env, 1 core): {ref:,.0f} steps/s")
    return ref, batch_table(make, ref, args)


def headline_line(name: str, headline: float, ref: float, how: str | None = None) -> str:
    at = "at batch 4096" if how is None else f"at batch 4096 ({how})"
    return f"{name}: {headline:,.0f} steps/s {at}, {headline / ref:.0f}x the scalar reference"


THREAD_SETTINGS = {  # name: (torch intra-op threads, the world's kernel threads)
    "1 thread": (1, None),
    "2 torch threads": (2, None),  # the kernels follow torch's count
    "1 torch + 2 kernel threads": (1, 2),  # CraftEnv(n_threads=2)
}


def thread_table(seconds: float = 0.25, rounds: int = 12) -> dict[str, dict[str, float]]:
    """Batch 4096 through ``step_and_maybe_reset`` on 1 and on 2 threads: float32 and uint8
    observations, uint8 with the emitted non-zeros, and the non-zeros alone (``dense=False``:
    what the trainer's sparse agents get). Two threads two ways: torch's intra-op threads
    (the kernels follow them), and the world's kernels on two while torch keeps one
    (``CraftEnv(n_threads=2)``: the step's small tensor ops then wake no second thread).

    This class of machine drifts by a third within seconds, so each form runs ``rounds``
    rounds of ``seconds`` per setting, the settings interleaved within a round; the table
    shows each setting's median rate and the median of its per-round ratio to one thread.
    Returns form -> setting -> median rate."""
    forms = {"float32": {"obs_dtype": torch.float32}, "uint8": {"obs_dtype": torch.uint8},
             "uint8 + emit_index": {"obs_dtype": torch.uint8, "emit_index": True},
             "emit_index, dense=False": {"emit_index": True, "dense": False}}  # fmt: skip
    names = list(THREAD_SETTINGS)
    old = torch.get_num_threads()
    print(
        f"batch 4096, steps/s, median of {rounds} interleaved rounds of {seconds:g} s "
        "(ratio: median of the rounds' ratios to 1 thread)"
    )
    print("| form | 1 thread | 2 torch threads | ratio | 1 torch + 2 kernel threads | ratio |")
    print("|---|---|---|---|---|---|")
    table: dict[str, dict[str, float]] = {}
    try:
        for form, kwargs in forms.items():
            envs = {n: make_craft(4096, False, **kwargs, n_threads=THREAD_SETTINGS[n][1])
                    for n in names}  # fmt: skip
            rates: dict[str, list[float]] = {n: [] for n in names}
            for _ in range(max(1, rounds)):
                for n in names:
                    torch.set_num_threads(THREAD_SETTINGS[n][0])
                    rates[n].append(loop_rate(envs[n], seconds))
            med = {n: statistics.median(r) for n, r in rates.items()}
            ratio = {n: statistics.median(b / a for a, b in zip(rates[names[0]], rates[n]))
                     for n in names[1:]}  # fmt: skip
            table[form] = med
            one, both, kern = (med[n] for n in names)
            print(f"| {form} | {one:,.0f} | {both:,.0f} | {ratio[names[1]]:.2f}x | {kern:,.0f} | "
                  f"{ratio[names[2]]:.2f}x |", flush=True)  # fmt: skip
    finally:
        torch.set_num_threads(old)
    return table


def craft_main(args) -> None:
    from torchrl_sketch.perf import machine_reference, reference_line

    print(reference_line(machine_reference()))
    ref, _ = grid_world_table(args, "craft", make_craft, scalar_craft_rate)
    if 4096 in args.batches:
        table = thread_table(args.thread_seconds, args.thread_rounds)
        print(reference_line(machine_reference()))
        f32 = table["float32"]
        best = max(f32, key=f32.get)
        print(headline_line("craft", f32[best], ref, f"float32, {best}, median"))


def make_maze(batch: int, sketch: bool):
    from torchrl_sketch.envs import MazeEnv

    world = MazeEnv(batch_size=[batch], seed=0)
    return SketchEnv(world) if sketch else world


def scalar_maze_rate(seconds: float) -> float:
    from torchrl_sketch.envs import load_maze_rules
    from torchrl_sketch.envs.reference import ScalarMaze

    routes = [t.route for t in load_maze_rules().tasks]
    return scalar_rate(lambda rng: ScalarMaze.generate(rng.choice(routes), rng), seconds)


def maze_main(args) -> None:
    ref, headline = grid_world_table(args, "maze", make_maze, scalar_maze_rate)
    if headline is not None:
        print(headline_line("maze", headline, ref))


CLIFF_WARMUP = 20  # env steps (1 s) before timing: the ants have dropped onto their tiles
CLIFF_MIN_STEPS = 10  # timed env steps at least, however large the batch


def time_after_warmup(env_step, seconds: float, warmup: int) -> tuple[int, float, float]:
    """Runs ``env_step(k)`` for ``k = 0, 1, ...``: ``warmup`` untimed steps, then timed ones for
    ``seconds`` and at least :data:`CLIFF_MIN_STEPS`. Returns the timed steps, the wall time
    and the process CPU time they took."""
    for k in range(warmup):
        env_step(k)
    steps, start, cpu = 0, time.perf_counter(), time.process_time()
    while True:
        env_step(warmup + steps)
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed > seconds and steps >= CLIFF_MIN_STEPS:
            return steps, elapsed, time.process_time() - cpu


def cliff_loop_rate(
    env, seconds: float, stop_prob: float = 0.0, warmup: int = CLIFF_WARMUP
) -> tuple[float, float]:
    """Env steps per second of ``step_and_maybe_reset`` with uniformly random torques, and the
    cores it kept busy (process CPU time over wall time).

    Timing starts after ``warmup`` untimed env steps from a reset: fresh ants start 0.75 m up
    and fall freely for the first few steps, without contacts (cheap physics), so a short
    measurement from a reset would be mostly that.
    """
    B = env.batch_size[0]
    g = torch.Generator().manual_seed(0)
    torques = torch.rand(64, B, 8, generator=g) * 2 - 1
    stops = (torch.rand(64, B, generator=g) < stop_prob).long()
    td = env.reset()

    def env_step(k: int) -> None:
        nonlocal td
        td["action"] = torques[k % 64]
        if stop_prob:
            td["stop"] = stops[k % 64]
        _, td = env.step_and_maybe_reset(td)

    steps, elapsed, cpu = time_after_warmup(env_step, seconds, warmup)
    return steps * B / elapsed, cpu / elapsed


def mj_step_loop_rate(world, seconds: float, warmup: int = CLIFF_WARMUP) -> float:
    """The single-threaded reference: a Python loop of ``mj_step`` per env per physics step.

    Same model, paths (each env's ``MjData`` holds its tiles' mocap positions), frame skip
    and random torques as ``world``; fallen ants are put back where they started (no
    observations are computed, which favours the reference). Timed after the same ``warmup``
    env steps as :func:`cliff_loop_rate`.
    """
    import mujoco

    B, fs, m = world.num_envs, world.frame_skip, world.model
    datas = [mujoco.MjData(m) for _ in range(B)]
    start = world.physics_state()
    q0, v0 = start["qpos"].numpy(), start["qvel"].numpy()
    for d, tiles, q, v in zip(datas, world.tile_positions(), q0, v0):
        d.mocap_pos[:] = tiles
        d.qpos[:], d.qvel[:] = q, v
    rng = torch.Generator().manual_seed(0)
    torques = (torch.rand(64, B, 8, generator=rng) * 2 - 1).double().numpy()

    def env_step(k: int) -> None:
        ctrl = torques[k % 64]
        for i in range(B):
            d = datas[i]
            d.ctrl[:] = ctrl[i]
            for _ in range(fs):
                mujoco.mj_step(m, d)
            if d.qpos[2] < world.fall_height:
                d.qpos[:], d.qvel[:] = q0[i], v0[i]

    steps, elapsed, _ = time_after_warmup(env_step, seconds, warmup)
    return steps * B / elapsed


def cliff_main(args) -> None:
    from torchrl_sketch.envs import CliffEnv

    from torchrl_sketch.sketch import ContinuousSketchEnv

    if args.batches is None:
        args.batches = [1, 64, 1024, 4096]  # the headline: the largest
    threads = CliffEnv(batch_size=[1]).n_threads
    print(f"cliff world: Ant-v5 physics (RK4, 5 x 0.01 s per env step), {threads} physics threads")
    print(
        f"best of {args.rounds} interleaved rounds (the machine may be shared), each timed after "
        f"{CLIFF_WARMUP} untimed env steps"
    )
    print(
        f"{'batch':>7} {'world loop':>12} {'sketch loop':>12} {'1-thread world':>15} "
        f"{'mj_step loop':>13} {'x loop':>7} {'cores used':>9}"
    )
    headline = None
    for b in args.batches:
        envs = {
            "world": CliffEnv(batch_size=[b], seed=0),
            "sketch": ContinuousSketchEnv(CliffEnv(batch_size=[b], seed=0)),
            "one": CliffEnv(batch_size=[b], seed=0, n_threads=1),
        }
        envs["one"].reset()
        best = dict.fromkeys(["world", "sketch", "one", "loop"], 0.0)
        busy = 0.0
        for _ in range(args.rounds):
            for name, env in envs.items():
                rate, used = cliff_loop_rate(env, args.seconds, 0.01 if name == "sketch" else 0)
                if name == "world" and rate > best[name]:
                    busy = used
                best[name] = max(best[name], rate)
            best["loop"] = max(best["loop"], mj_step_loop_rate(envs["one"], args.seconds))
        world, loop = best["world"], best["loop"]
        print(
            f"{b:>7} {world:>12,.0f} {best['sketch']:>12,.0f} {best['one']:>15,.0f} "
            f"{loop:>13,.0f} {world / loop:>6.2f}x {busy:>9.2f}",
            flush=True,
        )
        headline = (b, world, loop)
    b, world, loop = headline
    print(
        f"cliff: {world:,.0f} env steps/s at batch {b}, {world / loop:.2f}x the single-threaded loop"
    )


WORLDS = ("craft", "maze", "cliff")  # each has a ``<world>_main(args)`` in this file


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="craft", choices=WORLDS)
    p.add_argument("--batches", type=int, nargs="+", default=None,
                   help="batch sizes (default per world; craft/maze: 1 64 1024 4096 16384, cliff: 1 64 1024 4096)")  # fmt: skip
    p.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    p.add_argument("--rounds", type=int, default=2,
                   help="cliff: interleaved rounds, best of which is shown")  # fmt: skip
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.add_argument("--thread-rounds", type=int, default=12,
                   help="craft's thread table: interleaved rounds, the median shown")  # fmt: skip
    p.add_argument("--thread-seconds", type=float, default=0.25,
                   help="craft's thread table: time per setting and round")  # fmt: skip
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    tuned = tune_malloc()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, malloc tuned: {tuned}, "
        f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}"
    )
    runner = globals().get(f"{args.env}_main")
    if runner is None:
        raise SystemExit(f"--env {args.env!r}: this world's benchmark is not written yet")
    runner(args)


if __name__ == "__main__":
    main()

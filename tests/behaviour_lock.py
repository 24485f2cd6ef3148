"""Fixed-seed fingerprints of every world and of a short training run (the behaviour lock).

Each *case* runs a fixed-seed workload through the public API and returns a SHA-256 over
every tensor it produced (keys sorted, dtype, shape and bytes). ``tests/data/behaviour_lock.json``
holds the digests recorded before a refactor; :mod:`test_behaviour_lock` compares against them,
so a change of layout that changes a single bit of any rollout or of the trained weights fails.

Float results differ across CPUs and library builds, so the file holds one record per machine
(:func:`fingerprint`) and a machine is compared against its own. Record this machine (a new
one, or after a behaviour change that is intended: say so in the commit, and name the changed
cases, whose digests are then dropped from the other machines' records):

    python tests/behaviour_lock.py --write [--changed train_faithful,...]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase

LOCK_FILE = Path(__file__).resolve().parent / "data" / "behaviour_lock.json"
REPO = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------- the public API
# The only place that names import paths and constructor arguments: a refactor that moves
# them edits this block, never the workloads or the digests.
def _api():
    from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv

    from torchrl_sketch import SketchEnv
    from torchrl_sketch.sketch import ContinuousSketchEnv

    return SketchEnv, ContinuousSketchEnv, CraftEnv, MazeEnv, CliffEnv


def _cliff(batch: int, seed: int, shaped: bool):
    """The cliff world with default rewards, or with every reward term switched on."""
    from torchrl_sketch.envs import CliffReward

    _, _, _, _, CliffEnv = _api()
    if not shaped:
        return CliffEnv(batch_size=[batch], seed=seed, n_threads=1)
    reward = CliffReward(
        progress=60.0, alive=1.0, ctrl=0.5, goal=100.0, fall=3.0, center=5.0,
        fall_forfeits_progress=True,
    )  # fmt: skip
    return CliffEnv(batch_size=[batch], seed=seed, n_threads=1, reward=reward, upright_min=0.0)


def _train(overrides: list[str]) -> dict:
    """Composes the CLI's config with ``overrides``, trains, returns the trainer's tensors."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchrl_sketch.trainer import Trainer  # registers the config schemas

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    trainer = Trainer(OmegaConf.to_container(cfg, resolve=True), run_dir=None)
    summary = trainer.train()
    return {
        "policy": trainer.policy.state_dict(),
        "critic": trainer.critic.state_dict(),
        "optim": trainer.optim.state_dict()["state"],
        "curriculum": trainer.curriculum.state_dict(),
        "env": trainer.env.runtime_state(),
        "counters": torch.tensor([summary["updates"], summary["frames"], summary["episodes"]]),
    }


# ---------------------------------------------------------------------------- hashing
def _feed(h, key: str, value) -> None:
    if isinstance(value, TensorDictBase):
        value = value.to_dict()
    if isinstance(value, dict):
        for k in sorted(value, key=str):
            _feed(h, f"{key}/{k}", value[k])
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _feed(h, f"{key}/{i}", v)
        return
    if isinstance(value, torch.Tensor):
        t = value.detach().cpu().contiguous().reshape(-1)
        h.update(f"{key}:{t.dtype}:{tuple(value.shape)}:".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        return
    h.update(f"{key}={value!r};".encode())


def digest(value) -> str:
    h = hashlib.sha256()
    _feed(h, "", value)
    return h.hexdigest()


# ---------------------------------------------------------------------------- workloads
def _discrete_rollout(env, steps: int, seed: int, layout: TensorDict | None = None) -> list:
    """Random actions (a fixed generator) through ``step_and_maybe_reset`` (partial resets),
    every step's full output kept; optionally an explicit-layout reset first."""
    g = torch.Generator().manual_seed(seed)
    B = env.batch_size[0]
    td = env.reset() if layout is None else env.reset(layout)
    out = [td.clone()]
    n = env.action_spec.n
    for _ in range(steps):
        td["action"] = torch.randint(0, n, (B,), generator=g)
        data, td = env.step_and_maybe_reset(td)
        out.append(data.clone())
    return out


def _continuous_rollout(env, steps: int, seed: int, sketch: bool) -> list:
    g = torch.Generator().manual_seed(seed)
    B = env.batch_size[0]
    td = env.reset()
    out = [td.clone()]
    for _ in range(steps):
        td["action"] = torch.rand(B, 8, generator=g) * 2.4 - 1.2  # some torques past the bounds
        if sketch:
            td["stop"] = (torch.rand(B, generator=g) < 0.05).long()
        data, td = env.step_and_maybe_reset(td)
        out.append(data.clone())
    return out


def case_craft_world(backend: str) -> list:
    _, _, CraftEnv, _, _ = _api()
    return _discrete_rollout(CraftEnv(batch_size=[64], seed=3, backend=backend), 120, 0)


def case_craft_sketch(backend: str) -> list:
    SketchEnv, _, CraftEnv, _, _ = _api()
    env = SketchEnv(CraftEnv(batch_size=[64], seed=5, backend=backend), max_subtask_steps=6)
    out = _discrete_rollout(env, 150, 1)
    env.task_probs = [0.0] * 9 + [1.0]  # a new distribution between batches
    return out + _discrete_rollout(env, 60, 2)


def case_craft_layout() -> list:
    SketchEnv, _, CraftEnv, _, _ = _api()
    env = SketchEnv(CraftEnv(batch_size=[4], seed=0))
    text = "\n".join(
        ["##########", "#v..w...T#", "#..i...W.#", "#.g......#", "#....F...#"]
        + ["#........#"] * 4
        + ["##########"]
    )
    world = env.world
    layout = TensorDict({"layout": world.layouts_from_maps(text)}, batch_size=[4])
    return _discrete_rollout(env, 40, 3, layout) + [world.layout()]


def case_maze_world() -> list:
    _, _, _, MazeEnv, _ = _api()
    return _discrete_rollout(MazeEnv(batch_size=[64], seed=4), 150, 4)


def case_maze_sketch() -> list:
    SketchEnv, _, _, MazeEnv, _ = _api()
    env = SketchEnv(MazeEnv(batch_size=[64], seed=6), max_subtask_steps=5, reward_on="sketch_end")
    return _discrete_rollout(env, 200, 5) + [env.world.layout()]


def case_cliff_world() -> list:
    world = _cliff(6, 7, shaped=True)
    return _continuous_rollout(world, 40, 6, sketch=False) + [world.physics_state()]


def case_cliff_sketch() -> list:
    _, ContinuousSketchEnv, _, _, _ = _api()
    out = []
    for shaped in (False, True):
        env = ContinuousSketchEnv(
            _cliff(6, 8, shaped), max_subtask_steps=8, quit_penalty=2.5 if shaped else 0.0,
            quit_is_failure=shaped,
        )  # fmt: skip
        out += _continuous_rollout(env, 45, 7, sketch=True) + [env.world.physics_state()]
    return out


def case_train_default() -> dict:
    """20 updates of the default recipe (``make train``'s config), one thread."""
    return _train(["collector.max_updates=20", "logger=none", "checkpoint.every=0", "threads=1"])


def case_train_slices_maze() -> dict:
    """The paper's hyperparameters on bootstrapped slices (``recipe=slices``, once named
    ``faithful``) on the maze with the curriculum: the linear critic, RMSProp."""
    return _train(
        ["recipe=slices", "env=maze", "collector.max_updates=15", "logger=none",
         "checkpoint.every=0", "threads=1", "eval.every=0"]
    )  # fmt: skip


def case_train_faithful() -> dict:
    """The authors' estimator (``recipe=faithful``): whole episodes, Monte Carlo returns, TF1's
    RMSProp and initialisation, the squared-norm scaling, the curriculum's period."""
    return _train(
        ["recipe=faithful", "collector.max_updates=6", "logger=none", "checkpoint.every=0",
         "threads=1", "eval.every=0", "env.n_envs=20", "collector.frames_per_batch=300",
         "curriculum.period=2"]
    )  # fmt: skip


def _train_option_critic(recipe: str, updates: int, n_envs: int, frames: int) -> dict:
    """The option-critic baseline, every task active (its curriculum), a few updates."""
    return _train(
        [f"recipe={recipe}", "agent=option_critic", "curriculum=no_length",
         f"collector.max_updates={updates}", "logger=none", "checkpoint.every=0", "threads=1",
         "eval.every=0", f"env.n_envs={n_envs}", f"collector.frames_per_batch={frames}"]
    )  # fmt: skip


def case_train_option_critic_faithful() -> dict:
    """Under the faithful recipe (its slices, RMSProp): the options' collection step and loss."""
    return _train_option_critic("faithful", 6, 20, 300)


def case_train_option_critic_fast() -> dict:
    """Under the improved recipe (PPO, Adam), small."""
    return _train_option_critic("fast", 4, 32, 512)


def case_train_cliff() -> dict:
    """The cliff recipe, a few updates (continuous subpolicies, MLP critic, PPO)."""
    return _train(
        ["recipe=cliff", "collector.max_updates=3", "logger=none", "checkpoint.every=0",
         "threads=1", "env.n_threads=1", "env.n_envs=8", "collector.frames_per_batch=256",
         "eval.every=0", "loss.epochs=2", "loss.minibatches=2"]
    )  # fmt: skip


CASES: dict[str, Callable[[], object]] = {
    "craft_world_numba": lambda: case_craft_world("numba"),
    "craft_world_torch": lambda: case_craft_world("torch"),
    "craft_sketch_numba": lambda: case_craft_sketch("numba"),
    "craft_sketch_torch": lambda: case_craft_sketch("torch"),
    "craft_layout": case_craft_layout,
    "maze_world": case_maze_world,
    "maze_sketch": case_maze_sketch,
    "cliff_world": case_cliff_world,
    "cliff_sketch": case_cliff_sketch,
    "train_default": case_train_default,
    "train_slices_maze": case_train_slices_maze,
    "train_faithful": case_train_faithful,
    "train_option_critic_faithful": case_train_option_critic_faithful,
    "train_option_critic_fast": case_train_option_critic_fast,
    "train_cliff": case_train_cliff,
}


def fingerprint() -> dict[str, str]:
    """What the digests depend on besides the code: float results can differ across CPUs and
    library builds, so a lock recorded elsewhere is not compared."""
    import mujoco
    import numba

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "machine": platform.machine(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "numba": numba.__version__,
    }


def run_case(name: str) -> str:
    torch.manual_seed(0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return digest(CASES[name]())
    finally:
        torch.set_num_threads(threads)


def load() -> list[dict]:
    """The recorded machines: ``[{"fingerprint": ..., "digests": {case: sha256}}, ...]``."""
    if not LOCK_FILE.is_file():
        return []
    data = json.loads(LOCK_FILE.read_text())
    return data.get("records", [data])  # an older file: one machine


def record_for(records: list[dict], here: dict[str, str]) -> dict | None:
    """The record made on a machine like this one (same CPU and library builds), if any."""
    return next((r for r in records if r["fingerprint"] == here), None)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="record this machine's digests")
    parser.add_argument(
        "--changed", default="",
        help="with --write: comma-separated cases whose behaviour was changed on purpose; their "
        "digests are dropped from the other machines' records (those cases then skip there "
        "until rerecorded). A case that differs from this machine's own record counts too.",
    )  # fmt: skip
    parser.add_argument("cases", nargs="*", default=list(CASES))
    args = parser.parse_args(argv)
    unknown = [c for c in args.cases + [c for c in args.changed.split(",") if c] if c not in CASES]
    if unknown:
        parser.error(f"unknown cases {unknown}; the cases: {', '.join(CASES)}")
    records, here = load(), fingerprint()
    mine = record_for(records, here)
    if mine is None:
        print(f"no record for this machine ({here}); the recorded machines: "
              f"{[r['fingerprint']['cpu'] for r in records]}")  # fmt: skip
        mine = {"fingerprint": here, "digests": {}}
        records.append(mine)
    changed = {c for c in args.changed.split(",") if c}
    for name in args.cases:
        got = run_case(name)
        want = mine["digests"].get(name)
        state = "new" if want is None else "same" if got == want else "DIFFERENT"
        print(f"{name:24s} {got[:16]}  {state}")
        if want is not None and got != want:
            changed.add(name)
        mine["digests"][name] = got
    if not args.write:
        return 1 if changed or len(mine["digests"]) < len(args.cases) else 0
    for other in records:
        if other is not mine:
            for name in changed:
                other["digests"].pop(name, None)
    LOCK_FILE.parent.mkdir(parents=True, exist_ok=True)
    LOCK_FILE.write_text(json.dumps({"records": records}, indent=1, sort_keys=True) + "\n")
    print(f"wrote {LOCK_FILE} ({len(records)} machine(s); dropped elsewhere: {sorted(changed)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

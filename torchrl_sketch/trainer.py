"""Training loop of the modular agent (Andreas, Klein & Levine 2017, Algorithms 1-2).

Reads top to bottom: build the world and the sketch layer, the subpolicies, the task critics,
the loss, the curriculum and the collector; then repeat: collect ``frames_per_batch``
transitions, feed the episodes to the curriculum (which sets the task distribution of the next
batch), take the gradient steps, evaluate, log and checkpoint.

Checkpoints hold everything needed to resume exactly (parameters, optimizer, curriculum, RNG
states, the running worlds, counters) and are written atomically.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_sketch.config import cfg_get as _get
from torchrl_sketch.continuous import (
    ContinuousSketchLoss,
    RunningNorm,
    make_continuous_agent,
    make_mlp_critic,
)
from torchrl_sketch.critic import critic_steps, make_critic, value_group
from torchrl_sketch.curriculum import CurriculumSampler
from torchrl_sketch.envs import CliffEnv, CliffReward, CraftEnv, MazeEnv
from torchrl_sketch.loss import SketchActorCriticLoss
from torchrl_sketch.policy import SketchPolicy, make_actor
from torchrl_sketch.sketch import SketchEnv
from torchrl_sketch.sketch_continuous import ContinuousSketchEnv
from torchrl_sketch.sparse import nonzero_features, remember, select_rows

__all__ = [
    "Trainer",
    "TrainingDiverged",
    "CheckpointError",
    "ENVS",
    "AGENTS",
    "FORMAT_VERSION",
    "evaluate",
]

FORMAT_VERSION = 1
ENVS: dict[str, Callable[..., Any]] = {"craft": CraftEnv, "maze": MazeEnv, "cliff": CliffEnv}
# world options read from the env config when set (the other worlds take none of them)
WORLD_OPTIONS: dict[str, tuple[str, ...]] = {
    "cliff": ("n_threads", "frame_skip", "fall_height", "upright_min"),
    "craft": ("backend",),
}  # fmt: skip
# the cliff's reward config keys -> the fields of CliffReward (until a typed env.reward group)
CLIFF_REWARD_KEYS = {
    "progress_reward": "progress", "goal_bonus": "goal", "fall_penalty": "fall",
    "ctrl_cost": "ctrl", "alive_bonus": "alive", "center_cost": "center",
    "fall_forfeits_progress": "fall_forfeits_progress",
}  # fmt: skip
AGENTS = ("modular",)
OPTIMIZERS = ("rmsprop", "adam")


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the last good checkpoint is left in place."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded into this run (and why)."""


def make_world(cfg: Mapping, batch: int, seed: int) -> CraftEnv | MazeEnv | CliffEnv:
    name = _get(cfg, "env.name", "craft")
    if name not in ENVS:
        raise ValueError(f"unknown env {name!r}; valid envs: {sorted(ENVS)}")
    dtype = getattr(torch, _get(cfg, "env.obs_dtype", "float32"))
    options = {k: _get(cfg, f"env.{k}") for k in WORLD_OPTIONS.get(name, ())}
    options = {k: v for k, v in options.items() if v is not None}
    if name == "cliff":
        reward = {new: _get(cfg, f"env.{old}") for old, new in CLIFF_REWARD_KEYS.items()}
        options["reward"] = CliffReward(**{k: v for k, v in reward.items() if v is not None})
    return ENVS[name](
        batch_size=[batch], rules=_get(cfg, "env.rules"), seed=seed, obs_dtype=dtype, **options
    )


def make_sketch_env(cfg: Mapping, batch: int, seed: int) -> SketchEnv:
    world = make_world(cfg, batch, seed)
    tasks = _get(cfg, "env.tasks")
    sketches = world.rules.sketches
    if tasks is not None:
        if isinstance(tasks, str):  # env.tasks=get_wood: one task, not its letters
            tasks = [tasks]
        unknown = [t for t in tasks if t not in sketches]
        if unknown:
            raise ValueError(f"unknown task(s) {unknown}; this world's tasks: {list(sketches)}")
        sketches = {t: sketches[t] for t in tasks}
    # a continuous world gets the sketch layer with a separate "stop" entry
    continuous = world.action_spec.dtype.is_floating_point
    extra = (
        {
            "quit_is_failure": bool(_get(cfg, "env.quit_is_failure", False)),
            "quit_penalty": float(_get(cfg, "env.quit_penalty", 0.0)),
        }
        if continuous
        else {}
    )
    layer = ContinuousSketchEnv if continuous else SketchEnv
    return layer(
        world,
        sketches,
        max_steps=_get(cfg, "env.max_steps", 100),
        max_subtask_steps=_get(cfg, "env.max_subtask_steps", 15),
        reward_on=_get(cfg, "env.reward_on", "goal"),
        **extra,
    )


def _first_layer(choice: str, obs_dim: int) -> str:
    """``auto``: the sparse first layer on wide (mostly-zero) features, dense on narrow ones."""
    if choice == "auto":
        return "sparse" if obs_dim > 64 else "dense"
    return choice


def _sparse_critic(choice: Any, policy: SketchPolicy) -> bool:
    """``auto``: the sparse critic exactly when the subpolicies read sparse features."""
    if choice == "auto":
        return policy.stack.first_layer == "sparse"
    if not isinstance(choice, bool):
        raise ValueError(f"agent.sparse_critic={choice!r}: expected true, false or auto")
    return choice


EVAL_MODES = {"sample": ExplorationType.RANDOM, "mean": ExplorationType.DETERMINISTIC}


def exploration_for(mode: str) -> ExplorationType:
    """The exploration type of an evaluation ``mode``: ``"sample"`` draws the actions (the
    paper's evaluation), ``"mean"`` takes each distribution's mode (for a continuous policy
    the clipped mean torques and the likelier STOP flag, as continuous-control papers report)."""
    if mode not in EVAL_MODES:
        raise ValueError(f"eval.mode={mode!r}: expected one of {list(EVAL_MODES)}")
    return EVAL_MODES[mode]


@torch.no_grad()
def evaluate(
    env: SketchEnv,
    actor: nn.Module,
    episodes_per_task: int,
    max_steps: int = 100_000,
    mode: str = "sample",
) -> torch.Tensor:
    """Task completion of ``actor``: mean final 0/1 success per task.

    ``mode="sample"`` (default) samples the actions, ``"mean"`` takes their mode (see
    :func:`exploration_for`).

    The success is ``("next", "success")`` where the env writes it (worlds with a shaped
    reward), else the final reward.

    Runs in rounds: every row starts one episode (tasks drawn uniformly among the tasks still
    short of ``episodes_per_task``) and the round ends when every row has finished it. Only
    that first episode of each row counts, so quick episodes (often the successes) are not
    over-represented, as they would be if episodes were counted as they finish.
    """
    n_tasks = len(env.task_names)
    wins = torch.zeros(n_tasks)
    count = torch.zeros(n_tasks)
    short = torch.ones(n_tasks)
    steps = 0
    with set_exploration_type(exploration_for(mode)):
        while short.sum() > 0 and steps < max_steps:
            env.task_probs = short
            td = env.reset()
            pending = torch.ones(env.batch_size[0], dtype=torch.bool, device=env.device)
            while pending.any() and steps < max_steps:
                td = actor(td)
                data, td = env.step_and_maybe_reset(td)
                steps += 1
                done = data["next", "done"].reshape(-1) & pending
                if done.any():
                    task = data["task"][done].cpu()
                    count.index_add_(0, task, torch.ones(task.numel()))
                    won = data.get(("next", "success"), None)
                    won = data["next", "reward"] if won is None else won
                    wins.index_add_(0, task, won.reshape(-1)[done].float().cpu())
                    pending &= ~done
            short = (count < episodes_per_task).float()
    return wins / count.clamp_min(1)


class Trainer:
    """The modular agent's trainer; ``cfg`` is the Hydra config (or an equivalent mapping).

    Examples:
        >>> trainer = Trainer({"env": {"n_envs": 8}, "collector": {"frames_per_batch": 80, "max_updates": 2},
        ...                    "eval": {"every": 0}, "logger": {"backend": "none"}}, run_dir=None)
        >>> summary = trainer.train()
        >>> summary["updates"]
        2
    """

    def __init__(
        self, cfg: Mapping, run_dir: str | Path | None = None, progress: bool = False
    ) -> None:
        self.cfg = cfg
        agent = _get(cfg, "agent.name", "modular")
        if agent not in AGENTS:
            raise ValueError(f"unknown agent {agent!r}; valid agents: {list(AGENTS)}")
        self.seed = int(_get(cfg, "seed", 0))
        torch.manual_seed(self.seed)
        threads = _get(cfg, "threads")
        if threads is not None:  # 1 is the robust choice on a machine shared with other jobs
            if int(threads) < 1:
                raise ValueError(f"threads={threads}: expected a positive number of torch threads")
            torch.set_num_threads(int(threads))
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.progress = progress
        n_envs = int(_get(cfg, "env.n_envs", 100))
        self.frames_per_batch = int(_get(cfg, "collector.frames_per_batch", 2000))
        if self.frames_per_batch % n_envs:
            raise ValueError(
                f"collector.frames_per_batch={self.frames_per_batch} must be a multiple of env.n_envs={n_envs}"
            )
        # world, sketch layer, agent pieces
        self.env = make_sketch_env(cfg, n_envs, self.seed)
        env = self.env
        obs_dim = env.observation_spec["observation"].shape[-1]
        continuous = isinstance(env, ContinuousSketchEnv)
        if continuous:  # clipped-Normal torques and a STOP head per symbol (continuous.py)
            self.policy, self.actor, self.critic = make_continuous_agent(cfg, env)
        else:
            self.policy = SketchPolicy(
                env.symbols,
                obs_dim,
                env.n_actions,
                hidden=int(_get(cfg, "agent.hidden", 128)),
                stop_bias=float(_get(cfg, "agent.stop_bias", -3.0)),
                first_layer=_first_layer(_get(cfg, "agent.first_layer", "auto"), obs_dim),
            )
            self.actor = make_actor(self.policy)
            variant, n_steps = _get(cfg, "agent.critic", "task+state"), critic_steps(cfg, env)
            critic_hidden = _get(cfg, "agent.critic_hidden")
            if critic_hidden:  # beyond the paper: an MLP critic (as the cliff world's)
                self.critic = make_mlp_critic(
                    obs_dim, len(env.task_names), critic_hidden, variant,
                    RunningNorm(obs_dim, enabled=False), n_steps,
                    sparse=self.policy.stack.first_layer == "sparse",
                )  # fmt: skip
            else:  # the paper's linear critic
                self.critic = make_critic(
                    variant,
                    obs_dim,
                    len(env.task_names),
                    sparse=_sparse_critic(_get(cfg, "agent.sparse_critic", "auto"), self.policy),
                    n_steps=n_steps,
                )
        self.loss = (ContinuousSketchLoss if continuous else SketchActorCriticLoss)(
            self.actor,
            self.critic,
            entropy_coef=float(_get(cfg, "loss.entropy_coef", 0.001)),
            critic_coef=float(_get(cfg, "loss.critic_coef", 1.0)),
            clip_epsilon=_get(cfg, "loss.clip_epsilon"),
            gamma=float(_get(cfg, "loss.gamma", 0.9)),
            lmbda=float(_get(cfg, "loss.lmbda", 1.0)),
            normalize_advantage=bool(_get(cfg, "loss.normalize_advantage", False)),
        )
        self.loss.make_value_estimator()
        self.epochs = int(_get(cfg, "loss.epochs", 1))
        self.minibatches = int(_get(cfg, "loss.minibatches", 1))
        params = list(self.policy.parameters()) + list(self.critic.parameters())
        opt, lr = _get(cfg, "optim.name", "rmsprop"), float(_get(cfg, "optim.lr", 1e-3))
        if opt == "rmsprop":
            self.optim = torch.optim.RMSprop(
                params, lr=lr, alpha=float(_get(cfg, "optim.alpha", 0.99))
            )
        elif opt == "adam":
            self.optim = torch.optim.Adam(params, lr=lr, fused=True)
        else:
            raise ValueError(f"unknown optimizer {opt!r}; valid: {list(OPTIMIZERS)}")
        self.lr = lr
        self.lr_final = _get(cfg, "optim.lr_final")  # linear decay to it over anneal_frames
        self.anneal_frames = _get(cfg, "optim.anneal_frames")
        if (self.lr_final is None) != (self.anneal_frames is None) or (
            self.anneal_frames is not None and int(self.anneal_frames) < 1
        ):
            raise ValueError(
                f"optim.lr_final={self.lr_final!r} and optim.anneal_frames={self.anneal_frames!r}: "
                "give both (a linear decay over a positive number of env steps) or neither"
            )
        self.max_grad_norm = float(_get(cfg, "optim.max_grad_norm", 1.0))
        self.params = params
        cur = _get(cfg, "curriculum", {}) or {}
        self.curriculum = CurriculumSampler(
            env.sketch_len.tolist(),
            r_good=float(cur.get("r_good", 0.8)),
            window=int(cur.get("window", 200)),
            min_episodes=int(cur.get("min_episodes", 50)),
            length_bound=bool(cur.get("length_bound", True)),
            weighting=bool(cur.get("weighting", True)),
            task_names=env.task_names,
        )
        env.task_probs = self.curriculum.probs()
        self.eval_every = int(_get(cfg, "eval.every", 50))
        self.eval_episodes = int(_get(cfg, "eval.episodes_per_task", 100))
        self.eval_envs = int(_get(cfg, "eval.n_envs", 500))
        self.eval_mode = str(_get(cfg, "eval.mode", "sample"))
        exploration_for(self.eval_mode)  # a bad mode fails here, not at the first evaluation
        self.ckpt_every = int(_get(cfg, "checkpoint.every", 0))
        self.max_updates = _get(cfg, "collector.max_updates")
        self.max_frames = _get(cfg, "collector.max_frames")
        self.max_episodes = _get(cfg, "collector.max_episodes")
        self.max_minutes = _get(cfg, "collector.max_minutes")
        self.target = _get(cfg, "eval.target_completion")
        self.updates = self.frames = self.episodes = 0
        self.elapsed = 0.0
        self.history: list[dict[str, Any]] = []
        self.last_good: Path | None = None
        self.logger = self._make_logger()
        self.collector = Collector(
            self.env,
            self.actor,
            frames_per_batch=self.frames_per_batch,
            total_frames=-1,
            auto_register_policy_transforms=False,
        )
        self.warm_start_info: dict[str, Any] | None = None
        resume, init = _get(cfg, "checkpoint.resume"), _get(cfg, "checkpoint.init")
        if resume and init:
            raise ValueError(
                f"checkpoint.resume={resume!r} and checkpoint.init={init!r}: give one (resume "
                "continues a run exactly, init starts a new one from another run's weights)"
            )
        fresh_stop = _get(cfg, "checkpoint.init_fresh_stop", False)
        if fresh_stop not in (True, False) or (fresh_stop and not init):
            raise ValueError(
                f"checkpoint.init_fresh_stop={fresh_stop!r}: expected true or false, and true "
                "only with checkpoint.init (it chooses the warm start's STOP heads)"
            )
        if resume:
            self.load_checkpoint(resume)
        if init:
            self.warm_start(init, fresh_stop=fresh_stop)

    # ------------------------------------------------------------------ logging
    def _make_logger(self):
        backend = _get(self.cfg, "logger.backend", "none")
        if backend == "none" or self.run_dir is None:
            if backend not in ("none", "csv", "wandb"):
                raise ValueError(f"unknown logger {backend!r}; valid: ['wandb', 'csv', 'none']")
            return None
        from torchrl.record.loggers import CSVLogger, WandbLogger

        name = _get(self.cfg, "logger.exp_name", "sketch")
        if backend == "csv":
            return CSVLogger(exp_name=name, log_dir=str(self.run_dir / "logs"))
        if backend == "wandb":
            os.environ.setdefault("WANDB_SILENT", "true")
            return WandbLogger(
                exp_name=name,
                offline=_get(self.cfg, "logger.mode", "offline") == "offline",
                save_dir=str(self.run_dir),
                project=_get(self.cfg, "logger.project", "torchrl-sketch"),
            )
        raise ValueError(f"unknown logger {backend!r}; valid: ['wandb', 'csv', 'none']")

    def _log(self, values: Mapping[str, float]) -> None:
        if self.logger is not None:
            for k, v in values.items():
                self.logger.log_scalar(k, float(v), step=self.frames)

    # ------------------------------------------------------------------ one update
    def lr_now(self) -> float:
        """The learning rate at ``self.frames`` env steps: ``optim.lr``, decayed linearly to
        ``optim.lr_final`` over ``optim.anneal_frames`` when those are set."""
        if self.anneal_frames is None:
            return self.lr
        done = min(self.frames / float(self.anneal_frames), 1.0)
        return self.lr + (float(self.lr_final) - self.lr) * done

    def _set_lr(self) -> None:
        lr = self.lr_now()  # from the config, also after a resume (the checkpoint's is old)
        for group in self.optim.param_groups:
            group["lr"] = lr

    def _update(self, batch: TensorDictBase) -> dict[str, float]:
        self._set_lr()
        with torch.no_grad():
            self.loss.value_estimator(batch)  # advantages over (envs, time), once per batch
        keys = self.loss.tensor_keys
        needed = [*self.actor.in_keys, *self.critic.in_keys, keys.action, keys.force_stop,
                  keys.advantage, keys.value_target, keys.sample_log_prob]  # fmt: skip
        needed += [keys.stop] if hasattr(keys, "stop") else []  # the continuous STOP flag
        flat = batch.select(*dict.fromkeys(needed), strict=False).reshape(
            -1
        )  # no "next": smaller minibatches
        n = flat.numel()
        stats: dict[str, float] = {}
        # the sparse first layer and critic read the non-zero features: find them once for the
        # whole batch and hand each minibatch its rows (instead of a nonzero() per minibatch)
        sparse = self._reads_sparse() and self.epochs * self.minibatches > 1
        feats = nonzero_features(flat.get("observation")) if sparse else None
        for _ in range(self.epochs):
            order = torch.randperm(n) if self.minibatches > 1 else torch.arange(n)
            for chunk in order.chunk(self.minibatches):
                # index_select copies whole rows (``flat[chunk]`` gathers element by element,
                # ~15x slower on the observation)
                mb = flat.apply(lambda v, c=chunk: v.index_select(0, c), batch_size=[chunk.numel()])
                if feats is not None:
                    remember(mb.get("observation"), select_rows(feats, chunk))
                out = self.loss(mb)
                total = out["loss_actor"] + out["loss_critic"] + out["loss_entropy"]
                if not torch.isfinite(total):
                    bad = {k: float(v.detach()) for k, v in out.items()}
                    raise TrainingDiverged(
                        f"non-finite loss at update {self.updates + 1} ({bad}); the last good "
                        f"checkpoint is {self.last_good or 'none (no checkpoint written yet)'}"
                    )
                self.optim.zero_grad(set_to_none=True)
                total.backward()
                grad_norm = nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
                self.optim.step()
        norm = getattr(self.policy, "norm", None)  # running observation statistics, if any:
        if norm is not None:  # updated after the epochs, so each batch trains under its own
            norm.update(batch["observation"])
        stats = {k: float(v.detach()) for k, v in out.items()}
        stats["grad_norm"] = float(grad_norm)
        stats["lr"] = self.optim.param_groups[0]["lr"]
        return stats

    def _reads_sparse(self) -> bool:
        stack = getattr(self.policy, "stack", None)
        critic = getattr(self.critic, "module", None)
        return getattr(stack, "first_layer", None) == "sparse" or bool(
            getattr(critic, "sparse", False)
        )

    # ------------------------------------------------------------------ main loop
    def _done(self) -> bool:
        return (
            (self.max_updates is not None and self.updates >= self.max_updates)
            or (self.max_frames is not None and self.frames >= self.max_frames)
            or (self.max_episodes is not None and self.episodes >= self.max_episodes)
            or (self.max_minutes is not None and self.elapsed >= 60 * self.max_minutes)
        )

    def evaluate(self) -> torch.Tensor:
        """Per-task completion now, on fresh worlds, without touching the training RNG streams."""
        with torch.random.fork_rng():
            torch.manual_seed(self.seed + 1_000_003 * (self.updates + 1))
            env = make_sketch_env(self.cfg, self.eval_envs, self.seed + 7919 * (self.updates + 1))
            return evaluate(env, self.actor, self.eval_episodes, mode=self.eval_mode)

    def train(self) -> dict[str, Any]:
        """Trains until a stop criterion (updates, frames, episodes, minutes, target) holds."""
        from tqdm.auto import tqdm

        total = self.max_updates if self.max_updates is not None else None
        bar = tqdm(
            total=total,
            initial=self.updates,
            disable=not self.progress,
            unit="upd",
            dynamic_ncols=True,
        )
        completion = float("nan")
        start = time.perf_counter() - self.elapsed
        iterator = iter(self.collector)
        while not self._done():
            batch = next(iterator)
            self.frames += batch.numel()
            self.episodes += self.curriculum.update(batch)
            self.env.task_probs = self.curriculum.probs()  # the next batch's task distribution
            stats = self._update(batch)
            self.updates += 1
            self.elapsed = time.perf_counter() - start
            row = {"update": self.updates, "frames": self.frames, "episodes": self.episodes,
                   "minutes": self.elapsed / 60, "l_max": self.curriculum.l_max}  # fmt: skip
            if self.eval_every and self.updates % self.eval_every == 0:
                per_task = self.evaluate()
                completion = float(per_task.mean())
                row["completion"] = completion
                row["per_task"] = dict(zip(self.env.task_names, per_task.tolist()))
                self._log(
                    {
                        "eval/completion": completion,
                        **{f"eval/{k}": v for k, v in row["per_task"].items()},
                    }
                )
                self.history.append(row)
                self.plot()
            self._log({**{f"train/{k}": v for k, v in stats.items()}, **self.curriculum.log_dict(),
                       "train/episodes": self.episodes, "train/fps": self.frames / max(self.elapsed, 1e-9)})  # fmt: skip
            bar.update(1)
            bar.set_postfix(eps=self.episodes, l_max=self.curriculum.l_max, completion=f"{completion:.2f}",
                            fps=f"{self.frames / max(self.elapsed, 1e-9):,.0f}")  # fmt: skip
            if self.ckpt_every and self.run_dir is not None and self.updates % self.ckpt_every == 0:
                self.save_checkpoint(self.run_dir / "checkpoint.pt")
            if self.target is not None and completion >= float(self.target):
                break
        bar.close()
        if self.run_dir is not None and self.ckpt_every:
            self.save_checkpoint(self.run_dir / "checkpoint.pt")
        return {
            "updates": self.updates,
            "frames": self.frames,
            "episodes": self.episodes,
            "minutes": self.elapsed / 60,
            "completion": completion,
            "fps": self.frames / max(self.elapsed, 1e-9),
            "history": self.history,
            "warm_start": self.warm_start_info,
        }

    # ------------------------------------------------------------------ plots
    def plot(self) -> Path | None:
        """Writes ``learning_curve.png`` (completion per task and mean against episodes)."""
        if self.run_dir is None or not self.history:
            return None
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        x = [h["episodes"] for h in self.history]
        for name in self.env.task_names:
            ax.plot(x, [h["per_task"][name] for h in self.history], lw=1, alpha=0.6, label=name)
        ax.plot(x, [h["completion"] for h in self.history], "k-", lw=2.5, label="mean")
        ax.set_xlabel("training episodes")
        ax.set_ylabel("task completion")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2, loc="lower right")
        ax.set_title(f"modular agent, {_get(self.cfg, 'env.name', 'craft')} world")
        fig.tight_layout()
        path = self.run_dir / "learning_curve.png"
        self.run_dir.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    # ------------------------------------------------------------------ checkpoints
    def _identity(self) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION,
            "world": _get(self.cfg, "env.name", "craft"),
            "symbols": list(self.env.symbols),
            "task_names": list(self.env.task_names),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **self._identity(),
            "policy": self.policy.state_dict(),
            "critic": self.critic.state_dict(),
            "optim": self.optim.state_dict(),
            "curriculum": self.curriculum.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "env": self.env.runtime_state(),
            "counters": {
                "updates": self.updates,
                "frames": self.frames,
                "episodes": self.episodes,
                "elapsed": self.elapsed,
            },  # fmt: skip
            "history": self.history,
            "warm_start": self.warm_start_info,
        }

    def save_checkpoint(self, path: str | Path) -> Path:
        """Writes a checkpoint atomically (a temporary file, then a rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        torch.save(self.state_dict(), tmp)
        os.replace(tmp, path)
        self.last_good = path
        return path

    def _read_checkpoint(self, path: Path, keys: tuple[str, ...]) -> dict[str, Any]:
        """The checkpoint at ``path``, checked to agree with this run on ``keys``."""
        if not path.is_file():
            raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
        try:
            state = torch.load(path, weights_only=True)
        except Exception as err:  # truncated or not a checkpoint at all
            raise CheckpointError(
                f"checkpoint {str(path)!r} cannot be read ({type(err).__name__}: {err})"
            ) from err
        if not isinstance(state, dict) or "format_version" not in state:
            raise CheckpointError(f"{str(path)!r} is not a torchrl-sketch checkpoint")
        mine = self._identity()
        for key in keys:
            if state.get(key) != mine[key]:
                raise CheckpointError(
                    f"checkpoint {str(path)!r} has {key}={state.get(key)!r}, this run has {mine[key]!r}"
                )
        return state

    def warm_start(self, path: str | Path, fresh_stop: bool = False) -> dict[str, Any]:
        """Starts this run from another run's weights (``checkpoint.init``): the policy (every
        subpolicy and the observation statistics) and, for each task both runs have (by name),
        its critic's value functions; the other tasks' value functions, the optimizer, the
        curriculum and the counters start fresh. The checkpoint must be of the same world, with
        the same symbols and agent architecture; its tasks may differ (a curriculum stage on
        some of the paths, then all of them). With ``fresh_stop`` (``checkpoint.init_fresh_stop``)
        every subpolicy keeps this run's initial STOP head (``agent.stop_bias``) instead: a stage
        whose tasks all end at their goal never rewards a STOP, and its policies learn to all
        but never take one; the next stage's multi-segment paths need STOPs at the corners,
        and a fresh head explores them again. Returns what was taken (also kept in the summary
        and in this run's checkpoints): the source's env steps, episodes and minutes."""
        path = Path(path)
        state = self._read_checkpoint(path, ("format_version", "world", "symbols"))
        head = self.policy.stack.stop_head() if fresh_stop else []
        initial = [p.detach()[..., cols].clone() for p, cols in head]
        try:
            self.policy.load_state_dict(state["policy"])
        except RuntimeError as err:
            raise CheckpointError(
                f"checkpoint {str(path)!r}: its policy does not fit this run's agent "
                f"(agent.hidden, agent.activation, ... must be the same): {err}"
            ) from err
        with torch.no_grad():
            for (p, cols), value in zip(head, initial):
                p[..., cols] = value
        shared = transfer_critic(
            self.critic.module,
            state["critic"],
            list(state["task_names"]),
            list(self.env.task_names),
        )
        c = state["counters"]
        before = state.get("warm_start") or {"frames": 0, "episodes": 0, "minutes": 0.0}
        self.warm_start_info = {
            "path": str(path),
            "tasks": shared,
            "frames": int(c["frames"]) + int(before["frames"]),
            "episodes": int(c["episodes"]) + int(before["episodes"]),
            "minutes": c["elapsed"] / 60 + float(before["minutes"]),
            "fresh_stop": bool(fresh_stop),
        }
        return self.warm_start_info

    def load_checkpoint(self, path: str | Path) -> None:
        """Resumes from ``path`` (``weights_only``); raises :class:`CheckpointError` if it does not fit."""
        path = Path(path)
        state = self._read_checkpoint(path, ("format_version", "world", "symbols", "task_names"))
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.optim.load_state_dict(state["optim"])
        self.curriculum.load_state_dict(state["curriculum"])
        torch.set_rng_state(state["torch_rng"])
        self.collector.reset(restore=state["env"])
        c = state["counters"]
        self.updates, self.frames, self.episodes, self.elapsed = (
            c["updates"],
            c["frames"],
            c["episodes"],
            c["elapsed"],
        )
        self.history = list(state.get("history", []))
        self.warm_start_info = state.get("warm_start")
        self.last_good = path


def transfer_critic(
    critic: nn.Module, state: Mapping[str, torch.Tensor], src_tasks: list[str], dst_tasks: list[str]
) -> list[str]:
    """Loads a critic's ``state`` (a ``TensorDictModule``'s, keys ``module.*``, trained on
    ``src_tasks``) into ``critic`` (a :class:`TaskCritic` or :class:`TaskMLPCritic` for
    ``dst_tasks``): the shared parameters as they are, and the value functions (the rows of its
    :meth:`value_rows` parameters) of each task both lists name. Sketch positions the source
    had no copy for take its last one (the copy those positions used there). Returns the tasks
    taken; raises :class:`CheckpointError` on a mismatch of the shared parts."""
    src = {k.removeprefix("module."): v for k, v in state.items()}
    mine = critic.state_dict()
    rows = set(critic.value_rows())
    if set(src) != set(mine):
        raise CheckpointError(
            f"critic parameters {sorted(src)} do not match this run's {sorted(mine)} "
            "(agent.critic, agent.critic_hidden must be the same)"
        )
    for k, v in mine.items():
        if k not in rows and src[k].shape != v.shape:
            raise CheckpointError(
                f"critic parameter {k} has shape {tuple(src[k].shape)}, this run's "
                f"{tuple(v.shape)} (agent.critic_hidden must be the same)"
            )
    per_task = critic.per_task
    groups_src = len(src_tasks) if per_task else 1
    n_dst = critic.n_steps
    row_key = critic.value_rows()[-1]
    if src[row_key].shape[0] % groups_src:
        raise CheckpointError(
            f"critic {row_key} has {src[row_key].shape[0]} rows: not a multiple of the "
            f"checkpoint's {groups_src} task value functions"
        )
    n_src = src[row_key].shape[0] // groups_src
    if per_task:
        pairs = [(src_tasks.index(t), j) for j, t in enumerate(dst_tasks) if t in src_tasks]
    else:
        pairs = [(0, 0)]
    # each shared task's value functions, one per sketch position of this run, indexed as the
    # critics index them (value_group: positions past a critic's copies use its last one)
    i, j = torch.tensor(pairs, dtype=torch.long).reshape(-1, 2).repeat_interleave(n_dst, 0).T
    step = torch.arange(n_dst).repeat(len(pairs))
    src_rows = value_group(i, step, per_task, n_src)
    dst_rows = value_group(j, step, per_task, n_dst)
    with torch.no_grad():
        for k, v in mine.items():
            if k in rows:
                v[dst_rows] = src[k][src_rows]
            else:
                v.copy_(src[k])
    return [dst_tasks[j] for _, j in pairs] if per_task else list(dst_tasks)


def finite(x: float) -> bool:
    return not (math.isnan(x) or math.isinf(x))

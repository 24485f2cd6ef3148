"""The configuration, from one source: typed dataclasses registered in Hydra's ``ConfigStore``.

Every option and its default lives here, once. The YAML files under ``conf/`` only select a
schema (``defaults: [schema, _self_]``) and override what differs from it (a recipe, the PPO
loss); a typo'd key or a value of the wrong type fails at start-up, naming the key. Modules and
worlds take plain arguments; only the builders (:mod:`torchrl_sketch.trainer.builders`) read
a config.

From Python, :func:`make_config` turns a plain mapping (any subset of the keys) into the same
typed config::

    cfg = make_config({"env": {"name": "maze", "n_envs": 8}, "loss": {"gamma": 0.95}})
    cfg.env.max_subtask_steps  # 15
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any, get_type_hints

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from torchrl_sketch.envs import CliffReward

__all__ = [
    "Config",
    "EnvConfig",
    "CraftEnvConfig",
    "MazeEnvConfig",
    "CliffEnvConfig",
    "ModularAgentConfig",
    "IndependentAgentConfig",
    "LossConfig",
    "OptimConfig",
    "CurriculumConfig",
    "CollectorConfig",
    "EvalConfig",
    "LoggerConfig",
    "CheckpointConfig",
    "ConfigError",
    "ENV_CONFIGS",
    "AGENT_CONFIGS",
    "make_config",
    "register_configs",
    "config_dir",
]


class ConfigError(ValueError):
    """A configuration that does not fit the schema (an unknown key, a wrong type or name)."""


# ---------------------------------------------------------------------------- worlds
def _schema_of(cls: type, name: str) -> type:
    """A mutable config schema with the fields, types and defaults of the frozen dataclass
    ``cls``: the world's own table stays the one place that names each setting."""
    hints = get_type_hints(cls)
    return make_dataclass(
        name, [(f.name, hints[f.name], field(default=f.default)) for f in fields(cls)]
    )


CliffRewardConfig = _schema_of(CliffReward, "CliffRewardConfig")
CliffRewardConfig.__doc__ = "The cliff world's reward weights: the fields of ``CliffReward``."


@dataclass
class EnvConfig:
    """The world and its sketch layer (arXiv 1611.01796, §3)."""

    name: str = "craft"  # craft | maze | cliff
    n_envs: int = 100  # worlds stepped together
    rules: str | None = None  # the world's rules/tasks YAML file; None: the packaged tables
    tasks: Any = None  # task names to train on (a list, or one name); None: all
    holdout: Any = None  # tasks held out of training (a list, one name, or a named split: paper)
    max_steps: int = 100  # episode time limit (truncated after it)
    max_subtask_steps: int = 15  # low-level steps after which STOP is forced
    reward_on: str = "goal"  # goal | sketch_end
    obs_dtype: str = "float32"  # storage of the observation features


@dataclass
class CraftEnvConfig(EnvConfig):
    """The crafting world (paper §4.2)."""

    obs_dtype: str = "uint8"  # its 0/1 and count features fit a quarter of float32's bytes
    backend: str = "auto"  # auto (compiled CPU kernels where numba runs) | torch | numba
    n_threads: int | None = None  # threads of those kernels; None: one per torch thread


@dataclass
class MazeEnvConfig(EnvConfig):
    """The maze, or "light world" (paper §4.2)."""

    name: str = "maze"


@dataclass
class CliffEnvConfig(EnvConfig):
    """The MuJoCo cliff world (paper §4.2, Fig. 2b), behind the continuous sketch layer."""

    name: str = "cliff"
    n_envs: int = 64
    max_steps: int = 1000  # env steps of 0.05 s
    max_subtask_steps: int = 500  # a segment is 1-3 tiles of 3 m
    n_threads: int | None = None  # physics threads; None: every core this process may use
    frame_skip: int = 5  # physics steps per env step (as Gymnasium's Ant-v5)
    fall_height: float = -0.25  # torso height (m; tile tops at 0) below which the ant fell
    upright_min: float | None = None  # tilt cosine below which the ant has fallen; None: off
    reward: CliffRewardConfig = field(default_factory=lambda: CliffRewardConfig())
    quit_is_failure: bool = False  # a sketch ended by STOP short of the goal is a fall
    quit_penalty: float = 0.0  # charged when the agent's own STOP quits short of the goal
    # start states beyond the paper's (0: facing east, standing, mid-tile), as at a hand-over:
    start_yaw: float = 0.0  # the torso's yaw uniform in [-start_yaw, start_yaw] rad (<= pi)
    start_offset: float = 0.0  # up to this many tiles off the start tile's middle, per axis
    start_speed: float = 0.0  # a planar speed uniform in [0, start_speed] m/s, any direction
    start_tail: int = 0  # up to this many tiles come along behind the start, straight or turning


ENV_CONFIGS: dict[str, type[EnvConfig]] = {
    "craft": CraftEnvConfig,
    "maze": MazeEnvConfig,
    "cliff": CliffEnvConfig,
}


# ---------------------------------------------------------------------------- agents
@dataclass
class ModularAgentConfig:
    """The modular agent: a subpolicy per symbol, task-conditioned critics (paper §3)."""

    name: str = "modular"
    hidden: Any = 128  # subpolicy hidden units (an int; a list of ints for the continuous MLP)
    stop_bias: float = -3.0  # initial bias of the STOP logit (the authors' -3)
    first_layer: str = "auto"  # dense | sparse (from the non-zero features) | auto (sparse > 64)
    critic: str = "task+state"  # task+state | state | task | none (paper §4.4)
    sparse_critic: Any = "auto"  # true | false | auto (with the sparse first layer)
    critic_per_step: bool = False  # one value function per (task, sketch position)
    critic_hidden: list[int] | None = None  # an MLP task critic; None: the paper's linear one
    activation: str = "tanh"  # continuous subpolicies: tanh | relu
    log_std_init: float = -0.5  # continuous subpolicies: initial log std of the torques
    min_std: float = 0.0  # continuous subpolicies: a floor under the torque std
    obs_norm: bool = True  # continuous subpolicies: standardize observations (running stats)
    # torch: torch's default initialisation | unit_scaling: TF1's uniform unit scaling x1.43,
    # zero biases (the authors' code; the STOP bias stays stop_bias)
    init: str = "torch"


@dataclass
class IndependentAgentConfig(ModularAgentConfig):
    """The Independent baseline (paper §4.3): a policy per task, the modular agent's options."""

    name: str = "independent"


@dataclass
class AdaptAgentConfig(ModularAgentConfig):
    """Adaptation (paper §4.5): a high-level policy over a trained modular run's subpolicies,
    for tasks without a sketch; the critic options are the modular agent's."""

    name: str = "adapt"
    source: str | None = None  # checkpoint.pt of the modular run whose subpolicies are used
    max_options: int = 8  # subpolicies run per episode at most (the layer's free slots)
    train_subpolicies: bool = False  # let the subpolicies keep training (default: frozen)


@dataclass
class JointAgentConfig(ModularAgentConfig):
    """The Joint baseline (paper §4.3): one policy over features and the sketch's encoding."""

    name: str = "joint"


@dataclass
class QAutomatonAgentConfig:
    """The Q automaton baseline (paper §4.3 (b)): Q values over A+ for (state, symbol),
    off-policy Q-learning from a replay buffer. Discrete worlds only (craft, maze)."""

    name: str = "q_automaton"
    hidden: int = 256  # hidden units of the Q network (the authors' Q model: 256)
    first_layer: str = "auto"  # dense | sparse (from the non-zero features) | auto (sparse > 64)
    buffer_size: int = 100_000  # replay capacity in transitions
    batch_size: int = 256  # transitions per gradient step
    replay_ratio: float = 4.0  # transitions sampled per transition collected
    target_every: int = 250  # gradient steps between target-network copies
    learn_starts: int = 5_000  # transitions stored before the first gradient step
    eps_init: float = 1.0  # exploration rate at the start ...
    eps_end: float = 0.1  # ... falling linearly to this (the authors' Q model: 1 -> 0.1)
    eps_frames: int = 500_000  # ... over this many env steps
    eval_eps: float = 0.05  # exploration rate of the evaluation policy
    loss_function: str = "smooth_l1"  # smooth_l1 (Huber) | l2 | l1
    double_dqn: bool = False


@dataclass
class OptionCriticAgentConfig:
    """The option-critic baseline (paper §4.3 (a); Bacon et al. 2017): options with learned
    terminations and an epsilon-greedy policy over options, given the task, not the sketch."""

    name: str = "option_critic"
    n_options: int = 0  # K; 0: as many as the symbols of the tasks' sketches
    hidden: Any = 128  # intra-option policies and option values (a list: continuous MLP)
    termination_hidden: int = 64  # the termination network
    first_layer: str = "auto"  # dense | sparse (from the non-zero features) | auto (sparse > 64)
    eps: float = 0.1  # the policy over options' exploration rate
    termination_reg: float = 0.01  # xi, the termination regularizer / deliberation cost
    activation: str = "tanh"  # continuous options
    log_std_init: float = -0.5  # continuous options
    min_std: float = 0.0  # continuous options
    obs_norm: bool = True  # continuous options: standardize observations
    clip: bool = False  # PPOC: the intra-option ratio clipped at loss.clip_epsilon
    source: str | None = None  # adaptation: checkpoint.pt of an option-critic run whose options ...
    train_options: bool = False  # ... stay frozen (only the policy over options learns) unless true


AGENT_CONFIGS: dict[str, type] = {
    "adapt": AdaptAgentConfig,
    "option_critic": OptionCriticAgentConfig,
    "q_automaton": QAutomatonAgentConfig,
    "modular": ModularAgentConfig,
    "independent": IndependentAgentConfig,
    "joint": JointAgentConfig,
}


# ---------------------------------------------------------------------------- learning
@dataclass
class LossConfig:
    """The actor-critic loss (paper eq. 2-3) and its value estimator."""

    name: str = "a2c"  # a2c (the paper) | ppo (clipped multi-epoch updates)
    gamma: float = 0.9
    lmbda: float = 1.0  # GAE's lambda; 1: the discounted return
    # gae: TorchRL's GAE over the batch (bootstrapped at its end) | mc: the whole episode's
    # discounted return, computed by collector.mode=episodes (the paper's q_i)
    estimator: str = "gae"
    entropy_coef: float = 0.001
    critic_coef: float = 1.0
    clip_epsilon: float | None = None  # PPO's clip; None: the plain policy gradient
    normalize_advantage: bool = False
    epochs: int = 1  # passes over each batch
    minibatches: int = 1  # minibatches per pass
    # the critic's forward and backward in a second thread beside the actor's: the same
    # gradients (disjoint parameters), faster on two cores with threads=1
    critic_thread: bool = False


@dataclass
class OptimConfig:
    """The optimizer, gradient clipping and the learning-rate schedule."""

    name: str = "rmsprop"  # rmsprop | tf_rmsprop (TF1's, as in the authors' code) | adam
    lr: float = 1e-3
    alpha: float = 0.99  # RMSProp's decay
    max_grad_norm: float = 1.0
    # norm: clip the gradient's norm at max_grad_norm | squared_norm: scale it by
    # min(1, 1 / |g|^2) (the authors' code)
    rescale: str = "norm"
    lr_final: float | None = None  # with anneal_frames: linear decay to it
    anneal_frames: int | None = None  # env steps of the decay


@dataclass
class CurriculumConfig:
    """Algorithm 2 (paper §3.2) and its ablations (paper §4.4)."""

    length_bound: bool = True
    weighting: bool = True
    r_good: float = 0.8
    window: int = 200  # recent episodes per task behind r_hat
    min_episodes: int = 50  # episodes an active task needs before l_max can grow
    # updates between recomputations over the period's episodes (the authors' code: 500);
    # None: from the running window after every batch
    period: int | None = None


@dataclass
class CollectorConfig:
    """Batches and stopping rules (any of them ends training)."""

    frames_per_batch: int = 2000  # D transitions per update
    # steps: slices of the running worlds | torchrl: the same through TorchRL's Collector |
    # episodes: whole episodes in lockstep until D transitions (the authors'; loss.estimator=mc) |
    # distributed: the slices on Ray workers (pip install 'torchrl-sketch[distributed]')
    mode: str = "steps"
    overlap: bool = False  # steps: collect the next batch in a thread while this one trains
    # overlap: that thread also estimates the batch's values and advantages (with a copy of the
    # critic as of its actions' parameters, one update before the learner's)
    overlap_values: bool = False
    # episodes: reset a row whose episode ended during a round (its later episodes are not
    # recorded) | false: leave it stepping unreset, or standing where the env honours partial
    # steps (faster; the same recorded episodes in distribution, other random draws)
    reset_finished: bool = True
    workers: int = 2  # distributed: Ray workers, each stepping n_envs / workers of the worlds
    worker_cpus: float = 1.0  # distributed: Ray CPUs reserved per worker
    # distributed: an existing Ray cluster ("auto": the one `ray start` made on this node, or
    # ray://host:10001); None: start Ray on this machine
    ray_address: str | None = None
    max_updates: int | None = None
    max_frames: int | None = None
    max_episodes: int | None = 4_000_000
    max_minutes: float | None = None


@dataclass
class EvalConfig:
    """Periodic evaluation on fresh worlds."""

    every: int = 100  # updates between evaluations (0: none)
    episodes_per_task: int = 100
    final_episodes_per_task: int | None = None  # the final evaluation's; None: episodes_per_task
    n_envs: int = 1000
    target_completion: float | None = None  # stop once the mean completion reaches it
    mode: str = "sample"  # sample: draw the actions (the paper) | mean: each one's mode
    # the final evaluation's time limit in minutes; None: 10% of collector.max_minutes (at
    # least 1) for a time-bounded run, else none
    final_minutes: float | None = None


@dataclass
class LoggerConfig:
    """Where the scalars go (TorchRL's loggers)."""

    backend: str = "wandb"  # wandb | tensorboard | csv | none
    mode: str = "offline"  # wandb: offline (``wandb sync`` uploads later) | online
    project: str = "torchrl-sketch"
    exp_name: str = "sketch"


@dataclass
class CheckpointConfig:
    """Checkpoints: exact resume, or a warm start from another run."""

    every: int = 100  # updates between checkpoints (0: none)
    resume: str | None = (
        None  # continue this checkpoint's run exactly; auto: the run folder's, if any
    )
    init: str | None = None  # start from its policy and the critic of the shared tasks
    init_fresh_stop: bool = False  # with init: keep this run's initial STOP heads


@dataclass
class Config:
    """A training run."""

    env: Any = MISSING  # one of ENV_CONFIGS, chosen by the env group (or make_config)
    agent: Any = MISSING  # one of AGENT_CONFIGS, chosen by the agent group
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    seed: int = 0
    threads: int | None = None  # torch intra-op threads; None: torch's default
    device: str = "cpu"  # worlds, agent and learner: cpu | cuda | cuda:N (any torch device)
    # the recipe file that set this config (conf/recipe/); the trainer refuses a recipe made
    # for another world. None: a config built in Python, unchecked
    recipe: str | None = None


def register_configs(cs: ConfigStore | None = None) -> ConfigStore:
    """Registers the schemas: ``config_schema``, and per group ``schema`` (``env``: one per
    world, ``schema_<name>``; ``agent``: one per agent)."""
    cs = ConfigStore.instance() if cs is None else cs
    cs.store(name="config_schema", node=Config)
    for name, node in ENV_CONFIGS.items():
        cs.store(group="env", name=f"schema_{name}", node=node)
    for name, node in AGENT_CONFIGS.items():
        cs.store(group="agent", name=f"schema_{name}", node=node)
    for group, node in (
        ("loss", LossConfig), ("optim", OptimConfig), ("curriculum", CurriculumConfig),
        ("collector", CollectorConfig), ("eval", EvalConfig), ("logger", LoggerConfig),
    ):  # fmt: skip
        cs.store(group=group, name="schema", node=node)
    return cs


def _choice(data: Mapping, group: str, table: Mapping[str, type], default: str) -> type:
    node = data.get(group) or {}
    name = node.get("name", default) if isinstance(node, Mapping) else default
    if name not in table:
        raise ConfigError(f"unknown {group} {name!r}; valid {group}s: {sorted(table)}")
    return table[name]


def make_config(cfg: Mapping | DictConfig | None = None) -> DictConfig:
    """The typed config of a run: the schema's defaults, overridden by ``cfg``.

    Args:
        cfg: a plain mapping or a ``DictConfig`` (e.g. Hydra's composed config) holding any
            subset of the keys; ``env.name`` and ``agent.name`` pick those groups' schemas.

    Raises:
        ConfigError: an unknown key, a value of the wrong type or an unknown world or agent,
            naming the key.
    """
    if isinstance(cfg, DictConfig):
        data = OmegaConf.to_container(cfg, resolve=True)
    else:
        data = dict(cfg or {})
    env = _choice(data, "env", ENV_CONFIGS, "craft")
    agent = _choice(data, "agent", AGENT_CONFIGS, "modular")
    schema = OmegaConf.structured(Config(env=env(), agent=agent()))
    try:
        merged = OmegaConf.merge(schema, data)
    except OmegaConfBaseException as err:
        raise ConfigError(f"bad config: {err}") from None
    OmegaConf.set_readonly(merged, True)
    return merged


def config_dir() -> str:
    """The folder of the Hydra configs: ``torchrl_sketch/conf`` in an installed package, the
    repository's ``conf/`` in a checkout."""
    from pathlib import Path

    package = Path(__file__).resolve().parents[1]
    for path in (package / "conf", package.parent / "conf"):
        if (path / "config.yaml").is_file():
            return str(path)
    raise FileNotFoundError(
        f"no Hydra configs (config.yaml) in {str(package / 'conf')!r} or "
        f"{str(package.parent / 'conf')!r}: reinstall torchrl-sketch"
    )


register_configs()  # the schemas are in Hydra's ConfigStore once this module is imported

"""The experiments of ``benchmarks/experiments.py``: each artefact's arms (agents, critics or
curricula) with the paper's values, the budgets and default seeds per world and recipe, and the
checks of a recipe and of the Hydra overrides against an experiment. ``experiments.py`` imports
every name here and keeps it importable from there."""

from __future__ import annotations

from dataclasses import dataclass, field


class ExperimentError(ValueError):
    """Bad input to an experiment: the message names the bad value and what was expected."""


@dataclass(frozen=True)
class Arm:
    """One line of an experiment: config group choices and values, and the paper's figure."""

    label: str
    groups: dict = field(default_factory=dict)  # e.g. {"agent": "option_critic"}
    values: dict = field(default_factory=dict)  # e.g. {"agent.critic": "state"}
    paper: float | None = None  # the paper's value, drawn as a dashed line
    paper_label: str = "paper"

    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in {**self.groups, **self.values}.items()]


@dataclass(frozen=True)
class Experiment:
    name: str
    artefact: str  # the file stem of its figure or table
    world: str
    arms: dict
    title: str
    x: str = "episodes"  # the curves' x: episodes | frames (env steps)


T1 = "Table 1, multitask"
MODULAR = 0.89  # the paper's Table 1: the modular agent, multitask
AGENTS = {
    "modular": Arm("modular", {"agent": "modular"}, paper=MODULAR, paper_label=T1),
    "independent": Arm("independent", {"agent": "independent"}, paper=0.44, paper_label=T1),
    "joint": Arm("joint", {"agent": "joint"}, paper=0.49, paper_label=T1),
    # every task active from the start: the option-critic's best curriculum (paper §4.3)
    "option_critic": Arm(
        "option-critic",
        {"agent": "option_critic", "curriculum": "no_length"},
        paper=0.47,
        paper_label=T1,
    ),
    "q_automaton": Arm("Q automaton", {"agent": "q_automaton"}),
}
FULL = "the full model: Table 1, multitask"
# the critics that ignore the state are a value per task (and sketch step), or one value: no
# hidden layers (the improved recipe's MLP critic is for the state-reading ones)
CONSTANT = {"agent.critic_hidden": "null"}
CRITICS = {
    "task_state": Arm("task+state", {"agent": "modular"}, {"agent.critic": "task+state"}, MODULAR, FULL),
    "state": Arm("state", {"agent": "modular"}, {"agent.critic": "state"}),
    "task": Arm("task", {"agent": "modular"}, {"agent.critic": "task", **CONSTANT}),
    "none": Arm("none", {"agent": "modular"}, {"agent.critic": "none", **CONSTANT},
                MODULAR / 2, "the paper, §4.4: under half the full critic's"),
}  # fmt: skip
CURRICULA = {
    "full": Arm("len+wgt (full)", {"agent": "modular", "curriculum": "default"}, paper=MODULAR,
                paper_label=FULL),
    "no_length": Arm("wgt (no length bound)", {"agent": "modular", "curriculum": "no_length"}),
    "no_weight": Arm("len (no weighting)", {"agent": "modular", "curriculum": "no_weight"}),
    "none": Arm("none", {"agent": "modular", "curriculum": "none"}),
}  # fmt: skip
EXPERIMENTS = {
    e.name: e
    for e in (
        Experiment("fig3a", "fig3a_craft", "craft", AGENTS, "Fig. 3a: crafting world"),
        Experiment("fig3b", "fig3b_maze", "maze", {k: Arm(a.label, a.groups) for k, a in
                   AGENTS.items()}, "Fig. 3b: maze"),
        # the Q automaton is defined for the discrete worlds only
        Experiment("fig3c", "fig3c_cliff", "cliff", {k: Arm(a.label, a.groups) for k, a in
                   AGENTS.items() if k != "q_automaton"}, "Fig. 3c: cliff world", x="frames"),
        Experiment("fig4a", "fig4a_critics", "craft", CRITICS, "Fig. 4a: critics"),
        Experiment("fig4b", "fig4b_curricula", "craft", CURRICULA, "Fig. 4b: curricula"),
        Experiment("fig4c", "fig4c_tasks", "craft", {"modular": AGENTS["modular"]},
                   "Fig. 4c: per-task completion of the modular agent"),
        Experiment("table1", "table1", "craft", {}, "Table 1: multitask, 0-shot, adaptation"),
    )
}  # fmt: skip
TABLE1_AGENTS = ("modular", "joint", "independent", "option_critic")

UNBOUNDED = ["collector.max_minutes=null", "collector.max_updates=null"]
# full: the faithful recipe's 3M episodes (the authors' N_ITERS, the paper's "after 3 million
# episodes"); the improved recipe's env steps where the modular agent reaches the paper's
# 0.89 (crafting, 1.1M episodes) and 0.9 (maze, 0.8M); the cliff recipe's 50M (its learning
# rate's decay, a tenth of the authors' budget). smoke: a few thousand env steps and the final evaluation (Fig. 4c, whose
# point is the curve's steps, also one periodic evaluation).
# the final evaluation of a full run: at least 500 fresh episodes per task (sampled actions)
FINAL = "eval.final_episodes_per_task=500"
BUDGETS = {
    "full": {
        ("craft", "fast"): ["collector.max_frames=30000000", "collector.max_episodes=null",
                            FINAL],
        ("maze", "fast"): ["collector.max_frames=20000000", "collector.max_episodes=null", FINAL],
        ("craft", "faithful"): ["collector.max_episodes=3000000", "collector.max_frames=null",
                                "eval.every=500", FINAL],
        ("maze", "faithful"): ["collector.max_episodes=3000000", "collector.max_frames=null",
                               "eval.every=500", FINAL],
        ("cliff", "cliff"): ["collector.max_frames=50000000", "collector.max_episodes=null",
                             "env.n_threads=1", "eval.final_episodes_per_task=32"],
    },
    "smoke": {
        "craft": ["env.n_envs=8", "collector.frames_per_batch=800"],
        "maze": ["env.n_envs=8", "collector.frames_per_batch=800"],
        "cliff": ["env.n_envs=4", "env.n_threads=1", "env.max_steps=50",
                  "env.tasks=['path 0','path 1','path 2','path 3']",
                  "collector.frames_per_batch=200", "eval.n_envs=4"],
    },
}  # fmt: skip
SMOKE = ["collector.max_frames=null", "collector.max_episodes=null", "collector.max_minutes=null",
         "collector.max_updates=3", "eval.episodes_per_task=1", "eval.n_envs=10"]  # fmt: skip
TABLE1_BUDGETS = {
    "full": ["--budget", "full"],
    "smoke": ["--budget", "smoke", "env.n_envs=16", "collector.frames_per_batch=320",
              "collector.max_frames=640", "eval.episodes_per_task=2", "eval.n_envs=20"],
}  # fmt: skip
SEEDS = {"full": {"fast": [0, 1, 2, 3, 4], "faithful": [0, 1, 2], "cliff": [0, 1, 2]},
         "smoke": {"fast": [0], "faithful": [0], "cliff": [0]}}  # fmt: skip
REPS = {"full": 5000, "smoke": 200}  # bootstrap resamples
GRID = 60  # points of the shared x grid of a curve


def hydra_recipe(exp: Experiment, recipe: str) -> str:
    if exp.world != "cliff":
        return recipe
    if recipe != "fast":
        raise ExperimentError(
            f"{exp.name} --recipe {recipe}: the cliff world has one recipe, the improved one "
            "(recipe=cliff: PPO, GAE, Adam; conf/recipe/cliff.yaml): use --recipe fast"
        )
    return "cliff"


def budget_overrides(exp: Experiment, recipe: str, budget: str) -> list[str]:
    if exp.name == "table1":
        return list(TABLE1_BUDGETS[budget])
    if budget == "smoke":
        every = 2 if exp.name == "fig4c" else 0
        return SMOKE + [f"eval.every={every}"] + BUDGETS["smoke"][exp.world]
    return UNBOUNDED + BUDGETS["full"][(exp.world, hydra_recipe(exp, recipe))]


def check_overrides(exp: Experiment, overrides: list[str]) -> None:
    """Refuses an override Hydra cannot parse, a sweep, or one of the keys the grid sets."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    fixed = {"seed", "env", "recipe", "arm", "checkpoint.resume"}
    if exp.name == "table1":  # generalization.py sets these per agent and cell
        fixed |= {"agent", "env.tasks", "env.holdout", "agent.source"}
    for arm in exp.arms.values():
        fixed |= set(arm.groups) | set(arm.values)
    for text in overrides:
        try:
            (o,) = OverridesParser.create().parse_overrides([text])
        except OverrideParseException as err:
            raise ExperimentError(f"override {text!r}: {err}") from None
        if o.is_sweep_override():
            raise ExperimentError(
                f"override {text!r} is a sweep; the grid of {exp.name} is its arms "
                f"{list(exp.arms)} x --seeds"
            )
        if o.key_or_group in fixed or o.key_or_group.startswith("hydra."):
            raise ExperimentError(
                f"override {text!r}: {o.key_or_group} is set by {exp.name} itself "
                f"(keys it sets: {sorted(fixed)})"
            )

"""One command per artefact of the paper (arXiv 1611.01796): Fig. 3a-c, Fig. 4a-c and Table 1.

An experiment is a grid of arms (agents, critics or curricula) x seeds, run as one Hydra
multirun of ``torchrl_sketch.train`` (each job ``checkpoint.resume=auto``, so a rerun continues
where the last call stopped), then aggregated: one JSON per run and CSV tables in the results
folder, interval estimates over seeds (rliable's stratified bootstrap), and the figure as PNG and
SVG. Table 1 runs ``benchmarks/generalization.py`` per agent and seed. The multirun is hosted in
this process, so ``all`` starts the joblib launcher's worker processes once for every experiment.

Usage:
    python benchmarks/experiments.py <fig3a|fig3b|fig3c|fig4a|fig4b|fig4c|table1|all>
        [--recipe fast|faithful] [--budget full|smoke] [--seeds 0,1,2] [--jobs N]
        [--launcher joblib|slurm|basic] [--aggregate-only] [--results DIR] [--runs DIR]
        [--figures DIR] [--root DIR] [overrides ...]

Full budgets write ``results/<experiment>_<recipe>/`` (``manifest.json``, one JSON per run,
``curves.csv``, ``final.csv``), ``benchmarks/figures/<artefact>_<recipe>.png`` and ``.svg`` and
the runs under ``outputs/experiments/``; ``--budget smoke`` writes the same under
``outputs/smoke/`` (``--root`` moves all three). A results or runs folder holds one experiment:
another experiment, recipe, budget or config there is refused before anything is written.
The last line reads ``<experiment> (<recipe>, <budget>): <arm> <mean> [<low>, <high>], ...``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[1]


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
AGENTS = {
    "modular": Arm("modular", {"agent": "modular"}, paper=0.89, paper_label=T1),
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
    "task_state": Arm("task+state", {"agent": "modular"}, {"agent.critic": "task+state"}, 0.89, FULL),
    "state": Arm("state", {"agent": "modular"}, {"agent.critic": "state"}),
    "task": Arm("task", {"agent": "modular"}, {"agent.critic": "task", **CONSTANT}),
    "none": Arm("none", {"agent": "modular"}, {"agent.critic": "none", **CONSTANT}, 0.445,
                "§4.4: below half the full critic's after 3M episodes"),
}  # fmt: skip
CURRICULA = {
    "full": Arm("len+wgt (full)", {"agent": "modular", "curriculum": "default"}, paper=0.89,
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
# 0.89 (crafting, 1.1M episodes) and 0.9 (maze, 0.8M); the cliff recipe's 14M (its learning
# rate's decay). smoke: a few thousand env steps and the final evaluation (Fig. 4c, whose
# point is the curve's steps, also one periodic evaluation).
BUDGETS = {
    "full": {
        ("craft", "fast"): ["collector.max_frames=30000000", "collector.max_episodes=null"],
        ("maze", "fast"): ["collector.max_frames=20000000", "collector.max_episodes=null"],
        ("craft", "faithful"): ["collector.max_episodes=3000000", "collector.max_frames=null",
                                "eval.every=500"],
        ("maze", "faithful"): ["collector.max_episodes=3000000", "collector.max_frames=null",
                               "eval.every=500"],
        ("cliff", "cliff"): ["collector.max_frames=14000000", "collector.max_episodes=null",
                             "env.n_threads=1", "eval.every=200", "eval.episodes_per_task=8",
                             "eval.n_envs=64"],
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


# ---------------------------------------------------------------------------- folders
def manifest_of(exp: Experiment, recipe: str, budget: str, seeds: list[int], overrides) -> dict:
    return {"experiment": exp.name, "artefact": exp.artefact, "recipe": recipe,
            "budget": budget, "world": exp.world, "seeds": seeds, "overrides": overrides,
            "arms": {k: a.overrides() for k, a in exp.arms.items()}}  # fmt: skip


def _as_dict(overrides: list[str]) -> dict[str, str]:
    from torchrl_sketch.trainer.checkpoint import RESUMABLE_CHANGES

    pairs = dict(o.split("=", 1) for o in overrides)
    return {k: v for k, v in pairs.items()
            if not any(k == r or k.startswith(r + ".") for r in RESUMABLE_CHANGES)}  # fmt: skip


def check_folder(folder: Path, new: dict, what: str, config: bool = True) -> None:
    """Refuses ``folder`` unless it is empty or holds this experiment, recipe, budget and
    (``config``) overrides; a budget that only extends the runs, or new seeds, are fine."""
    if not folder.exists() or not any(folder.iterdir()):
        return
    path = folder / "manifest.json"
    if not path.is_file():
        raise ExperimentError(
            f"{what} folder {str(folder)!r} is not empty and has no manifest.json: it is not a "
            f"folder of benchmarks/experiments.py; give {new['experiment']} another {what} folder"
        )
    old = json.loads(path.read_text())
    for key in ("experiment", "recipe", "budget"):
        if old.get(key) != new[key]:
            raise ExperimentError(
                f"{what} folder {str(folder)!r} holds {old.get('experiment')} (recipe "
                f"{old.get('recipe')}, budget {old.get('budget')}), not {new['experiment']} (recipe "
                f"{new['recipe']}, budget {new['budget']}); give this one another {what} folder"
            )
    if not config:
        return
    a, b = _as_dict(old["overrides"]), _as_dict(new["overrides"])
    changed = [f"{k}: {a.get(k)!r} -> {b.get(k)!r}" for k in sorted(a.keys() | b.keys())
               if a.get(k) != b.get(k)]  # fmt: skip
    changed += [f"arm {k}: {old['arms'][k]} -> {v}" for k, v in new["arms"].items()
                if k in old.get("arms", {}) and old["arms"][k] != v]  # fmt: skip
    if changed:
        raise ExperimentError(
            f"{what} folder {str(folder)!r} holds {new['experiment']} run with another config "
            f"({', '.join(changed)}); rerun it with its own, or give the new config other folders"
        )


def write_manifest(folder: Path, new: dict) -> None:
    path = folder / "manifest.json"
    old = json.loads(path.read_text()) if path.is_file() else {}
    seeds = sorted(set(old.get("seeds", [])) | set(new["seeds"]))
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**new, "seeds": seeds}, indent=1))


def write_arms(exp: Experiment, folder: Path) -> Path:
    """The config group ``arm``: one file per arm, so one multirun sweeps ``+arm=a,b,...``."""
    from omegaconf import OmegaConf

    (folder / "arm").mkdir(parents=True, exist_ok=True)
    for name, arm in exp.arms.items():
        lines = ["# @package _global_", f"# {exp.name}, arm {name}: written by experiments.py",
                 "defaults:", *(f"  - override /{g}: {c}" for g, c in arm.groups.items()),
                 "  - _self_"]  # fmt: skip
        if arm.values:
            values = OmegaConf.from_dotlist([f"{k}={v}" for k, v in arm.values.items()])
            lines.append(OmegaConf.to_yaml(values).rstrip())
        (folder / "arm" / f"{name}.yaml").write_text("\n".join(lines) + "\n")
    return folder


def job_overrides(exp: Experiment, recipe: str, arms_dir: Path, overrides: list[str]) -> list[str]:
    return [f"hydra.searchpath=['file://{arms_dir}']", f"env={exp.world}",
            f"recipe={hydra_recipe(exp, recipe)}", "checkpoint.resume=auto", "logger=csv",
            "threads=1", *overrides]  # fmt: skip


def check_runs(exp: Experiment, recipe: str, seeds, overrides: list[str], runs: Path) -> None:
    """Refuses a run folder whose checkpoint was trained with another config than the job
    that would resume it (Hydra would first rewrite the folder's ``.hydra`` files)."""
    import tempfile

    from hydra import compose, initialize_config_dir

    from torchrl_sketch.train import CONF
    from torchrl_sketch.trainer.checkpoint import CheckpointError, check_same_config
    from torchrl_sketch.trainer.config import make_config

    todo = [(a, s) for a in exp.arms for s in seeds
            if (runs / f"{a}_seed{s}" / "checkpoint.pt").is_file()]  # fmt: skip
    if not todo:
        return
    _fresh_hydra()
    with tempfile.TemporaryDirectory() as tmp, initialize_config_dir(CONF, version_base="1.3"):
        arms_dir = write_arms(exp, Path(tmp))
        for arm, seed in todo:
            cfg = compose("config", job_overrides(exp, recipe, arms_dir, overrides)
                          + [f"+arm={arm}", f"seed={seed}"])  # fmt: skip
            try:
                check_same_config(runs / f"{arm}_seed{seed}" / "checkpoint.pt", make_config(cfg))
            except CheckpointError as err:
                raise ExperimentError(f"{exp.name}: {err}") from None


# ---------------------------------------------------------------------------- running
def launcher_overrides(launcher: str, jobs: int | None) -> list[str]:
    if launcher == "joblib":
        return ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs or os.cpu_count() or 1}"]
    if launcher == "slurm":  # conf/hydra/launcher/slurm.yaml
        return ["hydra/launcher=slurm"] + (
            [f"hydra.launcher.array_parallelism={jobs}"] if jobs else []
        )
    return []  # Hydra's basic launcher: one job after another, in this process


def launch(exp: Experiment, recipe: str, seeds, overrides, runs: Path, launcher, jobs) -> None:
    """``python -m torchrl_sketch.train -m`` over the arms and seeds, hosted in this process."""
    from torchrl_sketch import train

    arms_dir = write_arms(exp, runs / ".arms")
    argv = [train.__file__, "--multirun", f"hydra.sweep.dir='{runs}'",
            "hydra.sweep.subdir=${hydra:runtime.choices.arm}_seed${seed}",
            *launcher_overrides(launcher, jobs), f"+arm={','.join(exp.arms)}",
            f"seed={','.join(map(str, seeds))}", *job_overrides(exp, recipe, arms_dir, overrides)]  # fmt: skip
    saved, sys.argv = sys.argv, argv
    try:
        train.main()
    except SystemExit as err:  # Hydra reports a failed job, then exits
        if err.code not in (0, None):
            raise ExperimentError(
                f"{exp.name}: a job of the sweep in {str(runs)!r} failed (its error is printed "
                "above); the finished runs are kept: rerun the same command to resume"
            ) from None
    finally:
        sys.argv = saved


def _fresh_hydra() -> None:
    """Forgets a config composition an earlier sweep's job left in this process."""
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()


def _generalize(argv: list[str]) -> None:
    from generalization import main

    _fresh_hydra()
    main(argv)


def run_table1(recipe: str, seeds, overrides, budget: str, results: Path, runs: Path,
               launcher: str, jobs: int | None) -> None:  # fmt: skip
    """``generalization.py`` per agent and seed without a result file yet (a rerun resumes)."""
    todo = [(a, s) for a in TABLE1_AGENTS for s in seeds
            if not (results / f"{a}_seed{s}.json").is_file()]  # fmt: skip
    argvs = [["--agents", a, "--seeds", str(s), "--recipe", recipe, "--out", str(runs),
              "--results", str(results), *TABLE1_BUDGETS[budget], "threads=1", *overrides]
             for a, s in todo]  # fmt: skip
    if launcher == "slurm":
        raise ExperimentError(
            "table1 runs benchmarks/generalization.py, not a Hydra app: on a cluster submit "
            f"`python benchmarks/generalization.py {' '.join(argvs[0] if argvs else [])}` per "
            f"agent and seed, then `experiments.py table1 --aggregate-only`"
        )
    if launcher == "basic" or jobs == 1 or len(argvs) < 2:
        for argv in argvs:
            _generalize(argv)
        return
    from joblib import Parallel, delayed

    # the arguments of Hydra's joblib launcher: loky reuses the workers a sweep started
    Parallel(n_jobs=jobs or os.cpu_count() or 1, backend="loky", prefer="processes",
             max_nbytes=None, mmap_mode="r")(delayed(_generalize)(a) for a in argvs)  # fmt: skip


# ---------------------------------------------------------------------------- results
CURVE_KEYS = ("update", "frames", "episodes", "minutes", "l_max", "completion", "per_task",
              "train_completion")  # fmt: skip


def trim(result: dict, exp: Experiment, arm: str, seed: int, run_dir: Path) -> dict:
    """A run's result file without what the figures do not read (the training success per
    task of each periodic evaluation)."""
    keys = ("config", "updates", "frames", "episodes", "minutes", "calls", "fps", "best", "final")
    return {"experiment": exp.name, "arm": arm, "seed": seed, "run_dir": str(run_dir),
            **{k: result[k] for k in keys},
            "curve": [{k: r[k] for k in CURVE_KEYS if k in r} for r in result["curve"]]}  # fmt: skip


def collect(exp: Experiment, seeds, runs: Path, results: Path) -> dict[str, list[dict]]:
    """Per arm, its runs' result files: copied (trimmed) from the runs folder, or the copy
    already in the results folder."""
    table, missing = {}, []
    for arm in exp.arms:
        for seed in seeds:
            src = runs / f"{arm}_seed{seed}" / "result.json"
            dst = results / f"{arm}_seed{seed}.json"
            if src.is_file():
                row = trim(json.loads(src.read_text()), exp, arm, seed, src.parent)
                dst.write_text(json.dumps(row, indent=1))
            elif dst.is_file():
                row = json.loads(dst.read_text())
            else:
                missing.append(f"{arm}_seed{seed}")
                continue
            table.setdefault(arm, []).append(row)
    if missing:
        raise ExperimentError(
            f"{exp.name}: no result for {missing} in {str(runs)!r} or {str(results)!r}: run the "
            "experiment (without --aggregate-only), or give the --seeds that ran"
        )
    return table


def points(run: dict) -> list[dict]:
    """A run's evaluations: the periodic ones, then the final one (which replaces a periodic
    one at the same update)."""
    final = run["final"]
    return [r for r in run["curve"] if r["update"] < final["update"]] + [final]


def require_rliable() -> None:
    """Fails before any run where the aggregation could not import rliable's bootstrap."""
    try:
        from rliable import library  # noqa: F401
    except (ImportError, TypeError) as err:  # arch 7 under pandas 3: deprecate_kwarg changed
        raise ExperimentError(
            f"rliable.library does not import here ({type(err).__name__}: {err}); rliable 1.2 "
            "needs arch 7 (arch 8 dropped random_state), which needs pandas < 3"
        ) from None


def interval(scores: dict[str, np.ndarray], func, reps: int):
    """rliable's point estimates and 95% stratified bootstrap intervals of ``func``."""
    import logging
    import warnings

    from rliable import library

    logging.disable(logging.INFO)  # rliable logs a line per arm
    try:
        with warnings.catch_warnings():  # arch 7 deprecates the RandomState that rliable passes
            warnings.simplefilter("ignore", FutureWarning)
            return library.get_interval_estimates(scores, func, reps=reps,
                                                  random_state=np.random.RandomState(0))  # fmt: skip
    finally:
        logging.disable(logging.NOTSET)


def mean_per_point(s: np.ndarray) -> np.ndarray:  # metrics.aggregate_mean at each x
    return s.reshape(-1, s.shape[-1]).mean(0)


def iqm_per_point(s: np.ndarray) -> np.ndarray:  # metrics.aggregate_iqm at each x
    from scipy.stats import trim_mean

    return trim_mean(s.reshape(-1, s.shape[-1]), proportiontocut=0.25, axis=0)


def on_grid(runs: list[dict], x: str, series) -> tuple[np.ndarray, np.ndarray]:
    """The x grid the runs share, and ``series(row)`` (a vector) of every run on it: (runs,
    len(vector), grid points)."""
    pts = [points(r) for r in runs]
    lo, hi = max(p[0][x] for p in pts), min(p[-1][x] for p in pts)
    grid = np.linspace(lo, hi, GRID) if hi > lo else np.array([float(hi)])
    scores = np.stack([np.stack([np.interp(grid, [r[x] for r in p], col) for col in
                                 np.array([series(r) for r in p]).T]) for p in pts])  # fmt: skip
    return grid, scores


def curve_table(exp: Experiment, table: dict[str, list[dict]], reps: int):
    import pandas as pd

    tasks = list(next(iter(table.values()))[0]["final"]["per_task"])
    grids, scores = {}, {}
    for arm, runs in table.items():
        grids[arm], scores[arm] = on_grid(runs, exp.x, lambda r: [r["per_task"][t] for t in tasks])
    mean, mean_ci = interval(scores, mean_per_point, reps)
    iqm, iqm_ci = interval(scores, iqm_per_point, reps)
    frames = [pd.DataFrame({"arm": arm, "label": exp.arms[arm].label, exp.x: grids[arm],
                            "mean": mean[arm], "mean_low": mean_ci[arm][0],
                            "mean_high": mean_ci[arm][1], "iqm": iqm[arm], "iqm_low": iqm_ci[arm][0],
                            "iqm_high": iqm_ci[arm][1], "runs": len(table[arm])})
              for arm in table]  # fmt: skip
    return pd.concat(frames, ignore_index=True)


def final_table(exp: Experiment, table: dict[str, list[dict]], reps: int):
    import pandas as pd
    from rliable import metrics

    tasks = list(next(iter(table.values()))[0]["final"]["per_task"])
    scores = {a: np.array([[r["final"]["per_task"][t] for t in tasks] for r in runs])
              for a, runs in table.items()}  # fmt: skip
    mean, mean_ci = interval(scores, metrics.aggregate_mean, reps)
    iqm, iqm_ci = interval(scores, metrics.aggregate_iqm, reps)
    rows = []
    for arm, runs in table.items():
        (m_lo, m_hi), (i_lo, i_hi) = np.ravel(mean_ci[arm]), np.ravel(iqm_ci[arm])
        rows.append({"arm": arm, "label": exp.arms[arm].label, "runs": len(runs),
                     "mean": float(mean[arm]), "mean_low": m_lo, "mean_high": m_hi,
                     "iqm": float(iqm[arm]), "iqm_low": i_lo, "iqm_high": i_hi,
                     "paper": exp.arms[arm].paper,
                     **{k: np.mean([r[k] for r in runs]) for k in ("frames", "episodes", "minutes")},
                     **dict(zip(tasks, scores[arm].mean(0)))})  # fmt: skip
    return pd.DataFrame(rows)


def task_table(table: dict[str, list[dict]], reps: int):
    """Fig. 4c: per task, the mean completion over seeds on the episode grid, and its length."""
    import pandas as pd
    from torchrl_sketch.envs import load_craft_rules, load_maze_rules

    (runs,) = table.values()
    cfg = runs[0]["config"]["env"]
    load = {"craft": load_craft_rules, "maze": load_maze_rules}[cfg["name"]]
    lengths = {t.name: len(t.sketch) for t in load(cfg["rules"]).tasks}
    tasks = list(runs[0]["final"]["per_task"])
    grid, scores = on_grid(runs, "episodes", lambda r: [r["per_task"][t] for t in tasks])
    per_task = {t: scores[:, i : i + 1] for i, t in enumerate(tasks)}
    mean, ci = interval(per_task, mean_per_point, reps)
    return pd.concat([pd.DataFrame({"task": t, "length": lengths[t], "episodes": grid,
                                    "mean": mean[t], "low": ci[t][0], "high": ci[t][1]})
                      for t in tasks], ignore_index=True)  # fmt: skip


# ---------------------------------------------------------------------------- figures
def _save(fig, path: Path) -> list[Path]:
    import matplotlib

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    out = [path.with_suffix(".png"), path.with_suffix(".svg")]
    fig.savefig(out[0], dpi=120)
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # the SVG's labels stay text
        fig.savefig(out[1])
    return out


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


XLABEL = {"episodes": "training episodes", "frames": "env steps"}


def plot_curves(exp, recipe, budget, curves, table, path: Path) -> list[Path]:
    """Mean completion per arm with its 95% bootstrap band; the paper's values dashed; the Q
    automaton's best evaluation of each seed starred (the paper plots its best iteration)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for i, (arm, spec) in enumerate(exp.arms.items()):
        c, color = curves[curves.arm == arm], f"C{i}"
        n = len(table[arm])
        ax.plot(c[exp.x], c["mean"], "-", marker="o" if len(c) == 1 else None, color=color,
                label=f"{spec.label} ({n} seed{'s' * (n > 1)})")  # fmt: skip
        ax.fill_between(c[exp.x], c["mean_low"], c["mean_high"], color=color, alpha=0.2, lw=0)
        if spec.paper is not None:
            ax.axhline(spec.paper, ls="--", lw=1, color=color,
                       label=f"{spec.label}: {spec.paper:.2f} ({spec.paper_label})")  # fmt: skip
        if arm == "q_automaton":
            best = [r["best"] for r in table[arm] if r.get("best")]
            ax.plot([b[exp.x] for b in best], [b["completion"] for b in best], "*", ms=12,
                    color=color, label=f"{spec.label}: best evaluation per seed")  # fmt: skip
    ax.set_xlabel(XLABEL[exp.x])
    ax.set_ylabel("mean task completion (fresh worlds)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{exp.title}, recipe {recipe} ({budget} budget): mean, 95% bootstrap CI",
                 fontsize=10)  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_tasks(exp, recipe, budget, tasks, table, path: Path) -> list[Path]:
    """Fig. 4c: each task's mean completion coloured by its sketch length, and the
    curriculum's l_max of every seed as a step line on the right axis."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    lengths = sorted(tasks.length.unique())
    cmap = plt.get_cmap("viridis")
    color = {n: cmap(i / max(1, len(lengths) - 1) * 0.85) for i, n in enumerate(lengths)}
    shown = set()
    for _, t in tasks.groupby("task", sort=False):
        n = int(t.length.iloc[0])
        ax.plot(t.episodes, t["mean"], color=color[n], lw=1.2,
                label=None if n in shown else f"sketch length {n}")  # fmt: skip
        shown.add(n)
    arm = exp.arms["modular"]
    ax.axhline(
        arm.paper, ls="--", lw=1, color="k", label=f"mean {arm.paper:.2f} ({arm.paper_label})"
    )
    right = ax.twinx()
    for i, run in enumerate(table["modular"]):
        rows = [r for r in run["curve"] if "l_max" in r]  # held to the final evaluation
        xs = [r["episodes"] for r in rows] + [run["final"]["episodes"]]
        right.step(xs, [r["l_max"] for r in rows] + [rows[-1]["l_max"]], where="post",
                   color="0.4", lw=0.8, ls=":", label="curriculum l_max" if i == 0 else None)  # fmt: skip
    right.set_ylabel("curriculum l_max (dotted)")
    right.set_ylim(0, max(lengths) + 1)
    ax.set_xlabel(XLABEL["episodes"])
    ax.set_ylabel("task completion (fresh worlds)")
    ax.set_ylim(0, 1)
    n = len(table["modular"])
    ax.set_title(f"{exp.title}, recipe {recipe} ({budget} budget, mean of {n} seed{'s' * (n > 1)})",
                 fontsize=10)  # fmt: skip
    ax.grid(alpha=0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left", bbox_to_anchor=(1.08, 1))
    out = _save(fig, path)
    plt.close(fig)
    return out


def aggregate(exp, recipe, budget, seeds, runs: Path, results: Path, figures: Path) -> str:
    table = collect(exp, seeds, runs, results)
    reps = REPS[budget]
    curves = curve_table(exp, table, reps)
    final = final_table(exp, table, reps)
    curves.to_csv(results / "curves.csv", index=False)
    final.to_csv(results / "final.csv", index=False)
    stem = figures / f"{exp.artefact}_{recipe}"
    if exp.name == "fig4c":
        tasks = task_table(table, reps)
        tasks.to_csv(results / "tasks.csv", index=False)
        out = plot_tasks(exp, recipe, budget, tasks, table, stem)
    else:
        out = plot_curves(exp, recipe, budget, curves, table, stem)
    cells = ", ".join(f"{r.arm} {r.mean:.2f} [{r.mean_low:.2f}, {r.mean_high:.2f}]"
                      for r in final.itertuples())  # fmt: skip
    print(f"figure: {out[0]} (and .svg); tables: {results}")
    return f"{exp.name} ({recipe}, {budget}): {cells}"


def aggregate_table1(recipe, budget, seeds, results: Path, figures: Path) -> str:
    """Table 1 as Markdown: mean ± sd over seeds, the 95% bootstrap CI of the mean over seeds
    and tasks, the paper's value; the long table as ``table1.csv``."""
    import pandas as pd
    from generalization import PAPER
    from rliable import metrics

    rows, missing = {}, []
    for agent in TABLE1_AGENTS:
        for seed in seeds:
            f = results / f"{agent}_seed{seed}.json"
            if f.is_file():
                rows.setdefault(agent, []).append(json.loads(f.read_text()))
            else:
                missing.append(f"{agent}_seed{seed}")
    if missing:
        raise ExperimentError(f"table1: no result for {missing} in {str(results)!r}")
    cols = ("multitask", "zero-shot", "adaptation")
    scores = {(a, c): np.array([list(r[f"{c}_per_task"].values()) for r in rs])
              for a, rs in rows.items() for c in cols if rs[0].get(c) is not None}  # fmt: skip
    mean, ci = interval({f"{a}/{c}": s for (a, c), s in scores.items()}, metrics.aggregate_mean,
                        REPS[budget])  # fmt: skip
    long = []
    for a, c in scores:
        per_seed = [r[c] for r in rows[a]]
        long.append({"agent": a, "column": c, "seeds": len(per_seed), "mean": np.mean(per_seed),
                     "sd": np.std(per_seed, ddof=1) if len(per_seed) > 1 else 0.0,
                     **dict(zip(("ci_low", "ci_high"), np.ravel(ci[f"{a}/{c}"]))),
                     "paper": PAPER[a][cols.index(c)]})  # fmt: skip
    frame = pd.DataFrame(long)
    frame.to_csv(results / "table1.csv", index=False)
    lines = [f"Table 1 (crafting world, recipe {recipe}, {budget} budget): mean ± sd over seeds "
             "[95% stratified bootstrap CI], the paper's value in brackets.", "",
             "| agent | multitask | 0-shot | adaptation | seeds | env steps (train / adapt) |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for a, rs in rows.items():
        cells = []
        for i, c in enumerate(cols):
            r = frame[(frame.agent == a) & (frame.column == c)]
            paper = "—" if PAPER[a][i] is None else f"{PAPER[a][i]:.2f}"
            cells.append(f"— ({paper})" if r.empty else
                         f"{r['mean'].iloc[0]:.2f} ± {r['sd'].iloc[0]:.2f} [{r.ci_low.iloc[0]:.2f}, "
                         f"{r.ci_high.iloc[0]:.2f}] ({paper})")  # fmt: skip
        adapt = f"{rs[0]['adapt']['frames']:,}" if "adapt" in rs[0] else "—"
        lines.append(f"| {a} | {' | '.join(cells)} | {len(rs)} | {rs[0]['train']['frames']:,} / "
                     f"{adapt} |")  # fmt: skip
    notes = [f"{a} {c}: — ({rs[0][f'{c}_why']})" for a, rs in rows.items()
             for c in cols[1:] if rs[0].get(f"{c}_why")]  # fmt: skip
    path = figures / f"table1_{recipe}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines + ([""] + notes if notes else [])) + "\n")
    print("\n".join(lines))
    print(f"table: {path}; tables: {results}")
    m = frame[(frame.agent == "modular")].set_index("column")["mean"]
    return f"table1 ({recipe}, {budget}): modular " + ", ".join(
        f"{c} {v:.2f}" for c, v in m.items()
    )


# ---------------------------------------------------------------------------- main
def folders(args, exp: Experiment, recipe: str) -> tuple[Path, Path, Path]:
    tag = f"{exp.name}_{recipe}"
    root = Path(args.root) if args.root else (ROOT / "outputs" / "smoke" if args.budget == "smoke"
                                              else None)  # fmt: skip
    if root is None:
        base = (
            ROOT / "results" / tag,
            ROOT / "outputs" / "experiments" / tag,
            ROOT / "benchmarks" / "figures",
        )
    else:
        base = (root / "results" / tag, root / "runs" / tag, root / "figures")
    given = (args.results, args.runs, args.figures)
    return tuple(Path(g).resolve() if g else b for g, b in zip(given, base))


def run(args, exp: Experiment) -> str:
    recipe, budget = args.recipe, args.budget
    hydra_recipe(exp, recipe)
    results, runs, figures = folders(args, exp, recipe)
    overrides = list(args.overrides)
    check_overrides(exp, overrides)
    all_overrides = budget_overrides(exp, recipe, budget) + overrides
    default = SEEDS[budget]["cliff" if exp.world == "cliff" else recipe]
    manifest = manifest_of(exp, recipe, budget, args.seeds or default, all_overrides)
    for folder, what in ((results, "results"), (runs, "runs")):
        check_folder(folder, manifest, what, config=not args.aggregate_only)
    if args.aggregate_only and not (results / "manifest.json").is_file():
        raise ExperimentError(f"--aggregate-only: {str(results)!r} has no manifest.json")
    require_rliable()  # before hours of runs, not at their aggregation
    if args.aggregate_only:
        seeds = args.seeds or json.loads((results / "manifest.json").read_text())["seeds"]
    else:
        seeds = manifest["seeds"]
        if exp.name != "table1":
            check_runs(exp, recipe, seeds, all_overrides, runs)
        for folder in (results, runs):
            write_manifest(folder, manifest)
        if exp.name == "table1":
            run_table1(recipe, seeds, overrides, budget, results, runs, args.launcher, args.jobs)
        else:
            launch(exp, recipe, seeds, all_overrides, runs, args.launcher, args.jobs)
    if exp.name == "table1":
        return aggregate_table1(recipe, budget, seeds, results, figures)
    return aggregate(exp, recipe, budget, seeds, runs, results, figures)


def _seeds(text: str) -> list[int]:
    try:
        seeds = sorted({int(s) for s in text.split(",") if s.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"{text!r}: expected at least one seed")
    return seeds


def main(argv: list[str] | None = None) -> list[str]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("experiment", choices=[*EXPERIMENTS, "all"])
    p.add_argument("--recipe", default="fast", choices=("fast", "faithful"),
                   help="fast: the improved recipe; faithful: the authors' (cliff: fast only)")  # fmt: skip
    p.add_argument("--budget", default="full", choices=("full", "smoke"))
    p.add_argument("--seeds", type=_seeds, default=None, help="e.g. 0,1,2 (default: the budget's)")
    p.add_argument("--jobs", type=int, default=None, help="jobs at once (default: the cores)")
    p.add_argument("--launcher", default="joblib", choices=("joblib", "slurm", "basic"))
    p.add_argument("--aggregate-only", action="store_true", help="only the tables and figures")
    p.add_argument("--results", default=None, help="this experiment's results folder")
    p.add_argument("--runs", default=None, help="this experiment's sweep folder")
    p.add_argument("--figures", default=None, help="where the figures go")
    p.add_argument("--root", default=None, help="results/, runs/ and figures/ under this folder")
    p.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = p.parse_intermixed_args(argv)  # overrides may follow the options
    if args.experiment == "all" and (args.results or args.runs):
        p.error("--results and --runs name one experiment's folders; with all, use --root")
    if args.jobs is not None and args.jobs < 1:
        p.error(f"--jobs {args.jobs}: expected at least 1")
    from torchrl_sketch.perf import tune_malloc

    tune_malloc()
    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    if args.experiment == "all" and args.recipe != "fast":
        names.remove("fig3c")  # the cliff world has the improved recipe only
        print("all: fig3c skipped (the cliff world has one recipe: --recipe fast)")
    lines = []
    try:
        for name in names:
            lines.append(run(args, EXPERIMENTS[name]))
            print(lines[-1])
    except ExperimentError as err:
        raise SystemExit(f"experiments.py: error: {err}") from None
    return lines


if __name__ == "__main__":
    main()

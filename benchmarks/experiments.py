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
        [--launcher joblib|slurm|basic] [--arms a,b] [--adopt ARM:SEED=CHECKPOINT|RESULT.json]
        [--aggregate-only] [--results DIR] [--runs DIR] [--figures DIR] [--root DIR]
        [overrides ...]

Full budgets write ``results/<experiment>_<recipe>/`` (``manifest.json``, one JSON per run,
``curves.csv``, ``final.csv``), ``benchmarks/figures/<artefact>_<recipe>.png`` and ``.svg`` and
the runs under ``outputs/experiments/``; ``--budget smoke`` writes the same under
``outputs/smoke/`` (``--root`` moves all three). A results or runs folder holds one experiment:
another experiment, recipe, budget or config there is refused before anything is written.
The last line reads ``<experiment> (<recipe>, <budget>): <arm> <mean> [<low>, <high>], ...``.
``--arms`` runs some of the experiment's arms only (on several machines, say); the aggregate
takes every run finished so far. ``--adopt modular:0=run/checkpoint.pt`` makes a run trained
outside the sweep (``cliff_multitask.py``, say) that job's run: its config must be the job's
(checked before it is copied in); the sweep then resumes it and counts its calls.
``--adopt task_state:0=results/fig3a_faithful/modular_seed0.json`` takes a finished run's
result file instead (another experiment's run with this job's config: Fig. 3a's modular runs
are Fig. 4a's and 4b's full arms), and the sweep does not run that job. A job whose result file
is in the results folder and whose run folder holds no checkpoint is finished: not rerun.

The experiment definitions are in ``experiment_specs.py``, the result files, tables and
aggregation in ``experiment_results.py``, the figures in ``experiment_figures.py``, the
launchers in ``experiment_launch.py`` and ``--adopt`` in ``experiment_adopt.py``; their names
are importable from here too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment_adopt import adopt, parse_adoption, pending  # noqa: E402, F401
from experiment_figures import XLABEL, plot_curves, plot_tasks  # noqa: E402, F401
from experiment_launch import (  # noqa: E402, F401
    _fresh_hydra,
    check_job_configs,
    job_overrides,
    launch,
    launch_pending,
    launch_population,
    launcher_overrides,
    write_arms,
)
from experiment_results import (  # noqa: E402, F401
    CURVE_KEYS,
    aggregate,
    aggregate_table1,
    collect,
    curve_table,
    final_table,
    interval,
    iqm_per_point,
    mean_per_point,
    on_grid,
    points,
    require_rliable,
    task_table,
    trim,
)
from experiment_specs import (  # noqa: E402, F401
    AGENTS,
    BUDGETS,
    CONSTANT,
    CRITICS,
    CURRICULA,
    EXPERIMENTS,
    FULL,
    GRID,
    REPS,
    SEEDS,
    SMOKE,
    T1,
    TABLE1_AGENTS,
    TABLE1_BUDGETS,
    UNBOUNDED,
    Arm,
    Experiment,
    ExperimentError,
    budget_overrides,
    check_overrides,
    hydra_recipe,
)

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------- folders
def manifest_of(exp: Experiment, recipe: str, budget: str, seeds: list[int], overrides) -> dict:
    return {"experiment": exp.name, "artefact": exp.artefact, "recipe": recipe,
            "budget": budget, "world": exp.world, "seeds": seeds, "overrides": overrides,
            "arms": {k: a.overrides() for k, a in exp.arms.items()}}  # fmt: skip


def _as_dict(overrides: list[str]) -> dict[str, str]:
    from torchrl_sketch.trainer.checkpoint import RESUMABLE_CHANGES

    pairs, i = {}, 0
    while i < len(overrides):  # Hydra's key=value, or (Table 1's) an option and its value
        o = overrides[i]
        if o.startswith("--") and "=" not in o:
            pairs[o], i = (overrides[i + 1] if i + 1 < len(overrides) else ""), i + 2
        else:
            key, _, value = o.partition("=")
            pairs[key], i = value, i + 1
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


def write_manifest(folder: Path, new: dict) -> list[int]:
    """Writes ``new`` with the seeds of every call so far; returns those seeds."""
    path = folder / "manifest.json"
    old = json.loads(path.read_text()) if path.is_file() else {}
    seeds = sorted(set(old.get("seeds", [])) | set(new["seeds"]))
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**new, "seeds": seeds}, indent=1))
    return seeds


def check_runs(exp: Experiment, recipe: str, seeds, overrides: list[str], runs: Path) -> None:
    """Refuses a run folder whose checkpoint was trained with another config than the job
    that would resume it (Hydra would first rewrite the folder's ``.hydra`` files)."""
    jobs = [(a, s, runs / f"{a}_seed{s}" / "checkpoint.pt") for a in exp.arms for s in seeds]
    check_job_configs(exp, recipe, overrides, [job for job in jobs if job[2].is_file()])


# ---------------------------------------------------------------------------- running
def _generalize(argv: list[str]) -> None:
    from generalization import main

    _fresh_hydra()
    main(argv)


def run_table1(recipe: str, seeds, overrides, budget: str, results: Path, runs: Path,
               launcher: str, jobs: int | None, agents=TABLE1_AGENTS,
               population: bool = False) -> None:  # fmt: skip
    """``generalization.py`` per agent and seed without a result file yet (a rerun resumes);
    with ``population``, per agent: its seeds' training phases as one population."""
    missing = {a: [str(s) for s in seeds if not (results / f"{a}_seed{s}.json").is_file()]
               for a in agents}  # fmt: skip
    todo = ([(a, ",".join(ss)) for a, ss in missing.items() if ss] if population
            else [(a, s) for a, ss in missing.items() for s in ss])  # fmt: skip
    argvs = [["--agents", a, "--seeds", s, "--recipe", recipe, "--out", str(runs),
              "--results", str(results), *TABLE1_BUDGETS[budget], "threads=1",
              *(["--population"] if population else []), *overrides]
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
    arms = TABLE1_AGENTS if exp.name == "table1" else tuple(exp.arms)  # table1: its agents
    unknown = [a for a in args.arms or () if a not in arms]
    if unknown:
        raise ExperimentError(
            f"--arms {','.join(args.arms)}: {exp.name} has no arm {unknown}; its arms: "
            f"{', '.join(arms)}"
        )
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
        partial = bool(args.arms)
    else:
        seeds = manifest["seeds"]
        chosen = replace(exp, arms={k: exp.arms[k] for k in args.arms or exp.arms
                                    if k in exp.arms})  # fmt: skip
        if exp.name != "table1":
            check_runs(chosen, recipe, seeds, all_overrides, runs)
        if args.adopt:
            if exp.name == "table1":
                raise ExperimentError("--adopt: table1's runs are generalization.py's, not jobs")
            adopt(exp, recipe, seeds, all_overrides, runs, results, args.adopt)
        write_manifest(runs, manifest)
        merged = write_manifest(results, manifest)
        if exp.name == "table1":
            agents = tuple(args.arms or TABLE1_AGENTS)
            run_table1(recipe, seeds, overrides, budget, results, runs, args.launcher, args.jobs,
                       agents, args.population)  # fmt: skip
        else:
            todo = pending(chosen, seeds, runs, results)
            done = [f"{a}_seed{s}" for a in chosen.arms for s in seeds if s not in todo[a]]
            if done:
                print(f"{exp.name}: finished (a result file, no run to resume), not rerun: "
                      f"{', '.join(done)}")  # fmt: skip
            launch_pending(chosen, recipe, todo, all_overrides, runs, args.launcher, args.jobs,
                           args.population)  # fmt: skip
        # the aggregate covers every seed the results folder has run, not only this call's:
        # a run of one seed keeps the other seeds' rows
        partial, seeds = bool(args.arms) or merged != seeds, merged
    if exp.name == "table1":
        return aggregate_table1(recipe, budget, seeds, results, figures, partial=partial)
    return aggregate(exp, recipe, budget, seeds, runs, results, figures, partial=partial)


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
    p.add_argument("--arms", type=lambda t: [a.strip() for a in t.split(",") if a.strip()],
                   default=None, help="run only these arms, e.g. joint,option_critic")  # fmt: skip
    p.add_argument("--adopt", type=parse_adoption, action="append", default=[],
                   help="ARM:SEED=CHECKPOINT: a run trained outside the sweep, same config; "
                   "ARM:SEED=RESULT.json: a finished run's result file, same config")  # fmt: skip
    p.add_argument("--population", action="store_true",
                   help="each arm's seeds as one population in this process, their worlds "
                   "stepped as one batch (--recipe faithful: whole episodes, or the option-critic's slices)")  # fmt: skip
    p.add_argument("--aggregate-only", action="store_true", help="only the tables and figures")
    p.add_argument("--results", default=None, help="this experiment's results folder")
    p.add_argument("--runs", default=None, help="this experiment's sweep folder")
    p.add_argument("--figures", default=None, help="where the figures go")
    p.add_argument("--root", default=None, help="results/, runs/ and figures/ under this folder")
    p.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = p.parse_intermixed_args(argv)  # overrides may follow the options
    if args.experiment == "all" and (args.results or args.runs):
        p.error("--results and --runs name one experiment's folders; with all, use --root")
    if args.experiment == "all" and args.arms:
        p.error("--arms names one experiment's arms: give the experiment")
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

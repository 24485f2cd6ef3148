"""The results of ``benchmarks/experiments.py``: the runs' result files, copied (trimmed) into
the results folder; the tables over seeds on a shared x grid, with rliable's point estimates and
95% stratified bootstrap intervals (``curves.csv``, ``final.csv``, Fig. 4c's ``tasks.csv``); and
the aggregation that writes them and the figure, or Table 1 as Markdown and ``table1.csv``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from experiment_figures import plot_curves, plot_tasks
from experiment_specs import GRID, REPS, TABLE1_AGENTS, Experiment, ExperimentError

CURVE_KEYS = ("update", "frames", "episodes", "minutes", "l_max", "completion", "per_task",
              "train_completion")  # fmt: skip


def trim(result: dict, exp: Experiment, arm: str, seed: int, run_dir: Path) -> dict:
    """A run's result file without what the figures do not read (the training success per
    task of each periodic evaluation)."""
    keys = ("config", "updates", "frames", "episodes", "minutes", "calls", "fps", "best", "final")
    return {"experiment": exp.name, "arm": arm, "seed": seed, "run_dir": str(run_dir),
            **{k: result[k] for k in keys},
            **({"population": result["population"]} if "population" in result else {}),
            "curve": [{k: r[k] for k in CURVE_KEYS if k in r} for r in result["curve"]]}  # fmt: skip


def collect(exp: Experiment, seeds, runs: Path, results: Path,
            partial: bool = False) -> dict[str, list[dict]]:  # fmt: skip
    """Per arm, its runs' result files: copied (trimmed) from the runs folder, or the copy
    already in the results folder. A run without either is an error, or with ``partial``
    (some arms run elsewhere) left out and named."""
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
    if missing and partial and table:
        print(f"{exp.name}: not finished yet, left out of the aggregate: {', '.join(missing)}")
    elif missing:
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
    # rliable 1.2's StratifiedBootstrap draws its indices from numpy's global generator, not
    # from random_state: seeded here too, so the same result files give the same intervals
    state = np.random.get_state()
    np.random.seed(0)
    try:
        with warnings.catch_warnings():  # arch 7 deprecates the RandomState that rliable passes
            warnings.simplefilter("ignore", FutureWarning)
            return library.get_interval_estimates(scores, func, reps=reps,
                                                  random_state=np.random.RandomState(0))  # fmt: skip
    finally:
        np.random.set_state(state)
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


# ---------------------------------------------------------------------------- aggregation
def aggregate(exp, recipe, budget, seeds, runs: Path, results: Path, figures: Path,
              partial: bool = False) -> str:  # fmt: skip
    table = collect(exp, seeds, runs, results, partial)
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


def aggregate_table1(recipe, budget, seeds, results: Path, figures: Path,
                     partial: bool = False) -> str:  # fmt: skip
    """Table 1 as Markdown: mean ± sd over seeds, the 95% bootstrap CI of the mean over seeds
    and tasks, the paper's value; the long table as ``table1.csv``. With ``partial`` (some
    agents or seeds still running), the finished runs only, the missing ones named below."""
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
    if missing and not (partial and rows):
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
             "[95% stratified bootstrap CI], the paper's value in brackets; multitask also the "
             "authors' way (the training episodes' success over the curriculum's last window).",
             "", "| agent | multitask | multitask, the authors' way | 0-shot | adaptation | seeds "
             "| env steps (train / adapt) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for a, rs in rows.items():
        authors = [r["multitask_authors"] for r in rs if "multitask_authors" in r]
        authors_cell = ("not recorded" if len(authors) < len(rs) else f"{np.mean(authors):.2f}"
                        + (f" ± {np.std(authors, ddof=1):.2f}" if len(authors) > 1 else ""))  # fmt: skip
        cells = []
        for i, c in enumerate(cols):
            r = frame[(frame.agent == a) & (frame.column == c)]
            paper = "—" if PAPER[a][i] is None else f"{PAPER[a][i]:.2f}"
            cells.append(f"— ({paper})" if r.empty else
                         f"{r['mean'].iloc[0]:.2f} ± {r['sd'].iloc[0]:.2f} [{r.ci_low.iloc[0]:.2f}, "
                         f"{r.ci_high.iloc[0]:.2f}] ({paper})")  # fmt: skip
        cells.insert(1, authors_cell)
        adapt = f"{rs[0]['adapt']['frames']:,}" if "adapt" in rs[0] else "—"
        lines.append(f"| {a} | {' | '.join(cells)} | {len(rs)} | {rs[0]['train']['frames']:,} / "
                     f"{adapt} |")  # fmt: skip
    notes = [f"{a} {c}: — ({rs[0][f'{c}_why']})" for a, rs in rows.items()
             for c in cols[1:] if rs[0].get(f"{c}_why")]  # fmt: skip
    if missing:
        notes.append(f"Not finished yet: {', '.join(missing)}.")
    path = figures / f"table1_{recipe}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines + ([""] + notes if notes else [])) + "\n")
    print("\n".join(lines))
    print(f"table: {path}; tables: {results}")
    first = "modular" if "modular" in rows else next(iter(rows))
    m = frame[(frame.agent == first)].set_index("column")["mean"]
    return f"table1 ({recipe}, {budget}): {first} " + ", ".join(
        f"{c} {v:.2f}" for c, v in m.items()
    )

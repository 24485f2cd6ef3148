"""Every agent on one world at the same budget of env steps (paper Fig. 3 / Table 1's
multitask column): trains each with ``craft_multitask.py`` (or the maze's), writes
``results/<world>_agents/<agent>_<recipe>.json`` and prints the side-by-side table.

Usage:
    python benchmarks/compare_agents.py --env craft --recipe fast --frames 10000000
        [--agents modular,joint,...] [--table-only] [--readme] [--plot PNG] [overrides ...]

The option-critic trains with ``--oc-curriculum`` (default ``no_length``, the paper's: every
task active from the start). ``--table-only`` prints the table of the result files already there (several calls may each
train some agents, on separate cores: ``--agents modular,joint threads=1``). The last line reads
``<world> agents at <F> env steps: modular <M>, joint <J>, ...``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from craft_multitask import main as train_one  # noqa: E402

ORDER = ("modular", "independent", "joint", "option_critic", "q_automaton")
PAPER = {"modular": 0.89, "independent": 0.44, "joint": 0.49, "option_critic": 0.47}  # Table 1
ROOT = Path(__file__).resolve().parents[1]


def table(env: str, recipe: str, results: Path) -> str:
    """The Markdown table of the agents' result files (mean, per task, budget, time)."""
    rows = {}
    for agent in ORDER:
        f = results / f"{agent}_{recipe}.json"
        if f.is_file():
            rows[agent] = json.loads(f.read_text())
    if not rows:
        raise SystemExit(f"no result files for recipe {recipe!r} in {results}")
    tasks = list(next(iter(rows.values()))["per_task"])
    head = ["agent", "mean", "best periodic", "env steps", "episodes", "minutes", *tasks]
    if env == "craft":
        head.insert(2, "paper")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for agent, r in rows.items():
        best = r.get("best") or {}
        cells = [agent, f"{r['mean']:.2f}",
                 f"{best['completion']:.2f} ({best['frames']:,})" if best else "-",
                 f"{r['frames']:,}", f"{r['episodes']:,}", f"{r['minutes']:.1f}",
                 *(f"{r['per_task'][t]:.2f}" for t in tasks)]  # fmt: skip
        if env == "craft":
            cells.insert(2, f"{PAPER[agent]:.2f}" if agent in PAPER else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(env: str, recipe: str, results: Path, path: Path) -> Path:
    """Mean completion of every agent against env steps (its periodic evaluations and the
    final one), as a PNG (paper Fig. 3a/b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for agent in ORDER:
        f = results / f"{agent}_{recipe}.json"
        if not f.is_file():
            continue
        r = json.loads(f.read_text())
        pts = [(h["frames"], h["completion"]) for h in r["history"] if "frames" in h]
        if not pts:
            continue
        xs, ys = zip(*sorted(pts))
        (line,) = ax.plot(xs, ys, label=f"{agent} ({r['mean']:.2f})")
        best = r.get("best")
        if agent == "q_automaton" and best:  # the paper reports its best iteration
            ax.plot([best["frames"]], [best["completion"]], "*", ms=12, color=line.get_color())
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean completion (fresh worlds)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{env} world, recipe {recipe}: every agent at one env-step budget (one seed)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_readme(env: str, recipe: str, results: Path, readme: Path = ROOT / "README.md") -> None:
    """Replaces the README's block between ``<!-- agents:<env>:<recipe> -->`` and
    ``<!-- /agents:<env>:<recipe> -->`` with the table without its per-task columns."""
    start, end = f"<!-- agents:{env}:{recipe} -->", f"<!-- /agents:{env}:{recipe} -->"
    text = readme.read_text()
    if start not in text or end not in text:
        raise SystemExit(f"{readme} has no {start} ... {end} block")
    full = table(env, recipe, results).splitlines()
    keep = 7 if env == "craft" else 6  # the columns before the per-task ones
    short = ["|" + "|".join(line.split("|")[1 : keep + 1]) + "|" for line in full]
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    readme.write_text(head + start + "\n" + "\n".join(short) + "\n" + end + tail)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="craft", choices=("craft", "maze"))
    p.add_argument("--recipe", default="fast")
    p.add_argument("--frames", type=int, default=10_000_000, help="env steps per agent")
    p.add_argument("--minutes", type=float, default=120.0, help="time cap per agent")
    p.add_argument("--agents", default=",".join(ORDER))
    p.add_argument("--results", default=None, help="default: results/<env>_agents")
    p.add_argument(
        "--oc-curriculum",
        default="no_length",
        help="the option-critic's curriculum group (the paper's: no_length)",
    )
    p.add_argument("--table-only", action="store_true")
    p.add_argument("--readme", action="store_true", help="also write the table into the README")
    p.add_argument("--plot", default=None, help="also plot the curves to this PNG")
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    results = Path(args.results or ROOT / "results" / f"{args.env}_agents")
    agents = [a for a in args.agents.split(",") if a]
    unknown = [a for a in agents if a not in ORDER]
    if unknown:
        raise SystemExit(f"unknown agent(s) {unknown}; valid: {list(ORDER)}")
    if not args.table_only:
        for agent in agents:
            # the periodic evaluation must not stop a run early: the budget is the env steps
            train_one(
                ["--agent", agent, "--recipe", args.recipe, "--frames", str(args.frames),
                 "--minutes", str(args.minutes), "--target", "2", "--results", str(results),
                 "--out", f"outputs/compare_{args.env}",
                 *([f"curriculum={args.oc_curriculum}"] if agent == "option_critic" else []),
                 *args.overrides],
                env=args.env,
            )  # fmt: skip
    print(table(args.env, args.recipe, results))
    if args.readme:
        write_readme(args.env, args.recipe, results)
    if args.plot:
        print(f"figure: {plot(args.env, args.recipe, results, Path(args.plot))}")
    rows = {a: json.loads((results / f"{a}_{args.recipe}.json").read_text())
            for a in ORDER if (results / f"{a}_{args.recipe}.json").is_file()}  # fmt: skip
    budget = {r["frames"] for r in rows.values()}
    print(f"{args.env} agents at {'/'.join(f'{b:,}' for b in sorted(budget))} env steps: "
          + ", ".join(f"{a} {r['mean']:.2f}" for a, r in rows.items()))  # fmt: skip


if __name__ == "__main__":
    main()

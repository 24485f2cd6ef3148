"""The figures of ``benchmarks/experiments.py``: an experiment's mean completion per arm over
training with its 95% bootstrap band and the paper's values, and Fig. 4c's per-task completion
with the curriculum's l_max, each saved as PNG and SVG."""

from __future__ import annotations

from pathlib import Path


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


def millions(values) -> str:
    """``values`` in millions to one decimal, as one figure or a range where they differ."""
    lo, hi = min(values) / 1e6, max(values) / 1e6
    return f"{lo:.1f}M" if f"{lo:.1f}" == f"{hi:.1f}" else f"{lo:.1f}-{hi:.1f}M"


def budget_text(table) -> str:
    """What the runs took, for a figure's title: env steps and episodes per run."""
    runs = [r for rs in table.values() for r in rs]
    if not runs:
        return "no runs"
    return (f"{millions([r['frames'] for r in runs])} env steps, "
            f"{millions([r['episodes'] for r in runs])} episodes per run")  # fmt: skip


REWARDS = {"goal": "rewarded at the goal", "sketch_end": "rewarded at the final STOP"}


def reward_notes(table) -> dict[str, str]:
    """Per arm, what its runs are rewarded for (``env.reward_on``), where the arms of one
    figure are not all rewarded alike (the faithful option-critic, which has no STOP, is
    rewarded at the goal; the sketch agents at the final STOP); else nothing."""
    rewards = {arm: sorted({str(r.get("config", {}).get("env", {}).get("reward_on"))
                            for r in runs}) for arm, runs in table.items()}  # fmt: skip
    if len({x for v in rewards.values() for x in v}) <= 1:
        return {}
    return {arm: " or ".join(REWARDS.get(x, f"reward_on={x}") for x in v)
            for arm, v in rewards.items()}  # fmt: skip


def plot_curves(exp, recipe, budget, curves, table, path: Path) -> list[Path]:
    """Mean completion per arm with its 95% bootstrap band; the paper's values dashed; the Q
    automaton's best evaluation of each seed starred (the paper plots its best iteration);
    each arm's reward in its legend entry where the arms are not rewarded alike."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    notes = reward_notes(table)
    for i, (arm, spec) in enumerate(exp.arms.items()):  # an arm keeps its colour ...
        if arm not in table:  # ... when another has not finished (experiments.py --arms)
            continue
        c, color = curves[curves.arm == arm], f"C{i}"
        n = len(table[arm])
        ax.plot(c[exp.x], c["mean"], "-", marker="o" if len(c) == 1 else None, color=color,
                label=f"{spec.label} ({n} seed{'s' * (n > 1)}"
                      f"{'; ' + notes[arm] if arm in notes else ''})")  # fmt: skip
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
    ax.set_title(f"{exp.title}, recipe {recipe}: mean, 95% bootstrap CI\n{budget} budget: "
                 f"{budget_text(table)}", fontsize=9)  # fmt: skip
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
    ax.set_title(f"{exp.title}, recipe {recipe}, mean of {n} seed{'s' * (n > 1)}\n{budget} "
                 f"budget: {budget_text(table)}", fontsize=9)  # fmt: skip
    ax.grid(alpha=0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left", bbox_to_anchor=(1.08, 1))
    out = _save(fig, path)
    plt.close(fig)
    return out

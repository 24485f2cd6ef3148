"""The 4-minute crafting runs (``results/craft_4min/``) on one figure: each run's periodic
evaluations against its wall-clock minutes, grouped by the code and settings that ran it
(its result file's ``commit`` and command), the learner-speed issue's bar (0.89 within 4
minutes) dashed. Saved as PNG and SVG.

Usage:
    python benchmarks/craft_4min_figure.py [--results results/craft_4min]
        [--out benchmarks/figures/craft_4min]

Prints one line per group: its runs' final completions and env steps per second.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment_figures import _pyplot, _save  # noqa: E402  (the experiments' PNG + SVG saving)

ROOT = Path(__file__).resolve().parents[1]
BAR, MINUTES = 0.89, 4.0


def load(folder: Path) -> dict[str, list[dict]]:
    """The result files of ``folder`` grouped by their name without the seed
    (``<name>_seed<k>.json``), labelled by the command's settings and the commits that ran
    them, in file-name order."""
    files = sorted(folder.glob("*.json"))
    if not files:
        raise SystemExit(f"craft_4min_figure.py: no result files in {str(folder)!r}")
    groups: dict[str, list[dict]] = {}
    for f in files:
        r = json.loads(f.read_text())
        missing = [k for k in ("history", "mean", "fps", "minutes", "command") if k not in r]
        if missing:
            raise SystemExit(
                f"craft_4min_figure.py: {f}: no {', '.join(missing)} (not a run's result file)"
            )
        groups.setdefault(re.sub(r"_seed\d+$", "", f.stem), []).append(r)
    labelled = {}
    for name, runs in groups.items():
        settings = re.sub(r"--seed \d+ ?", "", runs[0]["command"].split("--target 0.90")[-1])
        commits = "/".join(dict.fromkeys(r.get("commit", "?") for r in runs))
        label = f"{settings.strip() or 'the recipe as it is'} ({commits})"
        if label in labelled:  # the same code and settings measured again: name the sitting
            label = f"{label[:-1]}, {name.rsplit('_', 1)[-1]})"
        labelled[label] = runs
    return labelled


def plot(groups: dict[str, list[dict]], out: Path) -> list[Path]:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, runs) in enumerate(groups.items()):
        finals = ", ".join(f"{r['mean']:.3f}" for r in runs)
        for j, r in enumerate(runs):
            h = [e for e in r["history"] if "minutes" in e]  # the last: the final evaluation
            ax.plot([e["minutes"] for e in h], [e["completion"] for e in h], color=colors[i % 10],
                    ls=("-", "--", "-.")[i // 10 % 3],  # past ten groups the colours repeat
                    lw=1.2, alpha=0.85, label=f"{label} (final {finals})" if j == 0 else None)  # fmt: skip
            ax.plot([r["minutes"]], [r["mean"]], "o", color=colors[i % 10], ms=5)
    ax.axhline(BAR, ls="--", lw=1, color="black", label=f"the bar: {BAR} within {MINUTES:g} min")
    ax.axvline(MINUTES, ls=":", lw=1, color="black")
    ax.set(xlabel="wall-clock minutes (training, periodic evaluations included)",
           ylabel="mean task completion (fresh worlds)", ylim=(0, 1), xlim=(0, MINUTES * 1.05),
           title="crafting world, improved recipe, 4-minute runs (dots: final 500-episode evaluations)")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    paths = _save(fig, out)
    plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> dict[str, list[dict]]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results", type=Path, default=ROOT / "results" / "craft_4min")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "figures" / "craft_4min")
    args = p.parse_args(argv)
    groups = load(args.results)
    for label, runs in groups.items():
        finals = ", ".join(f"{r['mean']:.3f}" for r in runs)
        print(f"{label}: final {finals} (mean "
              f"{statistics.mean(r['mean'] for r in runs):.3f}), "
              f"{min(r['fps'] for r in runs):,.0f}-{max(r['fps'] for r in runs):,.0f} env steps/s")  # fmt: skip
    print("figure:", ", ".join(str(p) for p in plot(groups, args.out)))
    return groups


if __name__ == "__main__":
    main()

"""The README's table of the paper's artefacts over seeds, generated from ``results/``.

Every results folder an experiment driver wrote (``results/<experiment>_<recipe>/`` with its
``manifest.json`` and ``final.csv``) gives one line per arm: its final completion (mean over
seeds and tasks with the 95% stratified-bootstrap interval, from ``final.csv``), the seeds that
have finished out of those the manifest asks for, the env steps, episodes and resumed calls
per run, and the figure. The lines replace the README's block between ``<!-- experiments -->`` and
``<!-- /experiments -->``. A block ``<!-- table1:<recipe> -->`` ... ``<!-- /table1:<recipe> -->``
gets the Table 1 that ``experiments.py table1 --recipe <recipe>`` aggregated from its result
files (``benchmarks/figures/table1_<recipe>.md``).

Usage:
    python benchmarks/readme_results.py [--results results] [--readme README.md] [--check]

``--check`` writes nothing and exits with status 1 if the README's block differs from what the
result files give (``tests/benchmarks/test_readme_results.py`` runs it on the committed files).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from experiment_figures import millions  # noqa: E402

START, END = "<!-- experiments -->", "<!-- /experiments -->"
HEADER = [
    "| artefact | recipe | arm | seeds done | final completion, mean [95% CI] | paper | "
    "env steps per run | episodes per run | calls per run | figure |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def _span(values: list[int]) -> str:
    return str(values[0]) if len(values) == 1 else f"{values[0]}-{values[-1]}"


def _link(path: Path, base: Path) -> str:
    if not path.is_file():
        return "—"
    try:
        return f"[png]({path.resolve().relative_to(base.resolve()).as_posix()})"
    except ValueError:  # a figure outside the README's folder
        return f"[png]({path.resolve().as_posix()})"


def lines(results: Path, figures: Path, base: Path = ROOT) -> list[str]:
    """The table's rows: one per arm of every results folder with a ``final.csv``; figure links
    relative to ``base`` (the README's folder)."""
    rows = []
    for folder in sorted(p for p in results.iterdir() if (p / "manifest.json").is_file()):
        final = folder / "final.csv"
        if not final.is_file():
            continue
        manifest = json.loads((folder / "manifest.json").read_text())
        recipe, seeds = manifest["recipe"], manifest["seeds"]
        fig = _link(figures / f"{manifest['artefact']}_{recipe}.png", base)
        with final.open() as f:
            for r in csv.DictReader(f):
                runs = [
                    json.loads(p.read_text()) for p in sorted(folder.glob(f"{r['arm']}_seed*.json"))
                ]
                frames = [float(run["frames"]) for run in runs] or [float(r["frames"])]
                episodes = [float(run["episodes"]) for run in runs] or [float(r["episodes"])]
                done = sorted(int(run["seed"]) for run in runs)
                calls = sorted({int(run.get("calls", 1)) for run in runs}) or [1]
                paper = f"{float(r['paper']):.2f}" if r.get("paper") not in (None, "") else "—"
                rows.append(
                    f"| {manifest['artefact']} | {recipe} | {r['label']} | "
                    f"{len(done)} of {len(seeds)} ({', '.join(map(str, done))}) | "
                    f"{float(r['mean']):.3f} [{float(r['mean_low']):.3f}, "
                    f"{float(r['mean_high']):.3f}] | {paper} | {millions(frames)} | "
                    f"{millions(episodes)} | {_span(calls)} | {fig} |"
                )
    return rows


def block(results: Path, figures: Path, base: Path = ROOT) -> str:
    body = lines(results, figures, base)
    if not body:
        return "No experiment has a finished run yet."
    return "\n".join(HEADER + body)


def replace_block(text: str, new: str, readme: Path, start: str = START, end: str = END) -> str:
    if start not in text or end not in text:
        raise SystemExit(f"{readme} has no {start} ... {end} block")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + start + "\n" + new + "\n" + end + tail


def table1_blocks(text: str, figures: Path, readme: Path) -> str:
    """``text`` with each ``<!-- table1:<recipe> -->`` block holding ``table1_<recipe>.md``."""
    for recipe in re.findall(r"<!-- table1:([\w-]+) -->", text):
        table = figures / f"table1_{recipe}.md"
        body = table.read_text().strip() if table.is_file() else "No run has finished yet."
        text = replace_block(text, body, readme, f"<!-- table1:{recipe} -->",
                             f"<!-- /table1:{recipe} -->")  # fmt: skip
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results", default=str(ROOT / "results"))
    p.add_argument("--figures", default=str(ROOT / "benchmarks" / "figures"))
    p.add_argument("--readme", default=str(ROOT / "README.md"))
    p.add_argument("--check", action="store_true", help="compare only; exit 1 if it differs")
    args = p.parse_args(argv)
    readme = Path(args.readme)
    text = readme.read_text()
    table = block(Path(args.results), Path(args.figures), readme.parent)
    new = table1_blocks(replace_block(text, table, readme), Path(args.figures), readme)
    if args.check:
        if new != text:
            print(f"{readme}: the experiments or Table 1 blocks are not what {args.results} "
                  "gives; run python benchmarks/readme_results.py")  # fmt: skip
            return 1
        print(f"{readme}: the experiments block matches {args.results}")
        return 0
    readme.write_text(new)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Modular agent on the 10 maze ("light world") route tasks (paper §4.2).

Trains with a Hydra recipe until a target completion or a time budget, then evaluates every
task on at least 500 fresh episodes and prints the per-task table, the episodes used, the
wall-clock and the end-to-end env steps per second (the same driver as ``craft_multitask.py``).

Usage:
    python benchmarks/maze_multitask.py [--recipe faithful|slices|fast] [--minutes 30] [--target 0.9]
        [overrides ...]

The last line reads ``maze multitask [<agent>]: mean completion <M> after <E> episodes in <T> min``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from craft_multitask import main  # noqa: E402

if __name__ == "__main__":
    argv = sys.argv[1:]
    if not any(a.startswith("--target") for a in argv):
        argv = ["--target", "0.9", *argv]
    main(argv, env="maze", doc=__doc__)

"""The cliff world's paths, as data (arXiv 1611.01796, §4.2, Fig. 2b).

A path of square tiles (side ``tile_size``, 3 m by default), raised above an empty void: there
is no floor, so an ant that walks off falls for real. Tile ``(i, j)`` of the tile grid has its
centre at ``(i, j) * tile_size``, its top face at ``z = 0``; the start tile is ``(0, 0)``. A
task's sketch (1-3 of north / east / south / west) gives one straight segment per symbol; at
each reset every segment gets a length drawn uniformly from ``segment_length`` (1..3 tiles by
default), so paths have 2 to 10 tiles. The last tile is the goal.

:func:`load_cliff_rules` reads ``envs/data/cliff.yaml`` (the paper's 24 paths), another file in
its format or a parsed mapping into a frozen :class:`CliffRules`; a sketch whose path could
visit a tile twice, for any segment lengths, is refused.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..rules import check_fields, load_rules

__all__ = ["CliffRules", "CliffTask", "load_cliff_rules", "path_tiles"]

MIN_TILE, MAX_TILE = 0.5, 1000.0  # metres per tile side

MAX_OVERLAP_CHECKS = 1_000_000  # segment-length combinations checked per sketch


@dataclass(frozen=True)
class CliffTask:
    """One cliff task: its name and sketch (direction names, one per path segment)."""

    name: str
    sketch: tuple[str, ...]


@dataclass(frozen=True)
class CliffRules:
    """The cliff world's paths, as data (format: ``envs/data/cliff.yaml``)."""

    directions: Mapping[str, tuple[int, int]]
    tasks: tuple[CliffTask, ...]
    tile_size: float = 3.0
    segment_length: tuple[int, int] = (1, 3)
    source: str = "<dict>"

    @property
    def symbols(self) -> tuple[str, ...]:
        """The sketch vocabulary (direction names), in index order."""
        return tuple(self.directions)

    @property
    def sketches(self) -> dict[str, list[str]]:
        """Task name -> sketch, the default sketch table of the sketch layer."""
        return {t.name: list(t.sketch) for t in self.tasks}

    @property
    def max_sketch_len(self) -> int:
        return max(len(t.sketch) for t in self.tasks)

    @property
    def max_tiles(self) -> int:
        """Tiles of the longest possible path (the start tile plus every segment at max length)."""
        return 1 + self.max_sketch_len * self.segment_length[1]


def path_tiles(steps: Sequence[tuple[int, int]], lengths: Sequence[int]) -> list[tuple[int, int]]:
    """Tile coordinates of a path: the start tile, then ``lengths[k]`` tiles along ``steps[k]``."""
    x, y = 0, 0
    tiles = [(0, 0)]
    for (dx, dy), n in zip(steps, lengths):
        for _ in range(n):
            x, y = x + dx, y + dy
            tiles.append((x, y))
    return tiles


def _overlapping_lengths(
    steps: Sequence[tuple[int, int]], lo: int, hi: int
) -> tuple[int, ...] | None:
    """Segment lengths in ``lo..hi`` for which the path visits a tile twice, or ``None``."""
    for lengths in itertools.product(range(lo, hi + 1), repeat=len(steps)):
        tiles = path_tiles(steps, lengths)
        if len(set(tiles)) != len(tiles):
            return lengths
    return None


def _parse_rules(data: Any, source: str) -> CliffRules:
    data = check_fields(data, source, ("directions", "tasks"), ("tile_size", "segment_length"))
    dirs_in = data["directions"]
    if not isinstance(dirs_in, Mapping) or not dirs_in:
        raise ValueError(f"{source}: directions must map a name to a unit step [dx, dy]")
    directions: dict[str, tuple[int, int]] = {}
    for name, step in dirs_in.items():
        ok = isinstance(step, (list, tuple)) and len(step) == 2
        ints = all(isinstance(v, int) and not isinstance(v, bool) for v in step) if ok else False
        ok = ok and ints and abs(step[0]) + abs(step[1]) == 1
        if not ok:
            raise ValueError(
                f"{source}: direction {name!r} has step {step!r}; expected a unit grid step, one "
                "of [0, 1], [1, 0], [0, -1], [-1, 0]"
            )
        directions[str(name)] = (int(step[0]), int(step[1]))
    if len(set(directions.values())) != len(directions):
        raise ValueError(f"{source}: two directions share a step: {directions}")
    tile_size = data.get("tile_size", 3.0)
    if (
        isinstance(tile_size, bool)
        or not isinstance(tile_size, (int, float))
        or not MIN_TILE <= tile_size <= MAX_TILE
    ):
        raise ValueError(
            f"{source}: tile_size={tile_size!r} must be a number of metres in "
            f"{MIN_TILE}..{MAX_TILE} (the ant spans about 1 m)"
        )
    seg = data.get("segment_length", [1, 3])
    if not (
        isinstance(seg, (list, tuple))
        and len(seg) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in seg)
        and 1 <= seg[0] <= seg[1]
    ):
        raise ValueError(
            f"{source}: segment_length={seg!r}; expected [min, max] tiles with 1 <= min <= max"
        )
    lo, hi = int(seg[0]), int(seg[1])
    tasks_in = data["tasks"]
    if not isinstance(tasks_in, (list, tuple)) or not tasks_in:
        raise ValueError(f"{source}: tasks must be a non-empty list of {{name, sketch}}")
    tasks = []
    for t in tasks_in:
        if not isinstance(t, Mapping) or not {"name", "sketch"} <= set(t):
            raise ValueError(f"{source}: task {t!r}: expected {{name, sketch: [direction, ...]}}")
        name, sketch = str(t["name"]), t["sketch"]
        if not isinstance(sketch, (list, tuple)) or not sketch:
            raise ValueError(
                f"{source}: task {name!r}: the sketch must be a non-empty list of directions, "
                f"got {sketch!r}"
            )
        for s in sketch:
            if not isinstance(s, str) or s not in directions:  # a list would be unhashable
                raise ValueError(
                    f"{source}: unknown direction {s!r} in the sketch of task {name!r}; "
                    f"directions: {list(directions)}"
                )
        steps = [directions[s] for s in sketch]
        if (hi - lo + 1) ** len(steps) > MAX_OVERLAP_CHECKS:
            raise ValueError(
                f"{source}: task {name!r}: {len(steps)} segments of {lo}..{hi} tiles are too many "
                "to check for self-overlap; use fewer segments or a narrower segment_length"
            )
        bad = _overlapping_lengths(steps, lo, hi)
        if bad is not None:
            raise ValueError(
                f"{source}: task {name!r}: the path {list(sketch)} overlaps itself (e.g. with "
                f"segment lengths {list(bad)}); a path must never revisit a tile"
            )
        tasks.append(CliffTask(name, tuple(str(s) for s in sketch)))
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{source}: duplicate task name(s) {dup}")
    return CliffRules(directions, tuple(tasks), float(tile_size), (lo, hi), source)


def load_cliff_rules(path: str | Path | Mapping[str, Any] | None = None) -> CliffRules:
    """Loads cliff paths from a YAML file (or an already-parsed mapping).

    Args:
        path: a YAML file in the format of ``envs/data/cliff.yaml``; ``None`` loads that file
            (the paper's 24 paths, 3 m tiles, segments of 1-3 tiles).

    Raises:
        FileNotFoundError: no such file.
        ValueError: naming the offending entry, for YAML syntax errors (file and line), unknown
            top-level fields, unknown direction symbols, paths that can
            overlap themselves, malformed directions, tile sizes or segment lengths, empty
            sketches and duplicate task names.

    Examples:
        >>> rules = load_cliff_rules()
        >>> rules.tasks[5]
        CliffTask(name='path 5', sketch=('west', 'north', 'north'))
        >>> load_cliff_rules({"directions": {"north": [0, 1], "south": [0, -1]},
        ...                   "tasks": [{"name": "back", "sketch": ["north", "south"]}]})
        Traceback (most recent call last):
        ...
        ValueError: <dict>: task 'back': the path ['north', 'south'] overlaps itself (e.g. with segment lengths [1, 1]); a path must never revisit a tile
    """
    return load_rules(path, "cliff", "cliff paths", _parse_rules)

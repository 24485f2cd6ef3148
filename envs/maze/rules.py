"""The maze world's geometry, generator parameters and tasks, as data (arXiv 1611.01796, §4.2).

Geometry. Cells ``(x, y)``, ``x`` to the right, ``y`` up (the first line of a text map is the
top). Rooms are 6x6 cells sharing their walls: wall lines lie on every column ``x % 6 == 0`` and
row ``y % 6 == 0``, so a room's inside is 5x5 and the room of a cell is ``(x // 6, y // 6)``
(a door on the left or lower wall of a room belongs to that room). A board of ``rx x ry`` rooms
is ``(6 rx + 1) x (6 ry + 1)`` cells. A task is a route of room moves ``L`` (x - 1), ``R``
(x + 1), ``U`` (y + 1), ``D`` (y - 1) from the start room; its goal predicate is "the agent is in
the goal room", the room where the route ends.

:func:`load_maze_rules` reads ``envs/data/maze.yaml`` (or another file in its format, or a
parsed mapping) into a frozen :class:`MazeRules`: the sketch symbols, the symbol of each room
move, the tasks (routes, optionally with their own sketches) and the generator's parameters
(``p_locked``, ``widen``, ``key_offset``, see ``world.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ..rules import as_list, check_fields, load_rules

__all__ = ["MazeRules", "MazeTask", "load_maze_rules"]

ROOM = 6  # room pitch: wall lines on every 6th row and column (paper §4.2)
MAX_WIDEN = 4  # rooms added on each side of a route's bounding box, at most
MID = ROOM // 2  # a room's centre and its wall midpoints are MID cells from its walls
N_ACTIONS = 5
USE = 4
NOOP = 5  # internal action of rows the sketch layer holds still
MOVES = ((0, -1), (0, 1), (-1, 0), (1, 0), (0, 0), (0, 0))  # down, up, left, right, use, noop
LETTERS = {"L": (-1, 0), "R": (1, 0), "U": (0, 1), "D": (0, -1)}
N_GROUPS, N_SIDES = 3, 4  # sensor groups: locked doors, open doors, keys
SENSOR_RANGE = 10.0  # a sensor reads max(0, 10 - distance) / 10
OBS_DTYPES = (torch.float32, torch.float64, torch.float16, torch.bfloat16)
EBAG_MIN = 1 << 14  # sensor lookups from which the sensors sum with embedding_bag


# ---------------------------------------------------------------------------- rules
@dataclass(frozen=True)
class MazeTask:
    """One maze task: its name, route of room moves and sketch (symbol names)."""

    name: str
    route: str
    sketch: tuple[str, ...]

    @property
    def rooms(self) -> tuple[tuple[int, int], ...]:
        """The rooms of the route as offsets from the start room, the start room first."""
        return _route_rooms(self.route)


@dataclass(frozen=True)
class MazeRules:
    """The maze world's generator parameters and tasks, as data (format: ``envs/data/maze.yaml``)."""

    symbols: tuple[str, ...]
    moves: Mapping[str, str]
    tasks: tuple[MazeTask, ...]
    p_locked: float = 0.5
    widen: int = 1
    key_offset: tuple[int, int] = (-1, 2)
    source: str = "<dict>"

    @property
    def sketches(self) -> dict[str, list[str]]:
        """Task name -> sketch, the default sketch table of the sketch layer."""
        return {t.name: list(t.sketch) for t in self.tasks}

    @property
    def task_names(self) -> list[str]:
        return [t.name for t in self.tasks]

    def board_rooms(self) -> tuple[int, int]:
        """``(rx, ry)``: the widest and the highest board the generator can draw."""
        boxes = [_box(t.rooms) for t in self.tasks]
        return (
            max(x1 - x0 + 1 for x0, x1, _, _ in boxes) + 2 * self.widen,
            max(y1 - y0 + 1 for _, _, y0, y1 in boxes) + 2 * self.widen,
        )

    def extra_tries(self) -> int:
        """The most extra-door tries of any generated board (``min(rx, ry)``, 0 if one is 1)."""
        tries = 0
        for t in self.tasks:
            x0, x1, y0, y1 = _box(t.rooms)
            m = min(x1 - x0 + 1, y1 - y0 + 1) + 2 * self.widen
            tries = max(tries, m if m > 1 else 0)
        return tries


def _box(rooms: Sequence[tuple[int, int]]) -> tuple[int, int, int, int]:
    xs, ys = [r[0] for r in rooms], [r[1] for r in rooms]
    return min(xs), max(xs), min(ys), max(ys)


def _route_rooms(route: Any, where: str = "route") -> tuple[tuple[int, int], ...]:
    """Rooms visited by ``route`` (offsets from the start room); raises on a malformed route."""
    if not isinstance(route, str) or not route:
        raise ValueError(
            f"{where}: route {route!r} must be a non-empty string of room moves L, R, U, D"
        )
    x = y = 0
    rooms = [(0, 0)]
    for i, c in enumerate(route):
        if c not in LETTERS:
            raise ValueError(
                f"{where}: route {route!r} has {c!r} at position {i + 1}; expected only the "
                "letters L, R, U, D"
            )
        x, y = x + LETTERS[c][0], y + LETTERS[c][1]
        if (x, y) in rooms:
            raise ValueError(
                f"{where}: route {route!r} revisits room {(x, y)} (relative to the start room) "
                f"at move {i + 1}; a route must visit distinct rooms"
            )
        rooms.append((x, y))
    return tuple(rooms)


def _parse_rules(data: Any, source: str) -> MazeRules:
    data = check_fields(
        data, source, ("symbols", "moves", "tasks"), ("p_locked", "widen", "key_offset")
    )
    symbols = tuple(str(s) for s in as_list(data["symbols"], "symbols", source))
    if not symbols or len(set(symbols)) != len(symbols):
        raise ValueError(f"{source}: expected distinct symbols, got {list(symbols)}")
    moves_in = data["moves"]
    if not isinstance(moves_in, Mapping):
        raise ValueError(f"{source}: moves must map each letter L, R, U, D to a symbol")
    moves = {}
    for letter, sym in moves_in.items():
        if letter not in LETTERS:
            raise ValueError(f"{source}: moves has the letter {letter!r}; expected only L, R, U, D")
        if sym not in symbols:
            raise ValueError(
                f"{source}: unknown symbol {sym!r} for the move {letter!r}; symbols: {list(symbols)}"
            )
        moves[letter] = str(sym)
    if set(moves) != set(LETTERS):
        raise ValueError(
            f"{source}: moves lacks the letter(s) {sorted(set(LETTERS) - set(moves))}; "
            "expected a symbol for each of L, R, U, D"
        )
    p_locked = data.get("p_locked", 0.5)
    if (
        isinstance(p_locked, bool)
        or not isinstance(p_locked, (int, float))
        or not 0.0 <= float(p_locked) <= 1.0
    ):
        raise ValueError(f"{source}: p_locked={p_locked!r} must be a probability in [0, 1]")
    widen = data.get("widen", 1)
    if not isinstance(widen, int) or isinstance(widen, bool) or not 0 <= widen <= MAX_WIDEN:
        raise ValueError(
            f"{source}: widen={widen!r} must be a number of rooms in 0..{MAX_WIDEN} (the board "
            "and the generator's tables grow with its fourth power)"
        )
    key_offset = data.get("key_offset", [-1, 2])
    if not (
        isinstance(key_offset, (list, tuple))
        and len(key_offset) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in key_offset)
        and -(MID - 1) <= key_offset[0] <= key_offset[1] <= MID - 1
    ):
        raise ValueError(
            f"{source}: key_offset={key_offset!r} must be [lo, hi] with {-(MID - 1)} <= lo <= hi "
            f"<= {MID - 1} (keys lie inside their room)"
        )
    tasks = []
    for entry in as_list(data["tasks"], "tasks", source):
        if isinstance(entry, str):
            entry = {"route": entry}
        if not isinstance(entry, Mapping) or "route" not in entry:
            raise ValueError(
                f"{source}: task {entry!r}: expected a route string or {{name, route}}"
            )
        route = entry["route"]
        name = str(entry.get("name", route))
        _route_rooms(route, f"{source}: task {name!r}")
        if "sketch" in entry:
            sketch = tuple(str(s) for s in as_list(entry["sketch"], f"sketch of {name!r}", source))
            if not sketch:
                raise ValueError(f"{source}: task {name!r} has an empty sketch")
        else:
            sketch = tuple(moves[c] for c in route)
        for s in sketch:
            if s not in symbols:
                raise ValueError(
                    f"{source}: unknown symbol {s!r} in the sketch of task {name!r}; "
                    f"symbols: {list(symbols)}"
                )
        tasks.append(MazeTask(name, route, sketch))
    names = [t.name for t in tasks]
    if not tasks or len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{source}: expected distinct task names, got {names} (repeated: {dup})")
    return MazeRules(
        symbols=symbols, moves=moves, tasks=tuple(tasks), p_locked=float(p_locked),
        widen=widen, key_offset=(key_offset[0], key_offset[1]), source=source,
    )  # fmt: skip


def load_maze_rules(path: str | Path | Mapping[str, Any] | None = None) -> MazeRules:
    """Loads maze generator parameters and tasks from a YAML file (or a parsed mapping).

    Args:
        path: a YAML file in the format of ``envs/data/maze.yaml``; ``None`` loads that file
            (the paper's 10 routes LL ... LUR).

    Raises:
        FileNotFoundError: no such file.
        ValueError: naming the offending entry and what was expected, for YAML syntax errors
            (file and line), unknown top-level fields, routes with letters
            other than L, R, U, D, routes that revisit a room, unknown symbols, duplicate task
            names and malformed parameters.

    Examples:
        >>> rules = load_maze_rules()
        >>> rules.tasks[5]
        MazeTask(name='URU', route='URU', sketch=('up', 'right', 'up'))
        >>> rules.board_rooms()
        (5, 5)
    """
    return load_rules(path, "maze", "maze rules", _parse_rules)

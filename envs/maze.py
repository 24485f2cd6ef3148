"""Maze world, the "light world" (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2; SPEC §4).

One module, one world: its rules as data (:class:`MazeRules`, loaded from a YAML file), its
batched board generator, its step function and its sensors. Rows of one batch hold boards of
different sizes, all padded to the largest board the task table can produce; nothing loops over
rows in Python.

Geometry. Cells ``(x, y)``, ``x`` to the right, ``y`` up (the first line of a text map is the
top). Rooms are 6x6 cells sharing their walls: wall lines lie on every column ``x % 6 == 0`` and
row ``y % 6 == 0``, so a room's inside is 5x5 and the room of a cell is ``(x // 6, y // 6)``
(a door on the left or lower wall of a room belongs to that room). A board of ``rx x ry`` rooms
is ``(6 rx + 1) x (6 ry + 1)`` cells. A task is a route of room moves ``L`` (x - 1), ``R``
(x + 1), ``U`` (y + 1), ``D`` (y - 1) from the start room; its goal predicate is "the agent is in
the goal room", the room where the route ends.

Actions (as in the crafting world): 0 down (y - 1), 1 up (y + 1), 2 left (x - 1), 3 right
(x + 1), 4 use (picks up the key the agent stands on, which unlocks that key's door). Walls and
locked doors block a move; open doors do not.

Observation ``"observation"`` (12 = 3 x 4 sensors): ``[0:4]`` locked doors, ``[4:8]`` open
doors, ``[8:12]`` keys, each as (left, right, down, up). A door counts if it lies on the boundary
of the agent's room, a key if it lies inside it; each adds ``max(0, 10 - d) / 10`` (``d`` the
euclidean distance to the agent) to every side it lies on: object ``x <= `` agent ``x`` is left,
``x >=`` right, ``y <=`` down, ``y >=`` up (an object level with the agent counts on both sides).
The agent only ever stands inside a room or on an open door, so SPEC's "a wall line reads 0"
never applies.

Board generator (SPEC §4, *orig*): the bounding box of the route's rooms widened by
``0..widen`` rooms per side; each route door opened at the wall midpoint between consecutive
rooms, locked with probability ``p_locked`` with its key in the room before it (room centre plus
an offset in ``key_offset`` per axis); then ``min(rx, ry)`` tries (none on a board one room
wide or high) of an extra door between a random room and its right or lower (y - 1) neighbour,
skipped where that door exists, locked like the others. A cell holds at most one key: a key
drawn onto a cell that already holds one replaces it, and the earlier door stays open (as in the
authors' code). The agent starts at the centre of the start room.

Text maps (:func:`parse_maze_map`, :meth:`MazeEnv.render_text`): ``6 ry + 1`` lines of
``6 rx + 1`` glyphs, the first line is the top row (``y = 6 ry``):

- on wall lines: ``#`` wall, ``/`` open door, ``A``-``Z`` locked door;
- inside rooms: ``.`` floor, ``a``-``z`` the key of the locked door of the same letter (each
  letter once), ``@`` the agent, ``&`` the agent standing on a key (the key of the one locked
  door whose letter has no key on the map), ``*`` a floor cell marking the goal room (optional;
  without it the goal room is where the task's route leads from the agent's room).

Doors lie on wall lines, never on a wall corner or on the board's outer wall.

Layout arrays (the reset input ``"layout"`` and :meth:`MazeEnv.layout`), per row: ``rooms``
(2,) board size in rooms; ``agent_pos`` (2,); ``goal_room`` (2,), ``(-1, -1)`` = from the task's
route; ``doors`` (D, 2) door cells, ``(-1, -1)`` for unused slots; ``keys`` (D, 2) the key of door
slot ``j`` (a locked door), ``(-1, -1)`` where door ``j`` is open.
"""

from __future__ import annotations

import importlib.resources
import string
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
import yaml
from tensordict import TensorDict, TensorDictBase
from torchrl.data import TensorSpec, Unbounded

from .base import TaskWorld

__all__ = ["MazeEnv", "MazeRules", "MazeTask", "load_maze_rules", "parse_maze_map"]

ROOM = 6  # room pitch: wall lines on every 6th row and column (SPEC §4)
MID = ROOM // 2  # a room's centre and its wall midpoints are MID cells from its walls
N_ACTIONS = 5
USE = 4
NOOP = 5  # internal action of rows the sketch layer holds still
MOVES = ((0, -1), (0, 1), (-1, 0), (1, 0), (0, 0), (0, 0))  # down, up, left, right, use, noop
LETTERS = {"L": (-1, 0), "R": (1, 0), "U": (0, 1), "D": (0, -1)}
N_GROUPS, N_SIDES = 3, 4  # sensor groups: locked doors, open doors, keys
SENSOR_RANGE = 10.0  # a sensor reads max(0, 10 - distance) / 10
OBS_DTYPES = (torch.float32, torch.float64, torch.float16, torch.bfloat16)
EBAG_MIN = 1 << 14  # sensor lookups from which embedding_bag beats a gather and a sum

# text-map glyphs
WALL, FLOOR, OPEN_DOOR, AGENT, AGENT_ON_KEY, GOAL = "#", ".", "/", "@", "&", "*"
LOCKED_DOORS, KEYS = string.ascii_uppercase, string.ascii_lowercase

# render kinds, chosen for their envs.render palette colours
R_WALL, R_LOCKED, R_VOID, R_OPEN, R_KEY, R_KINDS = 0, 1, 5, 7, 9, 10


def default_rules_path() -> Path:
    """Path of the packaged rules file holding SPEC §4's tasks."""
    return Path(str(importlib.resources.files("torchrl_sketch.envs") / "data" / "maze.yaml"))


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


def _as_list(value: Any, what: str, source: str) -> list:
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{source}: {what} must be a list, got {value!r}")
    return list(value)


def _parse_rules(data: Mapping[str, Any], source: str) -> MazeRules:
    if not isinstance(data, Mapping):
        raise ValueError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    missing = [k for k in ("symbols", "moves", "tasks") if k not in data]
    if missing:
        raise ValueError(f"{source}: missing field(s) {missing}")
    symbols = tuple(str(s) for s in _as_list(data["symbols"], "symbols", source))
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
    if not isinstance(p_locked, (int, float)) or not 0.0 <= float(p_locked) <= 1.0:
        raise ValueError(f"{source}: p_locked={p_locked!r} must be a probability in [0, 1]")
    widen = data.get("widen", 1)
    if not isinstance(widen, int) or isinstance(widen, bool) or widen < 0:
        raise ValueError(f"{source}: widen={widen!r} must be a number of rooms >= 0")
    key_offset = data.get("key_offset", [-1, 2])
    if not (
        isinstance(key_offset, (list, tuple))
        and len(key_offset) == 2
        and all(isinstance(v, int) for v in key_offset)
        and -(MID - 1) <= key_offset[0] <= key_offset[1] <= MID - 1
    ):
        raise ValueError(
            f"{source}: key_offset={key_offset!r} must be [lo, hi] with {-(MID - 1)} <= lo <= hi "
            f"<= {MID - 1} (keys lie inside their room)"
        )
    tasks = []
    for entry in _as_list(data["tasks"], "tasks", source):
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
            sketch = tuple(str(s) for s in _as_list(entry["sketch"], f"sketch of {name!r}", source))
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
            (SPEC §4: the paper's 10 routes LL ... LUR).

    Raises:
        ValueError: naming the offending entry and what was expected, for routes with letters
            other than L, R, U, D, routes that revisit a room, unknown symbols, duplicate task
            names and malformed parameters.

    Examples:
        >>> rules = load_maze_rules()
        >>> rules.tasks[5]
        MazeTask(name='URU', route='URU', sketch=('up', 'right', 'up'))
        >>> rules.board_rooms()
        (5, 5)
    """
    if isinstance(path, Mapping):
        return _parse_rules(path, "<dict>")
    path = default_rules_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"maze rules file {str(path)!r} does not exist")
    with open(path) as f:
        data = yaml.safe_load(f)
    return _parse_rules(data, str(path))


# ---------------------------------------------------------------------------- layouts
def _first(mask: torch.Tensor) -> tuple[int, ...]:
    return tuple(int(v) for v in mask.nonzero()[0])


def _check_layout(
    rooms: torch.Tensor,
    pos: torch.Tensor,
    goal: torch.Tensor,
    doors: torch.Tensor,
    keys: torch.Tensor,
    max_rooms: tuple[int, int] | None,
    label: Callable[[int], str] = lambda i: f"layout {i}",
) -> None:
    """Validates batched layout arrays (long, on the CPU); raises naming the row and cell."""
    n = rooms.shape[0]
    if not (
        rooms.shape == (n, 2)
        and pos.shape == (n, 2)
        and goal.shape == (n, 2)
        and doors.dim() == 3
        and doors.shape[0] == n
        and doors.shape[2] == 2
        and keys.shape == doors.shape
    ):
        raise ValueError(
            "layout arrays must be rooms (n, 2), agent_pos (n, 2), goal_room (n, 2), doors "
            f"(n, D, 2), keys (n, D, 2); got {tuple(rooms.shape)}, {tuple(pos.shape)}, "
            f"{tuple(goal.shape)}, {tuple(doors.shape)}, {tuple(keys.shape)}"
        )
    hi = torch.tensor(max_rooms if max_rooms is not None else [2**30] * 2)
    bad = ((rooms < 1) | (rooms > hi)).any(1)
    if bad.any():
        (i,) = _first(bad)
        raise ValueError(
            f"{label(i)}: a board of {rooms[i].tolist()} rooms does not fit; expected 1..{int(hi[0])} "
            f"x 1..{int(hi[1])} rooms (MazeEnv(max_rooms=...) sets the padding)"
        )
    far = ROOM * rooms  # the board's right and top wall lines
    on_wall = (doors % ROOM == 0).sum(-1)  # 0: inside a room, 1: on a wall, 2: a wall corner
    present = (doors >= 0).all(-1)
    bad = ~present & (doors != -1).any(-1)
    if bad.any():
        i, j = _first(bad)
        raise ValueError(
            f"{label(i)}: door {j} at {doors[i, j].tolist()}: use (-1, -1) for no door"
        )
    in_board = present & (doors <= far[:, None]).all(-1)
    for mask, what in (
        (present & ~in_board, "lies off the board"),
        (in_board & (on_wall == 0), f"is not on a wall: doors lie on wall lines (x or y a multiple of {ROOM})"),
        (in_board & (on_wall == 2), "is on a wall corner"),
        (
            in_board & ((doors == 0) | (doors == far[:, None])).any(-1),
            "is on the board's outer wall (it would lead off the board)",
        ),
    ):  # fmt: skip
        if mask.any():
            i, j = _first(mask)
            raise ValueError(f"{label(i)}: door at {tuple(doors[i, j].tolist())} {what}")
    same = (doors[:, :, None] == doors[:, None, :]).all(-1) & present[:, :, None]
    same &= torch.ones(same.shape[1:], dtype=torch.bool).triu(1)
    if same.any():
        i, j, _ = _first(same)
        raise ValueError(f"{label(i)}: two doors at {tuple(doors[i, j].tolist())}")
    has_key = (keys >= 0).all(-1)
    bad = ~has_key & (keys != -1).any(-1)
    if bad.any():
        i, j = _first(bad)
        raise ValueError(f"{label(i)}: key {j} at {keys[i, j].tolist()}: use (-1, -1) for no key")
    bad = has_key & ~present
    if bad.any():
        i, j = _first(bad)
        raise ValueError(f"{label(i)}: key {j} at {tuple(keys[i, j].tolist())} has no door {j}")
    inside = (keys % ROOM != 0).all(-1) & (keys < far[:, None]).all(-1)
    bad = has_key & ~inside
    if bad.any():
        i, j = _first(bad)
        raise ValueError(
            f"{label(i)}: key at {tuple(keys[i, j].tolist())} is outside the rooms; keys lie "
            "inside a room of the board"
        )
    same = (keys[:, :, None] == keys[:, None, :]).all(-1) & has_key[:, :, None]
    same &= torch.ones(same.shape[1:], dtype=torch.bool).triu(1)
    if same.any():
        i, j, _ = _first(same)
        raise ValueError(
            f"{label(i)}: two keys at {tuple(keys[i, j].tolist())}; a cell holds at most one key"
        )
    agent_in = ((pos > 0) & (pos < far)).all(1)
    if not agent_in.all():
        (i,) = _first(~agent_in)
        raise ValueError(
            f"{label(i)}: the agent at {tuple(pos[i].tolist())} is not inside the board"
        )
    at_door = (doors == pos[:, None]).all(-1) & present
    bad = (pos % ROOM == 0).any(1) & ~at_door.any(1)
    if bad.any():
        (i,) = _first(bad)
        raise ValueError(f"{label(i)}: the agent at {tuple(pos[i].tolist())} stands in a wall")
    bad = (at_door & has_key).any(1)
    if bad.any():
        (i,) = _first(bad)
        raise ValueError(
            f"{label(i)}: the agent at {tuple(pos[i].tolist())} stands in a locked door"
        )
    set_goal = (goal >= 0).all(1)
    bad = ~set_goal & (goal != -1).any(1) | set_goal & (goal >= rooms).any(1)
    if bad.any():
        (i,) = _first(bad)
        raise ValueError(
            f"{label(i)}: goal room {tuple(goal[i].tolist())} is not a room of the "
            f"{rooms[i].tolist()}-room board (or (-1, -1) for the task's route)"
        )


def parse_maze_map(
    text: str, rules: MazeRules | None = None, task: str | int | None = None
) -> dict[str, torch.Tensor]:
    """Parses a text map (format in the module docstring) into layout arrays.

    Args:
        text: ``6 ry + 1`` lines of ``6 rx + 1`` glyphs, the first line on top.
        rules: the task table for ``task`` (default rules if ``None``).
        task: without a goal marker ``*``, the task (name or index) whose route, from the
            agent's room, gives the goal room; ``None`` leaves ``goal_room = (-1, -1)``, which a
            reset resolves with the row's task.

    Returns:
        ``{"rooms": (2,), "agent_pos": (2,), "goal_room": (2,), "doors": (d, 2), "keys": (d, 2)}``
        (long), doors in reading order (top line first), ``keys[j] = (-1, -1)`` for an open door.

    Raises:
        ValueError: wrong sizes, unknown glyphs, doors not on walls (or on corners or the outer
            wall), walls or keys outside their places, no agent or two agents, locked doors and
            keys that do not pair up, a goal room off the board.

    Examples:
        >>> text = '''
        ... #############
        ... #.....#.....#
        ... #.....#.....#
        ... #..@..A..*..#
        ... #....a#.....#
        ... #.....#.....#
        ... #############'''
        >>> m = parse_maze_map(text)
        >>> m["rooms"].tolist(), m["agent_pos"].tolist(), m["goal_room"].tolist()
        ([2, 1], [3, 3], [1, 0])
        >>> m["doors"].tolist(), m["keys"].tolist()
        ([[6, 3]], [[5, 2]])
    """
    lines = [ln.rstrip() for ln in text.strip("\n").split("\n")]
    h, w = len(lines), len(lines[0])
    if (
        h < ROOM + 1
        or w < ROOM + 1
        or (h - 1) % ROOM
        or (w - 1) % ROOM
        or any(len(ln) != w for ln in lines)
    ):
        raise ValueError(
            f"text map must be {ROOM} ry + 1 lines of {ROOM} rx + 1 glyphs each (rooms of "
            f"{ROOM}x{ROOM} cells sharing walls, e.g. 7, 13, 19 ...), got {h} lines of lengths "
            f"{[len(ln) for ln in lines]}"
        )
    rooms = ((w - 1) // ROOM, (h - 1) // ROOM)
    doors: list[tuple[int, int]] = []
    door_letter: dict[str, int] = {}
    key_at: dict[str, tuple[int, int]] = {}
    agents, goals = [], []
    for row, line in enumerate(lines):
        y = h - 1 - row
        for x, ch in enumerate(line):
            where = f"({x}, {y}) (line {row + 1}, column {x + 1})"
            wall_line = x % ROOM == 0 or y % ROOM == 0
            if ch in WALL + OPEN_DOOR + LOCKED_DOORS:
                if not wall_line:
                    what = "wall '#'" if ch == WALL else f"door {ch!r}"
                    raise ValueError(
                        f"{what} at {where} is not on a wall line: walls and doors lie on the "
                        f"lines where x or y is a multiple of {ROOM}, rooms are open floors"
                    )
                if ch == WALL:
                    continue
                if ch in LOCKED_DOORS:
                    if ch in door_letter:
                        raise ValueError(f"locked door {ch!r} appears twice (again at {where})")
                    door_letter[ch] = len(doors)
                doors.append((x, y))
            elif ch in FLOOR + AGENT + AGENT_ON_KEY + GOAL + KEYS:
                if wall_line:
                    what = {FLOOR: "floor '.'", AGENT: "the agent", AGENT_ON_KEY: "the agent"}
                    what = what.get(ch, "the goal marker" if ch == GOAL else f"key {ch!r}")
                    raise ValueError(
                        f"{what} at {where} is outside the rooms (on a wall line); expected "
                        f"'{WALL}', '{OPEN_DOOR}' or a locked door A-Z there"
                    )
                if ch in AGENT + AGENT_ON_KEY:
                    agents.append((x, y, ch))
                elif ch == GOAL:
                    goals.append((x, y))
                elif ch in KEYS:
                    if ch in key_at:
                        raise ValueError(f"key {ch!r} appears twice (again at {where})")
                    key_at[ch] = (x, y)
            else:
                raise ValueError(
                    f"unknown glyph {ch!r} at {where}; expected one of "
                    f"'{WALL}{FLOOR}{OPEN_DOOR}{AGENT}{AGENT_ON_KEY}{GOAL}', A-Z (a locked door) "
                    "or a-z (its key)"
                )
    if len(agents) != 1:
        where = [(x, y) for x, y, _ in agents]
        raise ValueError(
            f"text map must hold exactly one agent ('{AGENT}' or '{AGENT_ON_KEY}'), found "
            f"{len(agents)} at {where}"
        )
    ax, ay, glyph = agents[0]
    for k in key_at:
        if k.upper() not in door_letter:
            raise ValueError(f"key {k!r} at {key_at[k]} has no locked door {k.upper()!r}")
    unpaired = [d for d in door_letter if d.lower() not in key_at]
    if glyph == AGENT_ON_KEY:
        if len(unpaired) != 1:
            raise ValueError(
                f"'{AGENT_ON_KEY}' (the agent on a key) needs exactly one locked door without a "
                f"key on the map, found {len(unpaired)}: {unpaired}"
            )
        key_at[unpaired.pop().lower()] = (ax, ay)
    if unpaired:
        raise ValueError(f"locked door {unpaired[0]!r} has no key {unpaired[0].lower()!r}")
    if len(goals) > 1:
        raise ValueError(
            f"text map holds {len(goals)} goal markers '{GOAL}' at {goals}; expected at most one"
        )
    if goals:
        goal = (goals[0][0] // ROOM, goals[0][1] // ROOM)
    elif task is not None:
        rules = load_maze_rules() if rules is None else rules
        index = (
            task
            if isinstance(task, int)
            else rules.task_names.index(task)
            if task in rules.task_names
            else None
        )
        if index is None or not 0 <= index < len(rules.tasks):
            raise ValueError(f"unknown task {task!r}; expected one of {rules.task_names}")
        dx, dy = rules.tasks[index].rooms[-1]
        goal = (ax // ROOM + dx, ay // ROOM + dy)
    else:
        goal = (-1, -1)
    keys = [(-1, -1)] * len(doors)
    for letter, j in door_letter.items():
        keys[j] = key_at[letter.lower()]
    layout = {
        "rooms": torch.tensor(rooms),
        "agent_pos": torch.tensor([ax, ay]),
        "goal_room": torch.tensor(goal),
        "doors": torch.tensor(doors, dtype=torch.long).reshape(-1, 2),
        "keys": torch.tensor(keys, dtype=torch.long).reshape(-1, 2),
    }
    _check_layout(
        *(layout[k][None] for k in ("rooms", "agent_pos", "goal_room", "doors", "keys")),
        max_rooms=None,
        label=lambda i: "text map",
    )
    return layout


# ---------------------------------------------------------------------------- the world
class MazeEnv(TaskWorld):
    """Batched maze world (SPEC §4) as a stateful TorchRL environment.

    Each row is one board running one route task (goal predicate: the agent is in the goal
    room). Stand-alone, the env gives reward 1 and ``terminated`` when the goal holds, and
    ``truncated`` after ``max_steps``; wrap it in :class:`torchrl_sketch.SketchEnv` for the
    sketch-augmented MDP (symbols left, right, up, down).

    Args:
        batch_size: number of boards, ``[n]`` with ``n >= 1``.
        rules: a :class:`MazeRules`, a path to a rules YAML file, or ``None`` for SPEC's tasks.
        device: device of every state tensor.
        max_steps: stand-alone time limit.
        seed: seed of the generator; same seed, same episodes.
        obs_dtype: dtype of ``"observation"`` (float32, float64, float16 or bfloat16).
        max_rooms: ``(rx, ry)`` padding of every board; default (and minimum): the largest
            board the generator draws for these tasks. Raise it for larger explicit layouts.
        max_doors: door slots per board; default (and minimum): the most doors the generator
            opens. Raise it for explicit layouts with more doors.

    Reset input (optional): ``"_reset"`` (partial reset, only those rows change), ``"task"``
    (long ``(n,)``, the task of each resetting row) and ``"layout"`` (layout arrays, see the
    module docstring; :meth:`layouts_from_maps` builds them from text maps): resetting rows start
    from those arrays.

    State (per row): ``pos`` the agent's cell id ``x * stride + y``; ``codes`` ``(2 D,)`` one
    code per door slot (``cell`` locked, ``G + cell`` open) and per key slot (``2 G + cell``),
    unused slots ``ZERO``; ``goal_room`` the goal room id ``gx * ry_max + gy``; ``rooms`` the board
    size in rooms. The codes index the sensor table directly, see :meth:`_build_tables`.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = MazeEnv(batch_size=[8], seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(5, break_when_any_done=False)
        >>> td["next", "observation"].shape
        torch.Size([8, 5, 12])
    """

    _state_names = ("task", "steps", "pos", "codes", "goal", "rooms")
    _state_attrs = {"goal": "goal_room"}  # the checkpoint key stays "goal"

    def __init__(
        self,
        batch_size: int | Sequence[int] | torch.Size = (1,),
        rules: MazeRules | str | Path | None = None,
        device: torch.device | str | None = None,
        max_steps: int = 100,
        seed: int | None = None,
        obs_dtype: torch.dtype = torch.float32,
        max_rooms: Sequence[int] | None = None,
        max_doors: int | None = None,
    ) -> None:
        if obs_dtype not in OBS_DTYPES:
            raise ValueError(
                f"obs_dtype={obs_dtype} unsupported; expected float32, float64, float16 or "
                "bfloat16 (the sensors are fractional)"
            )
        self.obs_dtype = obs_dtype
        self.rules = rules if isinstance(rules, MazeRules) else load_maze_rules(rules)
        r = self.rules
        super().__init__(
            task_names=r.task_names, n_actions=N_ACTIONS, batch_size=batch_size, device=device,
            max_steps=max_steps, seed=seed,
        )  # fmt: skip
        self.symbols = list(r.symbols)
        need = r.board_rooms()
        if max_rooms is None:
            max_rooms = need
        max_rooms = tuple(int(v) for v in max_rooms)
        if len(max_rooms) != 2 or max_rooms[0] < need[0] or max_rooms[1] < need[1]:
            raise ValueError(
                f"max_rooms={max_rooms} is too small: the generator draws boards of up to {need} rooms"
            )
        self.max_rooms = max_rooms
        self.route_len = max(len(t.route) for t in r.tasks)
        self.max_tries = r.extra_tries()
        need_doors = self.route_len + self.max_tries
        self.max_doors = need_doors if max_doors is None else int(max_doors)
        if self.max_doors < need_doors:
            raise ValueError(
                f"max_doors={max_doors} is too small: the generator opens up to {need_doors} doors"
            )
        self.obs_dim = N_GROUPS * N_SIDES
        self._build_tables()
        B, D, dev = self.num_envs, self.max_doors, self.device
        self.pos = torch.full((B,), self._cell(1, 1), dtype=torch.long, device=dev)
        self.codes = torch.full((B, 2 * D), self.ZERO, dtype=torch.long, device=dev)
        self.goal_room = torch.zeros(B, dtype=torch.long, device=dev)
        self.rooms = torch.ones(B, 2, dtype=torch.long, device=dev)
        self._make_specs()

    # ------------------------------------------------------------------ tables
    def _cell(self, x, y):
        """Cell id of ``(x, y)`` (ints or tensors)."""
        return x * self.stride + y

    def _build_tables(self) -> None:
        """Precomputes the geometry and the sensor table.

        Cell ids are ``x * stride + y`` with ``stride = height + 8``: the 8 spare ids per column
        are never cells, one of them is the code ``ZERO`` of unused slots. Sensors: a slot's
        reading depends on its group ``g`` (locked door, open door, key), on the agent's place in
        its room ``(lx, ly) = (ax % 6, ay % 6)`` and on the object's cell relative to the agent's
        room corner, ``(ox, oy)``, and is non-zero only for ``ox, oy`` in ``0..6``. With
        ``code = g * G + cell`` and ``rowoff[a] = (lx * 6 + ly) * NR + R0 - corner(a)``,
        ``code + rowoff[agent]`` indexes ``tab[g, lx, ly, R0 + ox * stride + oy]``, which holds
        the row of the sensor values ``feat`` (``(N_GROUPS * 169 + 1, 12)``, the last row zero).
        The stride keeps ``ox * stride + oy`` unambiguous for every object and for ``ZERO``.
        """
        RX, RY = self.max_rooms
        W, H = ROOM * RX + 1, ROOM * RY + 1
        S = H + 8
        self.width, self.height, self.stride = W, H, S
        n_ids = W * S
        ids = torch.arange(n_ids)
        x, y = ids // S, ids % S
        real = y < H
        self._floor = (real & (x % ROOM != 0) & (y % ROOM != 0)).to(self.device)
        self._room = ((x // ROOM) * RY + (y // ROOM)).to(self.device)
        nxt = []
        for dx, dy in MOVES:
            nx, ny = (x + dx).clamp(0, W - 1), (y + dy).clamp(0, H - 1)
            nxt.append(torch.where(real, self._cell(nx, ny), ids))
        self._next = torch.stack(nxt, 1).flatten().to(self.device)  # [id * 6 + action]
        # sensors
        self.ZERO = H + 7  # cell (0, H + 7): never within 6 of a room corner
        # relative ids ox * S + oy, for ox in -(W-1)..W-1 and oy in -(H-1)..H+7 (ZERO)
        R0 = (W - 1) * S + H - 1
        NR = 2 * (W - 1) * S + 2 * H + 7
        self.G = G = ROOM * ROOM * NR
        corner = self._cell(x // ROOM * ROOM, y // ROOM * ROOM)
        local = (x % ROOM) * ROOM + (y % ROOM)
        self._rowoff = (local * NR + R0 - corner).to(self.device)
        n_off = (2 * ROOM + 1) ** 2
        self._zero_row = N_GROUPS * n_off
        tab = torch.full((N_GROUPS * G,), self._zero_row, dtype=torch.int32)
        feat = torch.zeros(self._zero_row + 1, N_GROUPS * N_SIDES, dtype=torch.float64)
        box = torch.arange(ROOM + 1)
        ox, oy = box[:, None].expand(-1, ROOM + 1), box[None, :].expand(ROOM + 1, -1)
        door_ok = (ox % ROOM == 0) | (oy % ROOM == 0)  # on the room's boundary
        key_ok = (ox % ROOM != 0) & (oy % ROOM != 0)  # inside the room
        for g, ok in enumerate((door_ok, door_ok, key_ok)):
            for lx in range(ROOM):
                for ly in range(ROOM):
                    dx, dy = ox - lx, oy - ly
                    row = g * n_off + (dx + ROOM) * (2 * ROOM + 1) + (dy + ROOM)
                    at = g * G + (lx * ROOM + ly) * NR + R0 + ox * S + oy
                    tab[at[ok]] = row[ok].int()
        d = torch.arange(-ROOM, ROOM + 1, dtype=torch.float64)
        dx, dy = d[:, None].expand(-1, 2 * ROOM + 1), d[None, :].expand(2 * ROOM + 1, -1)
        strength = (SENSOR_RANGE - (dx**2 + dy**2).sqrt()).clamp(min=0) / SENSOR_RANGE
        sides = torch.stack([dx <= 0, dx >= 0, dy <= 0, dy >= 0], -1)  # left, right, down, up
        block = (strength[..., None] * sides).reshape(n_off, N_SIDES)
        for g in range(N_GROUPS):
            feat[g * n_off : (g + 1) * n_off, g * N_SIDES : (g + 1) * N_SIDES] = block
        self._tab = tab.to(self.device)
        feat_dtype = torch.float64 if self.obs_dtype == torch.float64 else torch.float32
        self._feat = feat.to(feat_dtype).to(self.device)
        self._build_generator_tables()

    def _build_generator_tables(self) -> None:
        """Tables of the board generator, one row per (task, widening) "combo".

        A board is fixed by its task and the widening of its four sides except for the random
        parts: which extra doors, the key offsets and the locks. Per combo: ``_combo`` holds the
        agent's start cell, the goal room id, the board size, the number of extra-door tries and
        of extra-door candidates; ``_combo_doors``/``_combo_keys`` the route's door cells and the
        centre cells of the rooms before them (-1 past the route's end); ``_cand_doors`` /
        ``_cand_keys`` every extra-door candidate (a room with a right and a lower neighbour,
        times the two directions), so that one uniform pick among them draws the room's x, its y
        and the direction independently and uniformly, as SPEC §4 does.
        """
        r, S, RY = self.rules, self.stride, self.max_rooms[1]
        w1 = r.widen + 1
        combos, doors, keys, cands = [], [], [], []
        for t in r.tasks:
            rooms = t.rooms
            bx0, bx1, by0, by1 = _box(rooms)
            for k in range(w1**4):
                wl, wr, wd, wu = k // w1**3, k // w1**2 % w1, k // w1 % w1, k % w1
                x0, y0 = bx0 - wl, by0 - wd
                rx, ry = bx1 + wr - x0 + 1, by1 + wu - y0 + 1
                route = [(x - x0, y - y0) for x, y in rooms]
                centre = [ROOM * x * S + MID * S + ROOM * y + MID for x, y in route]
                door = [
                    c + MID * ((b[0] - a[0]) * S + (b[1] - a[1]))
                    for c, a, b in zip(centre, route, route[1:])
                ]
                pad = [-1] * (self.route_len - len(door))
                doors.append(door + pad)
                keys.append(centre[:-1] + pad)
                cand = [
                    (c + step, c)
                    for px in range(rx - 1)
                    for py in range(1, ry)
                    for c in [ROOM * px * S + MID * S + ROOM * py + MID]
                    for step in (MID * S, -MID)  # to the right, to the lower neighbour
                ]
                cands.append(cand)
                tries = min(rx, ry) if rx > 1 and ry > 1 else 0
                gx, gy = route[-1]
                combos.append([centre[0], gx * RY + gy, rx, ry, tries, len(cand)])
        m = max(1, max(len(c) for c in cands))
        cands = [c + [(-1, -1)] * (m - len(c)) for c in cands]
        dev = self.device
        self._combos_per_task, self._n_cand = w1**4, m
        self._combo = torch.tensor(combos, dtype=torch.long, device=dev)
        self._combo_doors = torch.tensor(doors, dtype=torch.long, device=dev)
        self._combo_keys = torch.tensor(keys, dtype=torch.long, device=dev)
        cand = torch.tensor(cands, dtype=torch.long).reshape(-1, 2)
        self._cand_doors, self._cand_keys = cand[:, 0].to(dev), cand[:, 1].to(dev)
        lo, hi = r.key_offset
        k = hi - lo + 1
        off = torch.arange(k * k)
        self._key_off = ((lo + off // k) * S + lo + off % k).to(dev)  # uniform lo..hi per axis
        n = self.route_len + self.max_tries
        self._later = torch.ones(n, n, dtype=torch.bool, device=dev).triu(1)
        self._task_end = torch.tensor([t.rooms[-1] for t in r.tasks], dtype=torch.long)

    # ------------------------------------------------------------------ TaskWorld hooks
    def world_observation_specs(self) -> dict[str, TensorSpec]:
        return {
            "observation": Unbounded(
                shape=(*self.batch_size, self.obs_dim), dtype=self.obs_dtype, device=self.device
            )
        }

    def observe(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        pos, codes = self.pos, self.codes
        if rows is not None:
            pos, codes = pos[rows], codes[rows]
        at = self._tab.take(codes + self._rowoff.take(pos)[:, None])
        if at.numel() >= EBAG_MIN:
            obs = F.embedding_bag(at, self._feat, mode="sum")
        else:  # embedding_bag splits even a few rows over threads, slow on a busy machine
            # (the sum here may differ from embedding_bag's in the last bit)
            obs = self._feat.index_select(0, at.view(-1)).view(*at.shape, -1).sum(1)
        return {"observation": obs if obs.dtype == self.obs_dtype else obs.to(self.obs_dtype)}

    def goal(self) -> torch.Tensor:
        return self._room.take(self.pos) == self.goal_room

    def advance(self, action: torch.Tensor, active: torch.Tensor | None = None) -> None:
        if active is not None:
            action = torch.where(active, action, NOOP)
        D, G = self.max_doors, self.G
        nxt = self._next.take(self.pos * len(MOVES) + action)
        doors, keys = self.codes[:, :D], self.codes[:, D:]
        through = (doors == (nxt + G)[:, None]).any(1)  # an open door
        self.pos = torch.where(self._floor.take(nxt) | through, nxt, self.pos)
        # USE on a key: the key leaves the board, its door (same slot) opens
        target = torch.where(action == USE, self.pos + 2 * G, -1)
        hit = keys == target[:, None]
        if hit.any():  # rare: skip the (B, D) writes on most steps
            keys.masked_fill_(hit, self.ZERO)
            doors.add_(hit * G)

    def reset_rows(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None = None
    ) -> None:
        if tensordict is not None and "layout" in tensordict.keys():
            self._load_layout(rows, task, tensordict.get("layout"))
            return
        n, dev = rows.numel(), self.device
        L, T, D, G, Z = self.route_len, self.max_tries, self.max_doors, self.G, self.ZERO
        u = torch.rand(n, 1 + T + 2 * (L + T), generator=self.rng, device=dev)
        # the board: the route's bounding box widened by 0..widen rooms on each side
        K = self._combos_per_task
        combo = task * K + (u[:, 0] * K).long()
        start, goal, rx, ry, tries, n_cand = self._combo[combo].unbind(1)
        # route doors (at the wall midpoints), then extra doors: uniform picks among the board's
        # candidates, skipped where that door exists
        pick = combo[:, None] * self._n_cand + (u[:, 1 : 1 + T] * n_cand[:, None]).long()
        doors = torch.cat([self._combo_doors[combo], self._cand_doors.take(pick)], 1)
        keys = torch.cat([self._combo_keys[combo], self._cand_keys.take(pick)], 1)
        tried = torch.cat(
            [doors[:, :L] >= 0, torch.arange(T, device=dev) < tries[:, None]], 1
        )  # fmt: skip
        earlier = (doors[:, :, None] == doors[:, None, :]) & tried[:, None, :] & self._later.T
        valid = tried & ~earlier.any(2)
        # locks, and keys at their room's centre plus an offset: a key drawn onto a cell that
        # holds an earlier key replaces it, and that earlier door stays open
        at = 1 + T
        keys = keys + self._key_off.take((u[:, at : at + L + T] * self._key_off.numel()).long())
        locked = (u[:, at + L + T :] < self.rules.p_locked) & valid
        replaced = (keys[:, :, None] == keys[:, None, :]) & locked[:, None, :] & self._later
        locked &= ~replaced.any(2)
        pad = torch.full((n, D - L - T), Z, dtype=torch.long, device=dev)
        door_codes = torch.where(valid, torch.where(locked, doors, doors + G), Z)
        key_codes = torch.where(locked, keys + 2 * G, Z)
        self.codes[rows] = torch.cat([door_codes, pad, key_codes, pad], 1)
        self.pos[rows] = start
        self.goal_room[rows] = goal
        self.rooms[rows] = torch.stack([rx, ry], 1)

    def _load_layout(self, rows: torch.Tensor, task: torch.Tensor, layout: TensorDictBase) -> None:
        def get(key: str) -> torch.Tensor:
            if key not in layout.keys():
                raise ValueError(
                    f"layout lacks {key!r}; expected rooms, agent_pos, goal_room, doors, keys"
                )
            return layout.get(key).to(self.device).long()[rows].cpu()

        rooms, pos, goal, doors, keys = (
            get(k) for k in ("rooms", "agent_pos", "goal_room", "doors", "keys")
        )
        if doors.dim() == 3 and doors.shape[1] > self.max_doors:
            raise ValueError(
                f"layout has {doors.shape[1]} door slots, more than max_doors={self.max_doors} "
                "(MazeEnv(max_doors=...) sets it)"
            )
        _check_layout(rooms, pos, goal, doors, keys, self.max_rooms)
        task = task.cpu()
        derive = (goal < 0).all(1)
        goal = torch.where(derive[:, None], pos // ROOM + self._task_end[task], goal)
        bad = derive & ((goal < 0) | (goal >= rooms)).any(1)
        if bad.any():
            (i,) = _first(bad)
            t = self.rules.tasks[int(task[i])]
            raise ValueError(
                f"layout {int(rows[i])}: the route {t.route!r} of task {t.name!r} leads from the "
                f"agent's room {tuple((pos[i] // ROOM).tolist())} to room {tuple(goal[i].tolist())}, "
                f"off the {rooms[i].tolist()}-room board"
            )
        n, D, G = rows.numel(), self.max_doors, self.G
        present, has_key = (doors >= 0).all(-1), (keys >= 0).all(-1)
        cell_d, cell_k = (
            self._cell(doors[..., 0], doors[..., 1]),
            self._cell(keys[..., 0], keys[..., 1]),
        )
        codes = torch.full((n, 2 * D), self.ZERO, dtype=torch.long)
        d = doors.shape[1]
        codes[:, :d] = torch.where(present, torch.where(has_key, cell_d, cell_d + G), self.ZERO)
        codes[:, D : D + d] = torch.where(has_key, cell_k + 2 * G, self.ZERO)
        dev = self.device
        self.pos[rows] = self._cell(pos[:, 0], pos[:, 1]).to(dev)
        self.codes[rows] = codes.to(dev)
        self.goal_room[rows] = (goal[:, 0] * self.max_rooms[1] + goal[:, 1]).to(dev)
        self.rooms[rows] = rooms.to(dev)

    # ------------------------------------------------------------------ layouts & rendering
    def layout(self) -> TensorDict:
        """The current state of every row as layout arrays (the format the reset input takes)."""
        D, G, S, Z = self.max_doors, self.G, self.stride, self.ZERO
        door, key = self.codes[:, :D], self.codes[:, D:]
        door_cell = torch.where(door >= G, door - G, door)
        key_cell = key - 2 * G

        def xy(cell: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
            out = torch.stack([cell // S, cell % S], -1)
            return torch.where(present[..., None], out, -1)

        RY = self.max_rooms[1]
        return TensorDict(
            {
                "rooms": self.rooms.clone(),
                "agent_pos": xy(self.pos, torch.ones_like(self.pos, dtype=torch.bool)),
                "goal_room": torch.stack([self.goal_room // RY, self.goal_room % RY], -1),
                "doors": xy(door_cell, door != Z),
                "keys": xy(key_cell, key != Z),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def layouts_from_maps(self, maps: Sequence[str] | str) -> TensorDict:
        """Layout arrays for every row from text maps (one map, or one per row).

        Maps without a goal marker get ``goal_room = (-1, -1)``: the reset takes the goal room
        from the row's task.

        Examples:
            >>> env = MazeEnv(batch_size=[2])
            >>> text = "\\n".join(["#" * 13] + ["#.....#.....#"] * 2 + ["#..@../..*..#"]
            ...                   + ["#.....#.....#"] * 2 + ["#" * 13])
            >>> td = env.reset(TensorDict({"layout": env.layouts_from_maps(text)}, batch_size=[2]))
            >>> env.layout()["goal_room"].tolist(), td["observation"][0, 4:8].tolist()
            ([[1, 0], [1, 0]], [0.0, 0.699999988079071, 0.699999988079071, 0.699999988079071])
        """
        maps = [maps] * self.num_envs if isinstance(maps, str) else list(maps)
        if len(maps) != self.num_envs:
            raise ValueError(f"got {len(maps)} text maps for {self.num_envs} envs")
        parsed = [parse_maze_map(m, self.rules) for m in maps]
        D = max([self.max_doors] + [p["doors"].shape[0] for p in parsed])

        def pad(a: torch.Tensor) -> torch.Tensor:
            return torch.cat([a, torch.full((D - a.shape[0], 2), -1, dtype=torch.long)])

        return TensorDict(
            {
                **{
                    k: torch.stack([p[k] for p in parsed])
                    for k in ("rooms", "agent_pos", "goal_room")
                },
                "doors": torch.stack([pad(p["doors"]) for p in parsed]),
                "keys": torch.stack([pad(p["keys"]) for p in parsed]),
            },
            batch_size=self.batch_size,
        ).to(self.device)

    def _glyphs(self, index: int) -> tuple[list[list[str]], list[list[int]], tuple[int, int]]:
        """Text-map glyphs ``[x][y]`` of row ``index`` and its render kinds, on its own board."""
        lay = self.layout()[index].cpu()
        rx, ry = lay["rooms"].tolist()
        w, h = ROOM * rx + 1, ROOM * ry + 1
        glyph = [
            [WALL if x % ROOM == 0 or y % ROOM == 0 else FLOOR for y in range(h)] for x in range(w)
        ]
        kind = [[R_WALL if g == WALL else R_KINDS for g in col] for col in glyph]
        letters = iter(LOCKED_DOORS)
        ax, ay = lay["agent_pos"].tolist()
        for (dx, dy), (kx, ky) in zip(lay["doors"].tolist(), lay["keys"].tolist()):
            if dx < 0:
                continue
            if kx < 0:
                glyph[dx][dy], kind[dx][dy] = OPEN_DOOR, R_OPEN
            else:
                letter = next(letters, None)
                if letter is None:
                    raise ValueError(f"row {index} has over 26 locked doors: no text map for it")
                glyph[dx][dy], kind[dx][dy] = letter, R_LOCKED
                glyph[kx][ky], kind[kx][ky] = letter.lower(), R_KEY
        gx, gy = lay["goal_room"].tolist()
        free = [
            (ROOM * gx + MID + i, ROOM * gy + MID + j)
            for i, j in [(0, 0)] + [(i, j) for i in range(-2, 3) for j in range(-2, 3)]
        ]
        mx, my = next(c for c in free if glyph[c[0]][c[1]] == FLOOR and c != (ax, ay))
        glyph[mx][my] = GOAL
        glyph[ax][ay] = AGENT_ON_KEY if glyph[ax][ay] in KEYS else AGENT
        return glyph, kind, (gx, gy)

    def render_text(self, index: int = 0, color: bool = False) -> str:
        """Row ``index`` as a text map (its own board size, first line on top) and a status line.

        The map lines parse back with :func:`parse_maze_map` into the same board.
        """
        from .render import palette, rgb_to_ansi256

        glyph, kind, goal = self._glyphs(index)
        codes = [rgb_to_ansi256(c) for c in palette(R_KINDS).tolist()]

        def paint(g: str, k: int) -> str:
            if not color:
                return g
            if g in AGENT + AGENT_ON_KEY:
                return f"\x1b[1m{g}\x1b[0m"
            if g == GOAL:
                return f"\x1b[1;35m{g}\x1b[0m"
            return f"\x1b[38;5;{codes[k]}m{g}\x1b[0m" if k < R_KINDS else g

        w, h = len(glyph), len(glyph[0])
        lines = [
            "".join(paint(glyph[x][y], kind[x][y]) for x in range(w)) for y in range(h - 1, -1, -1)
        ]
        t = self.rules.tasks[int(self.task[index])]
        room = int(self._room[self.pos[index]])
        RY = self.max_rooms[1]
        lines.append(
            f"task {t.name} (route {t.route}), goal room {goal}, agent in room "
            f"{(room // RY, room % RY)}, step {int(self.steps[index])}"
        )
        return "\n".join(lines)

    def render_rgb(self, cell_px: int = 12) -> torch.Tensor:
        """uint8 frames ``(n, H, W, 3)`` of every row on the padded board.

        Walls slate, locked doors red, open doors green, keys yellow, cells off the row's board
        light grey, the goal room's floor ringed in magenta; the agent is a dark triangle (it
        has no facing; the triangle points up).
        """
        from .render import grid_rgb

        lay = self.layout().cpu()
        B, W, H = self.num_envs, self.width, self.height
        x = torch.arange(W)[None, :, None]
        y = torch.arange(H)[None, None, :]
        rx, ry = lay["rooms"][:, 0, None, None], lay["rooms"][:, 1, None, None]
        on = (x <= ROOM * rx) & (y <= ROOM * ry)
        grid = torch.where((x % ROOM == 0) | (y % ROOM == 0), R_WALL, R_KINDS).expand(B, W, H)
        grid = torch.where(on, grid, R_VOID).clone()
        b = torch.arange(B)[:, None].expand(-1, self.max_doors)
        door, key = lay["doors"], lay["keys"]
        present, locked = door[..., 0] >= 0, key[..., 0] >= 0
        grid[b[present], door[..., 0][present], door[..., 1][present]] = torch.where(
            locked[present], R_LOCKED, R_OPEN
        )
        grid[b[locked], key[..., 0][locked], key[..., 1][locked]] = R_KEY
        gx, gy = lay["goal_room"][:, 0, None, None], lay["goal_room"][:, 1, None, None]
        mark = (x // ROOM == gx) & (y // ROOM == gy) & (x % ROOM != 0) & (y % ROOM != 0)
        return grid_rgb(
            grid, lay["agent_pos"], torch.ones(B, dtype=torch.long), n_kinds=R_KINDS,
            cell_px=cell_px, mark=mark,
        )  # fmt: skip

    def render(self, mode: str = "rgb_array", index: int = 0):
        """``"rgb_array"``: uint8 ``(H, W, 3)`` frame of row ``index``; ``"ansi"``: its text view."""
        if mode == "rgb_array":
            return self.render_rgb()[index]
        if mode == "ansi":
            return self.render_text(index, color=True)
        raise ValueError(f"render mode {mode!r} unknown; expected 'rgb_array' or 'ansi'")

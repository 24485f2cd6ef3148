"""Text maps and layout arrays of the maze world.

Text maps (:func:`parse_maze_map`, ``MazeEnv.render_text``): ``6 ry + 1`` lines of
``6 rx + 1`` glyphs, the first line is the top row (``y = 6 ry``):

- on wall lines: ``#`` wall, ``/`` open door, ``A``-``Z`` locked door;
- inside rooms: ``.`` floor, ``a``-``z`` the key of the locked door of the same letter (each
  letter once), ``@`` the agent, ``&`` the agent standing on a key (the key of the one locked
  door whose letter has no key on the map), ``*`` a floor cell marking the goal room (optional;
  without it the goal room is where the task's route leads from the agent's room).

Doors lie on wall lines, never on a wall corner or on the board's outer wall.

Layout arrays (the reset input ``"layout"`` and ``MazeEnv.layout``), per row: ``rooms``
(2,) board size in rooms; ``agent_pos`` (2,); ``goal_room`` (2,), ``(-1, -1)`` = from the task's
route; ``doors`` (D, 2) door cells, ``(-1, -1)`` for unused slots; ``keys`` (D, 2) the key of door
slot ``j`` (a locked door), ``(-1, -1)`` where door ``j`` is open.
"""

from __future__ import annotations

import string
from collections.abc import Callable

import torch

from .rules import ROOM, MazeRules, load_maze_rules

__all__ = ["parse_maze_map", "check_layout", "first"]

# text-map glyphs
WALL, FLOOR, OPEN_DOOR, AGENT, AGENT_ON_KEY, GOAL = "#", ".", "/", "@", "&", "*"
LOCKED_DOORS, KEYS = string.ascii_uppercase, string.ascii_lowercase


def first(mask: torch.Tensor) -> tuple[int, ...]:
    return tuple(int(v) for v in mask.nonzero()[0])


def check_layout(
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
        (i,) = first(bad)
        raise ValueError(
            f"{label(i)}: a board of {rooms[i].tolist()} rooms does not fit; expected 1..{int(hi[0])} "
            f"x 1..{int(hi[1])} rooms (MazeEnv(max_rooms=...) sets the padding)"
        )
    far = ROOM * rooms  # the board's right and top wall lines
    on_wall = (doors % ROOM == 0).sum(-1)  # 0: inside a room, 1: on a wall, 2: a wall corner
    present = (doors >= 0).all(-1)
    bad = ~present & (doors != -1).any(-1)
    if bad.any():
        i, j = first(bad)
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
            i, j = first(mask)
            raise ValueError(f"{label(i)}: door at {tuple(doors[i, j].tolist())} {what}")
    same = (doors[:, :, None] == doors[:, None, :]).all(-1) & present[:, :, None]
    same &= torch.ones(same.shape[1:], dtype=torch.bool).triu(1)
    if same.any():
        i, j, _ = first(same)
        raise ValueError(f"{label(i)}: two doors at {tuple(doors[i, j].tolist())}")
    has_key = (keys >= 0).all(-1)
    bad = ~has_key & (keys != -1).any(-1)
    if bad.any():
        i, j = first(bad)
        raise ValueError(f"{label(i)}: key {j} at {keys[i, j].tolist()}: use (-1, -1) for no key")
    bad = has_key & ~present
    if bad.any():
        i, j = first(bad)
        raise ValueError(f"{label(i)}: key {j} at {tuple(keys[i, j].tolist())} has no door {j}")
    inside = (keys % ROOM != 0).all(-1) & (keys < far[:, None]).all(-1)
    bad = has_key & ~inside
    if bad.any():
        i, j = first(bad)
        raise ValueError(
            f"{label(i)}: key at {tuple(keys[i, j].tolist())} is outside the rooms; keys lie "
            "inside a room of the board"
        )
    same = (keys[:, :, None] == keys[:, None, :]).all(-1) & has_key[:, :, None]
    same &= torch.ones(same.shape[1:], dtype=torch.bool).triu(1)
    if same.any():
        i, j, _ = first(same)
        raise ValueError(
            f"{label(i)}: two keys at {tuple(keys[i, j].tolist())}; a cell holds at most one key"
        )
    agent_in = ((pos > 0) & (pos < far)).all(1)
    if not agent_in.all():
        (i,) = first(~agent_in)
        raise ValueError(
            f"{label(i)}: the agent at {tuple(pos[i].tolist())} is not inside the board"
        )
    at_door = (doors == pos[:, None]).all(-1) & present
    bad = (pos % ROOM == 0).any(1) & ~at_door.any(1)
    if bad.any():
        (i,) = first(bad)
        raise ValueError(f"{label(i)}: the agent at {tuple(pos[i].tolist())} stands in a wall")
    bad = (at_door & has_key).any(1)
    if bad.any():
        (i,) = first(bad)
        raise ValueError(
            f"{label(i)}: the agent at {tuple(pos[i].tolist())} stands in a locked door"
        )
    set_goal = (goal >= 0).all(1)
    bad = ~set_goal & (goal != -1).any(1) | set_goal & (goal >= rooms).any(1)
    if bad.any():
        (i,) = first(bad)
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
    check_layout(
        *(layout[k][None] for k in ("rooms", "agent_pos", "goal_room", "doors", "keys")),
        max_rooms=None,
        label=lambda i: "text map",
    )
    return layout

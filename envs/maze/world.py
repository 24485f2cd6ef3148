"""Maze world, the "light world" (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2).

:class:`MazeEnv` wires the world's pieces together: its rules and geometry (``rules.py``), text
maps and layout arrays (``maps.py``), lookup tables (``tables.py``) and drawing (``render.py``).
Rows of one batch hold boards of different sizes, all padded to the largest board the task table
can produce; nothing loops over rows in Python.

Actions (as in the crafting world): 0 down (y - 1), 1 up (y + 1), 2 left (x - 1), 3 right
(x + 1), 4 use (picks up the key the agent stands on, which unlocks that key's door). Walls and
locked doors block a move; open doors do not.

Observation ``"observation"`` (12 = 3 x 4 sensors): ``[0:4]`` locked doors, ``[4:8]`` open
doors, ``[8:12]`` keys, each as (left, right, down, up). A door counts if it lies on the boundary
of the agent's room, a key if it lies inside it; each adds ``max(0, 10 - d) / 10`` (``d`` the
euclidean distance to the agent) to every side it lies on: object ``x <= `` agent ``x`` is left,
``x >=`` right, ``y <=`` down, ``y >=`` up (an object level with the agent counts on both sides).
The agent only ever stands inside a room or on an open door, so a wall line's reading of 0
never applies.

Board generator (as in the authors' released code): the bounding box of the route's rooms
widened by ``0..widen`` rooms per side; each route door opened at the wall midpoint between
consecutive rooms, locked with probability ``p_locked`` with its key in the room before it (room
centre plus an offset in ``key_offset`` per axis); then ``min(rx, ry)`` tries (none on a board
one room wide or high) of an extra door between a random room and its right or lower (y - 1)
neighbour, skipped where that door exists, locked like the others. A cell holds at most one key:
a key drawn onto a cell that already holds one replaces it, and the earlier door stays open (as
in the authors' code). The agent starts at the centre of the start room.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from torchrl.data import TensorSpec, Unbounded

from ..base import TaskWorld
from ..grid import GridViews
from . import render as maze_render
from .maps import check_layout, first, parse_maze_map
from .rules import (
    EBAG_MIN,
    MOVES,
    N_ACTIONS,
    N_GROUPS,
    N_SIDES,
    NOOP,
    OBS_DTYPES,
    ROOM,
    USE,
    MazeRules,
    load_maze_rules,
)
from .tables import build_tables

__all__ = ["MazeEnv"]


class MazeEnv(GridViews, TaskWorld):
    """Batched maze world (paper §4.2) as a stateful TorchRL environment.

    Each row is one board running one route task (goal predicate: the agent is in the goal
    room). Stand-alone, the env gives reward 1 and ``terminated`` when the goal holds, and
    ``truncated`` after ``max_steps``; wrap it in :class:`torchrl_sketch.SketchEnv` for the
    sketch-augmented MDP (symbols left, right, up, down).

    Args:
        batch_size: number of boards, ``[n]`` with ``n >= 1``.
        rules: a :class:`MazeRules`, a path to a rules YAML file, or ``None`` for
            ``envs/data/maze.yaml``.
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
    docstring of :mod:`.maps`; :meth:`layouts_from_maps` builds them from text maps): resetting rows start
    from those arrays.

    State (per row): ``pos`` the agent's cell id ``x * stride + y``; ``codes`` ``(2 D,)`` one
    code per door slot (``cell`` locked, ``G + cell`` open) and per key slot (``2 G + cell``),
    unused slots ``ZERO``; ``goal_room`` the goal room id ``gx * ry_max + gy``; ``rooms`` the board
    size in rooms. The codes index the sensor table directly, see :func:`.tables.build_tables`.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = MazeEnv(batch_size=[8], seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(5, break_when_any_done=False)
        >>> td["next", "observation"].shape
        torch.Size([8, 5, 12])
    """

    layout_keys = ("rooms", "agent_pos", "goal_room", "doors", "keys")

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
        build_tables(self)
        B, D, dev = self.num_envs, self.max_doors, self.device
        self.pos = torch.full((B,), self._cell(1, 1), dtype=torch.long, device=dev)
        self.codes = torch.full((B, 2 * D), self.ZERO, dtype=torch.long, device=dev)
        self.goal_room = torch.zeros(B, dtype=torch.long, device=dev)
        self.rooms = torch.ones(B, 2, dtype=torch.long, device=dev)
        self._make_specs()

    # ------------------------------------------------------------------ geometry
    def _cell(self, x, y):
        """Cell id of ``(x, y)`` (ints or tensors)."""
        return x * self.stride + y

    # ------------------------------------------------------------------ the world contract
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
        else:  # a gather and a sum for small batches (docs/experiments_worlds.md)
            obs = self._feat.index_select(0, at.view(-1)).view(*at.shape, self.obs_dim).sum(1)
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
        check_layout(rooms, pos, goal, doors, keys, self.max_rooms)
        task = task.cpu()
        derive = (goal < 0).all(1)
        goal = torch.where(derive[:, None], pos // ROOM + self._task_end[task], goal)
        bad = derive & ((goal < 0) | (goal >= rooms)).any(1)
        if bad.any():
            (i,) = first(bad)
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
        parsed = self._parse_maps(maps, lambda m: parse_maze_map(m, self.rules))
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

    def render_text(self, index: int = 0, color: bool = False) -> str:
        """Row ``index`` as a text map (its own board size, first line on top) and a status line.

        The map lines parse back with :func:`parse_maze_map` into the same board.
        """
        return maze_render.render_text(self, index, color)

    def render_rgb(self, cell_px: int = 12) -> torch.Tensor:
        """uint8 frames ``(n, H, W, 3)`` of every row on the padded board (see :mod:`.render`)."""
        return maze_render.render_rgb(self, cell_px)

"""Crafting world (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2 and appendix).

One module, one world: its rules as data (:class:`CraftRules`, loaded from a YAML file), its
batched scenario generator, its step function and its feature map. Every row of the batch is an
independent 10x10 world; nothing loops over rows in Python.

State (per row): ``grid`` (kind index or ``EMPTY`` per cell id: the 64 interior cells first,
then the border ring, then a dummy off-grid cell), agent cell id, facing (0 down, 1 up,
2 left, 3 right) and inventory counts. :meth:`CraftEnv.layout` gives it as ``[x, y]`` arrays.

Observation ``"observation"`` (float32, 1024 = 500 + 500 + 20 + 4), for kinds ``k`` in the
rules' channel order:

- ``[0, 500)`` local view: index ``(i * 5 + j) * 20 + k``, ``i = dx + 2``, ``j = dy + 2`` for the
  cell ``(ax + dx, ay + dy)``, ``dx, dy`` in ``-2..2``; 1 if that cell holds ``k``;
- ``[500, 1000)`` coarse view: ``500 + (bi * 5 + bj) * 20 + k`` is 1 if some cell ``(cx, cy)``
  with ``bi = (cx - ax + 12) // 5``, ``bj = (cy - ay + 12) // 5`` holds ``k``;
- ``[1000, 1020)`` inventory counts; ``[1020, 1024)`` facing one-hot.

Text maps: 10 lines of 10 glyphs, the first line is ``y = 9`` (up is up), ``.`` is empty and
the agent is one of ``v ^ < >`` (facing down, up, left, right) on an empty cell.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml
from tensordict import TensorDict, TensorDictBase
from torchrl.data import TensorSpec, Unbounded

from . import craft_kernels
from .base import TaskWorld

__all__ = ["CraftEnv", "CraftRules", "CraftTask", "load_craft_rules", "parse_craft_map"]

SIZE = 10  # grid side (SPEC §3)
CELLS = SIZE * SIZE
N_DIRS = 4
AGENT_GLYPHS = "v^<>"  # facing down, up, left, right
EMPTY_GLYPH = "."
USE = 4
N_ACTIONS = 5

DEFAULT_GLYPHS = {
    "boundary": "#", "toolshed": "T", "workbench": "W", "factory": "F", "water": "~",
    "stone": "S", "iron": "i", "grass": "g", "wood": "w", "gold": "$", "gem": "*",
    "plank": "p", "stick": "s", "axe": "a", "rope": "r", "bed": "b", "shears": "x",
    "cloth": "c", "bridge": "=", "ladder": "l",
}  # fmt: skip


def default_rules_path() -> Path:
    """Path of the packaged rules file holding SPEC §3's tables."""
    return Path(str(importlib.resources.files("torchrl_sketch.envs") / "data" / "craft.yaml"))


@dataclass(frozen=True)
class CraftTask:
    """One crafting task: its name, goal kind and sketch (symbol names)."""

    name: str
    goal: str
    sketch: tuple[str, ...]


@dataclass(frozen=True)
class CraftRules:
    """The crafting world's rules and tasks, as data (format: ``envs/data/craft.yaml``)."""

    kinds: tuple[str, ...]
    boundary: str
    workshops: tuple[str, ...]
    grabbable: tuple[str, ...]
    recipes: tuple[tuple[str, str, tuple[str, ...]], ...]  # (workshop, output, inputs), in order
    obstacles: Mapping[str, tuple[str, bool]]  # kind -> (tool, consumed)
    guarded: Mapping[str, str]  # goal kind -> guard kind
    place: tuple[tuple[str, int], ...]
    symbols: tuple[str, ...]
    tasks: tuple[CraftTask, ...]
    glyphs: Mapping[str, str] = field(default_factory=dict)
    source: str = "<dict>"

    @property
    def n_kinds(self) -> int:
        return len(self.kinds)

    def kind(self, name: str) -> int:
        return self.kinds.index(name)

    @property
    def sketches(self) -> dict[str, list[str]]:
        """Task name -> sketch, the default sketch table of the sketch layer."""
        return {t.name: list(t.sketch) for t in self.tasks}


def _as_list(value: Any, what: str, source: str) -> list:
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{source}: {what} must be a list, got {value!r}")
    return list(value)


def _parse_rules(data: Mapping[str, Any], source: str) -> CraftRules:
    if not isinstance(data, Mapping):
        raise ValueError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    required = (
        "kinds",
        "boundary",
        "workshops",
        "grabbable",
        "recipes",
        "place",
        "symbols",
        "tasks",
    )
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{source}: missing field(s) {missing}")
    kinds = tuple(str(k) for k in _as_list(data["kinds"], "kinds", source))
    if len(set(kinds)) != len(kinds):
        dup = sorted({k for k in kinds if kinds.count(k) > 1})
        raise ValueError(f"{source}: duplicate kind(s) {dup}")

    def kind(name: Any, where: str) -> str:
        if name not in kinds:
            raise ValueError(
                f"{source}: unknown kind {name!r} in {where}; known kinds: {list(kinds)}"
            )
        return str(name)

    boundary = kind(data["boundary"], "boundary")
    workshops = tuple(
        kind(k, "workshops") for k in _as_list(data["workshops"], "workshops", source)
    )
    grabbable = tuple(
        kind(k, "grabbable") for k in _as_list(data["grabbable"], "grabbable", source)
    )
    recipes_in = data["recipes"]
    if not isinstance(recipes_in, Mapping):
        raise ValueError(f"{source}: recipes must map a workshop to a list of [output, [inputs]]")
    recipes = []
    for ws, entries in recipes_in.items():
        kind(ws, "recipes")
        if ws not in workshops:
            raise ValueError(
                f"{source}: recipe at {ws!r}, which is not a workshop; workshops: {list(workshops)}"
            )
        for entry in _as_list(entries, f"recipes[{ws}]", source):
            if not (isinstance(entry, (list, tuple)) and len(entry) == 2):
                raise ValueError(
                    f"{source}: recipe {entry!r} at {ws!r}: expected [output, [inputs]]"
                )
            out = kind(entry[0], f"recipe at {ws}")
            inputs = tuple(
                kind(i, f"recipe {out} at {ws}") for i in _as_list(entry[1], "inputs", source)
            )
            if not inputs:
                raise ValueError(f"{source}: recipe {out!r} at {ws!r} has no inputs")
            recipes.append((str(ws), out, inputs))
    obstacles = {}
    for k, v in (data.get("obstacles") or {}).items():
        if not isinstance(v, Mapping) or "tool" not in v:
            raise ValueError(f"{source}: obstacle {k!r}: expected {{tool: kind, consumed: bool}}")
        obstacles[kind(k, "obstacles")] = (
            kind(v["tool"], f"obstacle {k}"),
            bool(v.get("consumed", False)),
        )
    guarded = {
        kind(g, "guarded"): kind(w, f"guarded[{g}]") for g, w in (data.get("guarded") or {}).items()
    }
    place = []
    for entry in _as_list(data["place"], "place", source):
        if not (isinstance(entry, (list, tuple)) and len(entry) == 2 and int(entry[1]) >= 0):
            raise ValueError(f"{source}: place entry {entry!r}: expected [kind, count >= 0]")
        place.append((kind(entry[0], "place"), int(entry[1])))
    n_placed = sum(c for _, c in place) + 1  # + the agent
    if n_placed > (SIZE - 2) ** 2 - 6:
        raise ValueError(
            f"{source}: {n_placed} objects to place do not fit in a {SIZE}x{SIZE} grid"
        )
    if boundary in grabbable or boundary in obstacles:
        raise ValueError(
            f"{source}: the boundary kind {boundary!r} cannot be grabbable or an obstacle"
        )
    symbols = tuple(str(s) for s in _as_list(data["symbols"], "symbols", source))
    if len(set(symbols)) != len(symbols):
        raise ValueError(f"{source}: duplicate symbol(s) in {list(symbols)}")
    glyphs = dict(DEFAULT_GLYPHS)
    glyphs.update({kind(k, "glyphs"): str(g) for k, g in (data.get("glyphs") or {}).items()})
    glyphs = {k: g for k, g in glyphs.items() if k in kinds}
    for k in kinds:
        if k not in glyphs:
            raise ValueError(f"{source}: kind {k!r} has no glyph; add it under `glyphs`")
    bad_glyph = [g for g in glyphs.values() if len(g) != 1 or g in AGENT_GLYPHS + EMPTY_GLYPH]
    if bad_glyph or len(set(glyphs.values())) != len(glyphs):
        raise ValueError(
            f"{source}: glyphs must be distinct single characters other than "
            f"'{AGENT_GLYPHS}{EMPTY_GLYPH}', got {glyphs}"
        )
    tasks = []
    for t in _as_list(data["tasks"], "tasks", source):
        if not isinstance(t, Mapping) or not {"name", "goal", "sketch"} <= set(t):
            raise ValueError(f"{source}: task {t!r}: expected {{name, goal, sketch}}")
        name = str(t["name"])
        sketch = tuple(str(s) for s in _as_list(t["sketch"], f"sketch of {name!r}", source))
        for s in sketch:
            if s not in symbols:
                raise ValueError(
                    f"{source}: unknown symbol {s!r} in the sketch of task {name!r}; "
                    f"symbols: {list(symbols)}"
                )
        tasks.append(CraftTask(name, kind(t["goal"], f"task {name!r}"), sketch))
    names = [t.name for t in tasks]
    if not tasks or len(set(names)) != len(names):
        raise ValueError(f"{source}: expected distinct task names, got {names}")
    rules = CraftRules(
        kinds=kinds, boundary=boundary, workshops=workshops, grabbable=grabbable,
        recipes=tuple(recipes), obstacles=obstacles, guarded=guarded, place=tuple(place),
        symbols=symbols, tasks=tuple(tasks), glyphs=glyphs, source=source,
    )  # fmt: skip
    for task in tasks:
        reach = _reachable(rules, task.goal)
        if task.goal not in reach:
            raise ValueError(
                f"{source}: the goal {task.goal!r} of task {task.name!r} cannot be made from the "
                f"recipes (reachable: {sorted(reach)})"
            )
    return rules


def _reachable(rules: CraftRules, goal: str) -> set[str]:
    """Kinds an agent can get into its inventory in a scenario generated for ``goal``."""
    present = {k for k, c in rules.place if c > 0}
    if goal in rules.guarded:
        present |= {goal, rules.guarded[goal]}
    have = {k for k in present if k in rules.grabbable and k not in rules.guarded}
    while True:
        new = set(have)
        for ws, out, inputs in rules.recipes:
            if ws in present and all(i in have for i in inputs):
                new.add(out)
        for g, guard in rules.guarded.items():  # a guarded goal needs its guard's tool
            tool = rules.obstacles.get(guard, (None,))[0]
            if g in present and g in rules.grabbable and tool in new:
                new.add(g)
        if new == have:
            return have
        have = new


def load_craft_rules(path: str | Path | Mapping[str, Any] | None = None) -> CraftRules:
    """Loads crafting rules and tasks from a YAML file (or an already-parsed mapping).

    Args:
        path: a YAML file in the format of ``envs/data/craft.yaml``; ``None`` loads that file
            (SPEC §3's recipes and the paper's 10 tasks).

    Raises:
        ValueError: naming the offending entry, for unknown kinds or symbols, recipes at a kind
            that is not a workshop, tasks whose goal cannot be made, and malformed entries.

    Examples:
        >>> rules = load_craft_rules()
        >>> rules.tasks[0]
        CraftTask(name='make plank', goal='plank', sketch=('get_wood', 'use_toolshed'))
    """
    if isinstance(path, Mapping):
        return _parse_rules(path, "<dict>")
    path = default_rules_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"crafting rules file {str(path)!r} does not exist")
    with open(path) as f:
        data = yaml.safe_load(f)
    return _parse_rules(data, str(path))


def parse_craft_map(text: str, rules: CraftRules | None = None) -> dict[str, torch.Tensor]:
    """Parses a text map into layout arrays.

    Args:
        text: 10 lines of 10 glyphs (first line ``y = 9``); ``.`` empty; the agent ``v ^ < >``.
        rules: whose glyphs to read (default rules if ``None``).

    Returns:
        ``{"grid": long (10, 10) [x, y], kind index or -1 for empty, "agent_pos": long (2,)
        (x, y), "agent_dir": long ()}``.

    Raises:
        ValueError: wrong size, unknown glyph, no agent or several agents, a border that is not
            boundary.

    Examples:
        >>> m = parse_craft_map("\\n".join(["#" * 10] + ["#" + "." * 8 + "#"] * 8 + ["#" * 10]).replace("#.", "#v", 1))
        >>> m["agent_pos"].tolist()
        [1, 8]
    """
    rules = load_craft_rules() if rules is None else rules
    by_glyph = {g: rules.kind(k) for k, g in rules.glyphs.items()}
    lines = [ln.rstrip() for ln in text.strip("\n").split("\n")]
    if len(lines) != SIZE or any(len(ln) != SIZE for ln in lines):
        raise ValueError(
            f"text map must be {SIZE} lines of {SIZE} glyphs, got {len(lines)} lines of lengths "
            f"{[len(ln) for ln in lines]}"
        )
    grid = torch.full((SIZE, SIZE), -1, dtype=torch.long)
    agents = []
    for row, line in enumerate(lines):
        y = SIZE - 1 - row
        for x, ch in enumerate(line):
            if ch in AGENT_GLYPHS:
                agents.append((x, y, AGENT_GLYPHS.index(ch)))
            elif ch != EMPTY_GLYPH:
                if ch not in by_glyph:
                    raise ValueError(
                        f"unknown glyph {ch!r} at line {row + 1}, column {x + 1}; expected one of "
                        f"{EMPTY_GLYPH + AGENT_GLYPHS + ''.join(sorted(by_glyph))!r}"
                    )
                grid[x, y] = by_glyph[ch]
    if len(agents) != 1:
        where = [(x, y) for x, y, _ in agents]
        raise ValueError(
            f"text map must hold exactly one agent ({AGENT_GLYPHS}), found {len(agents)} at {where}"
        )
    x, y, d = agents[0]
    layout = {"grid": grid, "agent_pos": torch.tensor([x, y]), "agent_dir": torch.tensor(d)}
    _check_layout(layout["grid"][None], layout["agent_pos"][None], layout["agent_dir"][None], rules)
    return layout


def _check_layout(
    grid: torch.Tensor, pos: torch.Tensor, d: torch.Tensor, rules: CraftRules
) -> None:
    """Validates batched layout arrays (grid (n, 10, 10) with -1 empty, pos (n, 2), dir (n,))."""
    n = grid.shape[0]
    if grid.shape[1:] != (SIZE, SIZE) or pos.shape != (n, 2) or d.shape != (n,):
        raise ValueError(
            f"layout arrays must be grid (n, {SIZE}, {SIZE}), agent_pos (n, 2), agent_dir (n,); got "
            f"{tuple(grid.shape)}, {tuple(pos.shape)}, {tuple(d.shape)}"
        )
    bad = (grid < -1) | (grid >= rules.n_kinds)
    if bad.any():
        raise ValueError(f"layout grid value {grid[bad][0].item()} outside -1..{rules.n_kinds - 1}")
    border = torch.ones(SIZE, SIZE, dtype=torch.bool)
    border[1:-1, 1:-1] = False
    b = rules.kind(rules.boundary)
    wrong = (grid[:, border] != b).any(1)
    if wrong.any():
        raise ValueError(
            f"layout {wrong.nonzero()[0].item()}: the border ring must be {rules.boundary!r}"
        )
    if ((pos < 1) | (pos > SIZE - 2)).any() or ((d < 0) | (d >= N_DIRS)).any():
        raise ValueError(
            f"agent_pos {pos.tolist()} / agent_dir {d.tolist()}: expected interior cells, dirs 0..3"
        )
    under = grid[torch.arange(n), pos[:, 0], pos[:, 1]]
    if (under != -1).any():
        i = (under != -1).nonzero()[0].item()
        raise ValueError(
            f"layout {i}: the agent at {pos[i].tolist()} stands on an object ({rules.kinds[under[i]]})"
        )


class CraftEnv(TaskWorld):
    """Batched crafting world (SPEC §3) as a stateful TorchRL environment.

    Each row is one 10x10 world running one task (its goal kind decides the scenario and the
    goal predicate: that kind in the inventory). Stand-alone, the env gives reward 1 and
    ``terminated`` when the goal holds, and ``truncated`` after ``max_steps``; wrap it in
    :class:`torchrl_sketch.SketchEnv` for the sketch-augmented MDP.

    Args:
        batch_size: number of worlds, ``[n]`` with ``n >= 1``.
        rules: a :class:`CraftRules`, a path to a rules YAML file, or ``None`` for SPEC's tables.
        device: device of every state tensor.
        max_steps: stand-alone time limit.
        seed: seed of the generator; same seed, same episodes.
        obs_dtype: dtype of ``"observation"``: ``torch.float32`` (default, SPEC §3) or a
            narrower one (``torch.uint8``, ``torch.bfloat16``) that holds the same values in a
            quarter or half of the memory traffic, for throughput-bound collection.
        backend: ``"auto"`` (default: the compiled kernels of :mod:`.craft_kernels` on the CPU
            where numba is installed and ``obs_dtype`` is float32, float64 or uint8, else the
            tensor code), ``"torch"`` (tensor code, any device) or ``"numba"`` (the kernels, or
            an error saying why they cannot run). Both give the same results bit for bit.

    Reset input (optional): ``"_reset"`` (partial reset, only those rows change), ``"task"``
    (long ``(n,)``, the task of each resetting row), ``("layout", "grid")`` (long ``(n, 10, 10)``,
    -1 empty), ``("layout", "agent_pos")`` ``(n, 2)``, ``("layout", "agent_dir")`` ``(n,)`` and
    optionally ``("layout", "inventory")`` ``(n, K)``: resetting rows start from those arrays.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = CraftEnv(batch_size=[8], seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(5, break_when_any_done=False)
        >>> td["next", "observation"].shape
        torch.Size([8, 5, 1024])
    """

    _state_names = ("task", "steps", "grid", "pos", "dir", "inv")

    def __init__(
        self,
        batch_size: int | Sequence[int] | torch.Size = (1,),
        rules: CraftRules | str | Path | None = None,
        device: torch.device | str | None = None,
        max_steps: int = 100,
        seed: int | None = None,
        obs_dtype: torch.dtype = torch.float32,
        backend: str = "auto",
    ) -> None:
        if obs_dtype not in (
            torch.float32,
            torch.float64,
            torch.float16,
            torch.bfloat16,
            torch.uint8,
        ):
            raise ValueError(
                f"obs_dtype={obs_dtype} unsupported; expected float32, float64, float16, bfloat16 or uint8"
            )
        self.obs_dtype = obs_dtype
        backend = self._pick_backend(backend, torch.device("cpu" if device is None else device))
        self.rules = rules if isinstance(rules, CraftRules) else load_craft_rules(rules)
        r = self.rules
        super().__init__(
            task_names=[t.name for t in r.tasks], n_actions=N_ACTIONS, batch_size=batch_size,
            device=device, max_steps=max_steps, seed=seed,
        )  # fmt: skip
        self.n_kinds = K = r.n_kinds
        self.EMPTY = K
        self.obs_dim = 2 * 25 * K + K + N_DIRS
        self._inv_at = 50 * K
        self._build_tables()
        self.backend = backend
        # a full-batch spare of the observation pays where resets come every step or so
        self._spares_useful = backend == "numba"
        B, dev = self.num_envs, self.device
        self._all_rows = torch.arange(B, device=dev)
        self._no_mask = torch.zeros(1, dtype=torch.bool)  # stands for active=None in the kernel
        self.grid = self._template.expand(B, CELLS + 1).clone()  # column CELLS: off the grid
        self.pos = torch.zeros(B, dtype=torch.long, device=dev)
        self.dir = torch.zeros(B, dtype=torch.long, device=dev)
        self.inv = torch.zeros(B, K + 1, dtype=torch.float32, device=dev)  # column K: always 0
        self._make_specs()

    def _pick_backend(self, backend: str, device: torch.device) -> str:
        if backend not in ("auto", "torch", "numba"):
            raise ValueError(f"backend={backend!r} unknown; expected 'auto', 'torch' or 'numba'")
        why = None
        if not craft_kernels.HAVE_NUMBA:
            why = "numba is not installed"
        elif device.type != "cpu":
            why = f"the kernels run on the CPU, the env is on {device}"
        elif self.obs_dtype not in craft_kernels.OBS_DTYPES:
            why = f"the kernels write {[str(d) for d in craft_kernels.OBS_DTYPES]}, not {self.obs_dtype}"
        if backend == "numba" and why:
            raise ValueError(f"backend='numba' cannot run: {why}; use backend='torch'")
        return "torch" if backend == "torch" or why else "numba"

    # ------------------------------------------------------------------ tables
    def _build_tables(self) -> None:
        r, K, dev = self.rules, self.n_kinds, self.device
        E = K  # the "empty" kind index; inventory column K is a dummy that stays 0
        ws_index = {w: i for i, w in enumerate(r.workshops)}
        W = len(r.workshops)
        n_slots = max([sum(1 for w, _, _ in r.recipes if w == ws) for ws in r.workshops] + [1])
        # recipe slot j of workshop w: inputs needed and inventory change; row W = "no workshop"
        need = torch.zeros(W + 1, n_slots, K + 1)
        delta = torch.zeros(W + 1, n_slots, K + 1)
        need[:, :, K] = float("inf")  # unused slots can never fire
        fill = [0] * W
        for ws, out, inputs in r.recipes:
            w, j = ws_index[ws], fill[ws_index[ws]]
            fill[w] += 1
            need[w, j, K] = 0
            for i in inputs:
                need[w, j, r.kind(i)] += 1
                delta[w, j, r.kind(i)] -= 1
            delta[w, j, r.kind(out)] += 1
        self._need, self._delta, self._n_slots = need.to(dev), delta.to(dev), n_slots
        workshop_of = torch.full((K + 1,), W, dtype=torch.long)
        for ws, w in ws_index.items():
            workshop_of[r.kind(ws)] = w
        grabbable = torch.zeros(K + 1, dtype=torch.bool)
        grabbable[[r.kind(k) for k in r.grabbable]] = True
        tool_of = torch.full((K + 1,), K, dtype=torch.long)
        consumes = torch.zeros(K + 1, dtype=torch.float32)
        for k, (tool, consumed) in r.obstacles.items():
            tool_of[r.kind(k)] = r.kind(tool)
            consumes[r.kind(k)] = float(consumed)
        self._workshop_of, self._grabbable = workshop_of.to(dev), grabbable.to(dev)
        self._tool_of, self._consumes = tool_of.to(dev), consumes.to(dev)
        # Cell ids: the 64 interior cells first (x-major), then the border ring, then one dummy
        # cell (id CELLS, always empty) standing for "off the grid". Interior first keeps the
        # per-step feature work on one contiguous slice.
        xy = [(x, y) for x in range(1, SIZE - 1) for y in range(1, SIZE - 1)]
        xy += [
            (x, y)
            for x in range(SIZE)
            for y in range(SIZE)
            if x in (0, SIZE - 1) or y in (0, SIZE - 1)
        ]
        cell_xy = torch.tensor(xy)
        cell_id = torch.full((SIZE, SIZE), CELLS, dtype=torch.long)
        cell_id[cell_xy[:, 0], cell_xy[:, 1]] = torch.arange(CELLS)
        self.n_interior = (SIZE - 2) ** 2
        self._xy_to_id = cell_id.flatten().to(dev)  # [x * SIZE + y] -> id
        self._id_to_xy = (cell_xy[:, 0] * SIZE + cell_xy[:, 1]).to(dev)  # [id] -> x * SIZE + y

        def ids(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
            on = (x >= 0) & (x < SIZE) & (y >= 0) & (y < SIZE)
            return torch.where(on, cell_id[x.clamp(0, SIZE - 1), y.clamp(0, SIZE - 1)], CELLS)

        step_xy = torch.tensor([[0, -1], [0, 1], [-1, 0], [1, 0]])  # down, up, left, right
        cx, cy = cell_xy[:, 0:1], cell_xy[:, 1:2]
        self._next = ids(cx + step_xy[:, 0], cy + step_xy[:, 1]).flatten().to(dev)  # [id * 4 + dir]
        # scenario
        template = torch.full((CELLS + 1,), E, dtype=torch.long)
        template[self.n_interior : CELLS] = r.kind(r.boundary)
        self._template = template.to(dev)
        goal = torch.tensor([r.kind(t.goal) for t in r.tasks], dtype=torch.long)
        guard = torch.tensor(
            [r.kind(r.guarded[t.goal]) if t.goal in r.guarded else E for t in r.tasks]
        )
        self._task_goal, self._task_guard = goal.to(dev), guard.to(dev)
        self._place = torch.tensor(
            [r.kind(k) for k, c in r.place for _ in range(c)], dtype=torch.long, device=dev
        )
        gxs = torch.arange(SIZE)[:, None]
        d3 = torch.tensor([-1, 0, 1])
        self._goal_cell = ids(gxs[:, 0], torch.ones(SIZE, dtype=torch.long)).to(dev)  # [gx]
        self._around = ids(gxs + d3.repeat_interleave(3), 1 + d3.repeat(3)).to(dev)  # [gx, 9]
        # features: for (agent cell a, cell c, kind g) the index of the coarse-view feature and
        # of the local-view feature (of the 25 cells around a); absent features (empty cells)
        # point at the first inventory column, which is overwritten after the fill.
        axy = cell_xy[:, None, None, :]
        cxy = torch.cat([cell_xy, torch.tensor([[-100, -100]])])[None, :, None, :]
        g = torch.arange(K + 1)[None, None, :]
        dx, dy = cxy[..., 0] - axy[..., 0], cxy[..., 1] - axy[..., 1]
        present = (g < K) & (torch.arange(CELLS + 1)[None, :, None] < CELLS)
        local = torch.where(present, ((dx + 2) * 5 + (dy + 2)) * K + g, self._inv_at)
        coarse = torch.where(
            present, 25 * K + (((dx + 12) // 5) * 5 + (dy + 12) // 5) * K + g, self._inv_at
        )
        # the compiled kernels use the same geometry from a smaller table: the coarse block
        # (0..24) of each (agent cell, cell); the local feature is (window slot) * K + kind
        blk = ((dx + 12) // 5) * 5 + (dy + 12) // 5
        self._coarse_block = blk[:, :CELLS, 0].to(torch.int8).contiguous().to(dev)
        self._local_feat = local.flatten().to(torch.int16).to(dev)  # small tables stay in cache
        self._coarse_feat = coarse.flatten().to(torch.int16).to(dev)
        self._key_stride = (CELLS + 1) * (K + 1)
        # the border ring never changes (boundary can be neither grabbed nor cleared), so its
        # coarse features depend on the agent cell alone
        bnd = r.kind(r.boundary)
        ring_feat = [torch.unique(coarse[a_, self.n_interior : CELLS, bnd]) for a_ in range(CELLS)]
        width = max(len(f) for f in ring_feat)
        self._ring_feat = torch.stack(
            [torch.cat([f, f[:1].expand(width - len(f))]) for f in ring_feat]
        ).to(dev)
        # the 25 cells of the local window of each agent cell (CELLS where off the grid)
        off = torch.arange(25)[None, :]
        self._window = ids(cx + off // 5 - 2, cy + off % 5 - 2).to(dev)
        self._cell_key = (torch.arange(CELLS + 1) * (K + 1)).to(torch.int32).to(dev)
        self._row_base = (torch.arange(self.num_envs) * self.obs_dim)[:, None].to(dev)

    # ------------------------------------------------------------------ TaskWorld hooks
    def _world_observation_specs(self) -> dict[str, TensorSpec]:
        return {
            "observation": Unbounded(
                shape=(*self.batch_size, self.obs_dim), dtype=self.obs_dtype, device=self.device
            )
        }

    def _world_observe(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        if self.backend == "numba":
            return {"observation": craft_kernels.observe(self, rows)}
        grid, pos, d, inv = self.grid, self.pos, self.dir, self.inv
        if rows is not None:
            grid, pos, d, inv = grid[rows], pos[rows], d[rows], inv[rows]
        n, K, I = pos.shape[0], self.n_kinds, self.n_interior
        # table keys (agent cell, cell, kind) -> feature index, for the interior cells and the
        # local window; the ring's features come from a per-agent-cell table
        agent = (pos * self._key_stride).to(torch.int32)[:, None]
        key = (grid[:, :I] + self._cell_key[:I]).add_(agent)
        coarse = self._coarse_feat.index_select(0, key.view(-1)).view(n, I)
        win = self._window.index_select(0, pos)
        key = (
            grid.gather(1, win)
            .add_(self._cell_key.index_select(0, win.view(-1)).view(n, 25))
            .add_(agent)
        )
        local = self._local_feat.index_select(0, key.view(-1)).view(n, 25)
        ring = self._ring_feat.index_select(0, pos)  # int64: cat promotes the int16 parts
        facing = d[:, None] + (self._inv_at + K)
        flat = torch.cat([coarse, local, ring, facing], 1).add_(self._row_base[:n])
        obs = torch.zeros(n, self.obs_dim, dtype=self.obs_dtype, device=self.device)
        obs.view(-1).index_fill_(0, flat.view(-1), 1)
        obs[:, self._inv_at : self._inv_at + K] = inv[:, :K]
        return {"observation": obs}

    def _world_observe_with_spares(self):  # only asked for where _spares_useful (numba)
        obs, spare = craft_kernels.observe(self, None, spare=True)
        return {"observation": obs}, {"observation": spare}

    def _goal(self) -> torch.Tensor:
        return self.inv.gather(1, self._task_goal[self.task][:, None]).squeeze(1) > 0

    def _advance(self, action: torch.Tensor, active: torch.Tensor | None) -> None:
        if self.backend == "numba":
            craft_kernels.advance(self, action, active)
            return
        move, use = action < USE, action == USE
        if active is not None:
            move, use = move & active, use & active
        d = torch.where(move, action, self.dir)
        faced = self._next.take(self.pos * N_DIRS + d)
        kind = self.grid.gather(1, faced[:, None]).squeeze(1)
        self.pos = torch.where(move & (kind == self.EMPTY), faced, self.pos)
        self.dir = d
        # USE: k is the kind acted on (EMPTY where no USE, which every table maps to a no-op)
        k = torch.where(use, kind, self.EMPTY)
        w = self._workshop_of[k]
        at = (w < len(self.rules.workshops)).nonzero().squeeze(-1)
        if at.numel():  # recipes in table order, each against the inventory the earlier left
            w, inv = w[at], self.inv[at]
            for j in range(self._n_slots):
                fire = (inv >= self._need[w, j]).all(1)
                inv.addcmul_(fire.float()[:, None], self._delta[w, j])
            self.inv[at] = inv
        tool = self._tool_of[k][:, None]
        clear = self.inv.gather(1, tool).squeeze(1) > 0
        self.inv.scatter_add_(1, tool, -(clear.float() * self._consumes[k])[:, None])
        grab = self._grabbable[k]
        self.inv.scatter_add_(1, k[:, None], grab.float()[:, None])
        cell = torch.where(grab | clear, self.EMPTY, kind)
        self.grid.scatter_(1, faced[:, None], cell[:, None])

    def _reset_rows(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None
    ) -> None:
        if tensordict is not None and "layout" in tensordict.keys():
            self._load_layout(rows, tensordict.get("layout"))
            return
        n, E = rows.numel(), self.EMPTY
        grid = self._template.expand(n, CELLS + 1).clone()
        # step 2: a guarded goal at (gx, 1), its guard in the still-empty cells around it
        goal, guard = self._task_goal[task], self._task_guard[task]
        guarded = guard != E
        gx = torch.randint(1, SIZE - 1, (n,), generator=self.rng, device=self.device)
        at = self._goal_cell[gx]
        grid.scatter_(1, at[:, None], torch.where(guarded, goal, E)[:, None])
        around = self._around[gx]
        cur = grid.gather(1, around)
        grid.scatter_(1, around, torch.where((cur == E) & guarded[:, None], guard[:, None], cur))
        # steps 3-5: objects, workshops, then the agent, each at a uniformly random empty cell
        # (sequential draws without replacement = the head of a random order of the empty cells)
        keys = torch.rand(n, CELLS, generator=self.rng, device=self.device)
        keys.masked_fill_(grid[:, :CELLS] != E, 2.0)
        P = self._place.numel()
        order = keys.topk(P + 1, dim=1, largest=False, sorted=True).indices
        grid.scatter_(1, order[:, :P], self._place.expand(n, P))
        self.grid[rows] = grid
        self.pos[rows] = order[:, P]
        self.dir[rows] = 0
        self.inv[rows] = 0.0

    def _load_layout(self, rows: torch.Tensor, layout: TensorDictBase) -> None:
        grid = layout.get("grid").to(self.device).long()[rows]
        pos = layout.get("agent_pos").to(self.device).long()[rows]
        d = layout.get("agent_dir").to(self.device).long().reshape(-1)[rows]
        _check_layout(grid.cpu(), pos.cpu(), d.cpu(), self.rules)
        inv = torch.zeros(rows.numel(), self.n_kinds + 1, device=self.device)
        if "inventory" in layout.keys():
            inv[:, : self.n_kinds] = layout.get("inventory").to(self.device).float()[rows]
        grid = torch.where(grid < 0, self.EMPTY, grid).reshape(-1, CELLS)
        self.grid[rows, :CELLS] = grid[:, self._id_to_xy]
        self.pos[rows] = self._xy_to_id[pos[:, 0] * SIZE + pos[:, 1]]
        self.dir[rows] = d
        self.inv[rows] = inv

    # ------------------------------------------------------------------ layouts & rendering
    def layout(self) -> TensorDict:
        """The current state of every row as layout arrays (the format the reset input takes)."""
        B = self.num_envs
        grid = self.grid[:, self._xy_to_id]
        grid = torch.where(grid == self.EMPTY, -1, grid).reshape(B, SIZE, SIZE)
        pos = self._id_to_xy[self.pos]
        return TensorDict(
            {
                "grid": grid,
                "agent_pos": torch.stack([pos // SIZE, pos % SIZE], -1),
                "agent_dir": self.dir.clone(),
                "inventory": self.inv[:, : self.n_kinds].clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def layouts_from_maps(self, maps: Sequence[str] | str) -> TensorDict:
        """Layout arrays for every row from text maps (one map, or one per row).

        Examples:
            >>> env = CraftEnv(batch_size=[2])
            >>> text = "\\n".join(["#" * 10] + ["#v" + "." * 7 + "#"] + ["#" + "." * 8 + "#"] * 7 + ["#" * 10])
            >>> td = env.reset(TensorDict({"layout": env.layouts_from_maps(text)}, batch_size=[2]))
            >>> env.layout()["agent_pos"][0].tolist()
            [1, 8]
        """
        maps = [maps] * self.num_envs if isinstance(maps, str) else list(maps)
        if len(maps) != self.num_envs:
            raise ValueError(f"got {len(maps)} text maps for {self.num_envs} envs")
        parsed = [parse_craft_map(m, self.rules) for m in maps]
        return TensorDict(
            {k: torch.stack([p[k] for p in parsed]) for k in ("grid", "agent_pos", "agent_dir")},
            batch_size=self.batch_size,
        ).to(self.device)

    def render_text(self, index: int = 0, color: bool = False) -> str:
        """ANSI text view of row ``index`` (first line ``y = 9``), with its inventory."""
        from .render import grid_ansi

        lay = self.layout()[index].cpu()
        glyphs = {self.rules.kind(k): g for k, g in self.rules.glyphs.items()}
        grid = torch.where(lay["grid"] < 0, self.n_kinds, lay["grid"])
        return grid_ansi(
            grid, lay["agent_pos"], lay["agent_dir"], glyphs, inventory=lay["inventory"],
            kind_names=list(self.rules.kinds), color=color,
        )  # fmt: skip

    def render_rgb(self, cell_px: int = 12) -> torch.Tensor:
        """uint8 frames ``(n, H, W, 3)`` of every row: kinds, the agent and its facing, the inventory."""
        from .render import grid_rgb

        lay = self.layout().cpu()
        grid = torch.where(lay["grid"] < 0, self.n_kinds, lay["grid"])
        return grid_rgb(
            grid, lay["agent_pos"], lay["agent_dir"], lay["inventory"], n_kinds=self.n_kinds,
            cell_px=cell_px,
        )  # fmt: skip

    def render(self, mode: str = "rgb_array", index: int = 0):
        """``"rgb_array"``: uint8 ``(H, W, 3)`` frame of row ``index``; ``"ansi"``: its text view."""
        if mode == "rgb_array":
            return self.render_rgb()[index]
        if mode == "ansi":
            return self.render_text(index, color=True)
        raise ValueError(f"render mode {mode!r} unknown; expected 'rgb_array' or 'ansi'")

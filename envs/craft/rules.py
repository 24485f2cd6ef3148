"""The crafting world's rules and tasks, as data (arXiv 1611.01796, §4.2 and appendix).

:func:`load_craft_rules` reads ``envs/data/craft.yaml`` (or another file in its format, or a
parsed mapping) into a frozen :class:`CraftRules`: the kinds in channel order, the workshops,
the grabbable kinds, the recipes (in the order they fire), the obstacles and the tools that
clear them, the guarded goals, what a scenario places, the sketch symbols and the tasks. Every
entry is validated on load; a task whose goal the recipes cannot make is refused.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..rules import as_list, check_fields, load_rules

__all__ = [
    "CraftRules",
    "CraftTask",
    "load_craft_rules",
    "SIZE",
    "CELLS",
    "N_DIRS",
    "AGENT_GLYPHS",
    "EMPTY_GLYPH",
    "USE",
    "N_ACTIONS",
    "DEFAULT_GLYPHS",
]

SIZE = 10  # grid side (paper §4.2, Fig. 2a)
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


def _parse_rules(data: Any, source: str) -> CraftRules:
    required = (
        "kinds",
        "boundary",
        "workshops",
        "recipes",
        "place",
        "symbols",
        "tasks",
    )
    data = check_fields(data, source, required, ("grabbable", "obstacles", "guarded", "glyphs"))
    kinds = tuple(str(k) for k in as_list(data["kinds"], "kinds", source))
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
    workshops = tuple(kind(k, "workshops") for k in as_list(data["workshops"], "workshops", source))
    grabbable = None
    if "grabbable" in data:
        grabbable = tuple(
            kind(k, "grabbable") for k in as_list(data["grabbable"], "grabbable", source)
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
        for entry in as_list(entries, f"recipes[{ws}]", source):
            if not (isinstance(entry, (list, tuple)) and len(entry) == 2):
                raise ValueError(
                    f"{source}: recipe {entry!r} at {ws!r}: expected [output, [inputs]]"
                )
            out = kind(entry[0], f"recipe at {ws}")
            inputs = tuple(
                kind(i, f"recipe {out} at {ws}") for i in as_list(entry[1], "inputs", source)
            )
            if not inputs:
                raise ValueError(f"{source}: recipe {out!r} at {ws!r} has no inputs")
            recipes.append((str(ws), out, inputs))

    def mapping(field: str) -> Mapping:
        value = data.get(field)
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise ValueError(f"{source}: {field} must be a mapping, got {value!r}")
        return value

    obstacles = {}
    for k, v in mapping("obstacles").items():
        consumed = v.get("consumed", False) if isinstance(v, Mapping) else None
        if not isinstance(v, Mapping) or "tool" not in v or not isinstance(consumed, bool):
            raise ValueError(f"{source}: obstacle {k!r}: expected {{tool: kind, consumed: bool}}")
        obstacles[kind(k, "obstacles")] = (kind(v["tool"], f"obstacle {k}"), consumed)
    guarded = {kind(g, "guarded"): kind(w, f"guarded[{g}]") for g, w in mapping("guarded").items()}
    place = []
    for entry in as_list(data["place"], "place", source):
        ok = isinstance(entry, (list, tuple)) and len(entry) == 2
        if not (ok and isinstance(entry[1], int) and not isinstance(entry[1], bool)):
            raise ValueError(f"{source}: place entry {entry!r}: expected [kind, count >= 0]")
        if entry[1] < 0:
            raise ValueError(f"{source}: place entry {entry!r}: expected [kind, count >= 0]")
        place.append((kind(entry[0], "place"), int(entry[1])))
    n_placed = sum(c for _, c in place) + 1  # + the agent
    if n_placed > (SIZE - 2) ** 2 - 6:
        raise ValueError(
            f"{source}: {n_placed} objects to place do not fit in a {SIZE}x{SIZE} grid"
        )
    if grabbable is None:  # the authors' rule: USE picks up any item not of the environment
        grabbable = tuple(
            k for k in kinds if k != boundary and k not in workshops and k not in obstacles
        )
    if boundary in grabbable or boundary in obstacles:
        raise ValueError(
            f"{source}: the boundary kind {boundary!r} cannot be grabbable or an obstacle"
        )
    symbols = tuple(str(s) for s in as_list(data["symbols"], "symbols", source))
    if len(set(symbols)) != len(symbols):
        raise ValueError(f"{source}: duplicate symbol(s) in {list(symbols)}")
    glyphs = dict(DEFAULT_GLYPHS)
    glyphs.update({kind(k, "glyphs"): str(g) for k, g in mapping("glyphs").items()})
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
    for t in as_list(data["tasks"], "tasks", source):
        if not isinstance(t, Mapping) or not {"name", "goal", "sketch"} <= set(t):
            raise ValueError(f"{source}: task {t!r}: expected {{name, goal, sketch}}")
        name = str(t["name"])
        sketch = tuple(str(s) for s in as_list(t["sketch"], f"sketch of {name!r}", source))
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
            (the recipes of the authors' released code and the paper's 10 tasks).

    Raises:
        FileNotFoundError: no such file.
        ValueError: naming the offending entry, for YAML syntax errors (file and line), unknown
            top-level fields, unknown kinds or symbols, recipes at a kind that is not a
            workshop, tasks whose goal cannot be made, and malformed entries.

    Examples:
        >>> rules = load_craft_rules()
        >>> rules.tasks[0]
        CraftTask(name='make plank', goal='plank', sketch=('get_wood', 'use_toolshed'))
    """
    return load_rules(path, "craft", "crafting rules", _parse_rules)

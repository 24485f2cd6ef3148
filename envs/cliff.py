"""Cliff world (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2, Fig. 2b; SPEC §5).

One module, one world: its paths as data (:class:`CliffRules`, loaded from
``envs/data/cliff.yaml``: the paper's 24 paths), its MJCF, its batched path generator, its
step function, its reward and its renderer.

**The robot.** The standard 8-motor ant of Gymnasium's ``Ant-v5`` (``ant.xml``: same bodies,
joints, gears, RK4 integrator, 0.01 s timestep; frame skip 5, so one env step is 0.05 s). The
action is the 8 motor torques in ``[-1, 1]``.

**The path.** A path of square tiles (side ``tile_size``, 3 m by default), raised above an
empty void: there is no floor, so an ant that walks off falls for real. Tile ``(i, j)`` of the
tile grid has its centre at ``(i, j) * tile_size``, its top face at ``z = 0``; the start tile is
``(0, 0)``. A task's sketch (1-3 of north / east / south / west) gives one straight segment per
symbol; at each reset every segment gets a length drawn uniformly from ``segment_length``
(1..3 tiles by default), so paths have 2 to 10 tiles. The last tile is the goal.

*Design.* One compiled ``MjModel`` serves every env. It holds a fixed, maximal set of
``1 + L_max * max_len`` tiles, each a box geom of its own mocap body: an env's tile positions
are its mocap positions (``mjSTATE_MOCAP_POS``), handed to ``mujoco.rollout`` with the torques
as part of each step's control, and a reset only rewrites that env's row of them (the unused
tiles are parked far away). The tiles collide with the ant's geoms and never with each other
(``contype="0"``). An earlier design gave every env its own model copy with the tiles as
geoms of the world body (moved at resets) and had to disable the collision midphase; one
body per tile instead gives each tile its own bounding box in the broadphase, so only the
tiles under the ant reach the narrowphase. Same trajectories (to 1e-12), and by MuJoCo's
timers 52 instead of 73 µs per physics step (narrowphase 4.5 instead of 20.5 µs); one model
for all envs also keeps its arrays in cache. The model's ``statistic`` extent is fixed, or
the parked tiles would push the camera's clip planes out of reach.

**Physics.** ``mujoco.rollout.Rollout`` with a persistent thread pool (``n_threads``, default:
every core this process may use) steps the active envs for ``frame_skip`` physics steps in C,
outside the GIL, all with the one model; no Python loop runs per env or per physics step. The
full physics state (``mjSTATE_FULLPHYSICS``) of every env is one float64 array. Rollouts start
each env step with a zero solver warm start (``mujoco.rollout``'s rule), which makes every
step a pure function of the state and the action, whatever the threading.

**Observation** ``"observation"`` (float32, 56):

- ``[0, 13)`` ``qpos[2:]``: torso height, torso quaternion (w, x, y, z), 8 joint angles;
- ``[13, 27)`` ``qvel``: torso linear and angular velocity, 8 joint velocities;
- ``[27, 29)`` torso offset from the centre of the tile under it, in tiles (``[-0.5, 0.5)``);
- ``[29, 31)`` heading: ``cos`` and ``sin`` of the torso yaw (0 = facing east);
- ``[31, 56)`` 5x5 window of the tile grid around the tile under the torso: index
  ``i * 5 + j`` is 1 if the tile ``(cx + i - 2, cy + j - 2)`` is on the path (``i`` east,
  ``j`` north; entry 12 is the tile under the torso itself).

**Reward** (per env step): ``progress_reward * (phi' - phi)`` where ``phi`` is the torso's
coordinate along the path, in tiles (``k + u . d_k`` on the path's ``k``-th tile, ``u`` the
offset above and ``d_k`` the direction of the path at that tile; it is held while the torso is
off the path); plus ``goal_bonus`` when the torso is over the goal tile (``terminated``); minus
``fall_penalty`` when the torso falls below ``fall_height`` (``terminated``); minus
``ctrl_cost * |a|^2``; plus ``alive_bonus`` per env step. With ``fall_forfeits_progress`` a
fall also takes back the progress reward of the episode so far (potential-based shaping that
ends at 0 on a fall: diving forward earns nothing). With ``upright_min`` set, an ant
whose torso tilts past that cosine (0: lying on its side, the usual point of no return) has
fallen too: it cannot right itself, so its episode ends there instead of idling to the time
limit. Defaults: 0.1 per tile of progress (at most 0.9 over a whole path), +1 at the goal, -1
for a fall, no control cost. ``truncated`` after ``max_steps``.

The sketch layer for this world is :class:`torchrl_sketch.sketch_continuous.ContinuousSketchEnv`
(the continuous ``"action"`` plus a separate discrete ``"stop"``).
"""

from __future__ import annotations

import copy
import importlib.resources
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np
import torch
import yaml
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, TensorSpec, Unbounded

from .base import TaskWorld

__all__ = ["CliffEnv", "CliffRules", "CliffTask", "load_cliff_rules", "ant_mjcf"]

N_MOTORS = 8
FRAME_SKIP = 5  # as Gymnasium's Ant
TILE_THICKNESS = 0.5  # metres below the top face z = 0
WINDOW = 5  # side of the tile window in the observation
PARK = 1.0e4  # unused tiles sit here, far from every path
MAX_OVERLAP_CHECKS = 1_000_000  # segment-length combinations checked per sketch
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CTRL = mujoco.mjtState.mjSTATE_CTRL.value
# each step's control: the torques, then every tile's position (the env's mocap positions)
_CONTROL = _CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS.value

# Gymnasium Ant-v5's ant.xml with the floor replaced by the tile set (inserted at TILES) and
# the textures dropped (the 0.5 MB cube texture only shows in renders). Bodies, joints,
# actuators and options are unchanged.
_ANT_XML = """\
<mujoco model="cliff_ant">
  <compiler angle="degree" coordinate="local" inertiafromgeom="true"/>
  <option integrator="RK4" timestep="0.01"/>
  <visual>
    <global offwidth="1280" offheight="1280"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="0" condim="3" density="5.0" friction="1 0.5 0.5" margin="0.01" rgba="0.8 0.6 0.4 1"/>
  </default>
  <asset>
    <texture builtin="gradient" height="64" rgb1="0.4 0.6 0.8" rgb2="0 0 0" type="skybox" width="64"/>
  </asset>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="-0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3" specular=".1 .1 .1"/>
TILES
    <body name="torso" pos="0 0 0.75">
      <camera name="track" mode="trackcom" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1"/>
      <geom name="torso_geom" pos="0 0 0" size="0.25" type="sphere"/>
      <joint armature="0" damping="0" limited="false" margin="0.01" name="root" pos="0 0 0" type="free"/>
      <body name="front_left_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 0.2 0.2 0.0" name="aux_1_geom" size="0.08" type="capsule"/>
        <body name="aux_1" pos="0.2 0.2 0">
          <joint axis="0 0 1" name="hip_1" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 0.2 0.2 0.0" name="left_leg_geom" size="0.08" type="capsule"/>
          <body pos="0.2 0.2 0">
            <joint axis="-1 1 0" name="ankle_1" pos="0.0 0.0 0.0" range="30 70" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 0.4 0.4 0.0" name="left_ankle_geom" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
      <body name="front_right_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 -0.2 0.2 0.0" name="aux_2_geom" size="0.08" type="capsule"/>
        <body name="aux_2" pos="-0.2 0.2 0">
          <joint axis="0 0 1" name="hip_2" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 -0.2 0.2 0.0" name="right_leg_geom" size="0.08" type="capsule"/>
          <body pos="-0.2 0.2 0">
            <joint axis="1 1 0" name="ankle_2" pos="0.0 0.0 0.0" range="-70 -30" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 -0.4 0.4 0.0" name="right_ankle_geom" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
      <body name="back_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 -0.2 -0.2 0.0" name="aux_3_geom" size="0.08" type="capsule"/>
        <body name="aux_3" pos="-0.2 -0.2 0">
          <joint axis="0 0 1" name="hip_3" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 -0.2 -0.2 0.0" name="back_leg_geom" size="0.08" type="capsule"/>
          <body pos="-0.2 -0.2 0">
            <joint axis="-1 1 0" name="ankle_3" pos="0.0 0.0 0.0" range="-70 -30" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 -0.4 -0.4 0.0" name="third_ankle_geom" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
      <body name="right_back_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 0.2 -0.2 0.0" name="aux_4_geom" size="0.08" type="capsule"/>
        <body name="aux_4" pos="0.2 -0.2 0">
          <joint axis="0 0 1" name="hip_4" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 0.2 -0.2 0.0" name="rightback_leg_geom" size="0.08" type="capsule"/>
          <body pos="0.2 -0.2 0">
            <joint axis="1 1 0" name="ankle_4" pos="0.0 0.0 0.0" range="30 70" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 0.4 -0.4 0.0" name="fourth_ankle_geom" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_4" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_4" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_1" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_1" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_2" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_2" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="hip_3" gear="150"/>
    <motor ctrllimited="true" ctrlrange="-1.0 1.0" joint="ankle_3" gear="150"/>
  </actuator>
</mujoco>
"""

TILE_RGBA = (0.55, 0.55, 0.6, 1.0)
START_RGBA = (0.35, 0.55, 0.85, 1.0)
GOAL_RGBA = (0.9, 0.75, 0.2, 1.0)


def ant_mjcf(n_tiles: int, tile_size: float) -> str:
    """MJCF of the ant above ``n_tiles`` tiles: mocap bodies ``tile_0..``, each holding one box
    geom of the same name (all parked; an env's mocap positions place them on its path)."""
    h = tile_size / 2
    tiles = "\n".join(
        f'    <body name="tile_{i}" mocap="true" pos="{PARK + 4 * tile_size * i} {PARK} '
        f'{-TILE_THICKNESS / 2}"><geom name="tile_{i}" type="box" '
        f'size="{h} {h} {TILE_THICKNESS / 2}" contype="0" conaffinity="1" '
        f'rgba="{" ".join(map(str, TILE_RGBA))}"/></body>'
        for i in range(n_tiles)
    )
    # the parked tiles would blow up the model's extent (and with it the camera's clip planes)
    extent = f'  <statistic center="0 0 0" extent="{max(5.0, n_tiles * tile_size / 2)}"/>\n'
    return _ANT_XML.replace("TILES", tiles).replace("  <visual>", extent + "  <visual>", 1)


# ---------------------------------------------------------------------------------- rules
def default_rules_path() -> Path:
    """Path of the packaged paths file holding the paper's 24 cliff tasks."""
    return Path(str(importlib.resources.files("torchrl_sketch.envs") / "data" / "cliff.yaml"))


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


def _parse_rules(data: Mapping[str, Any], source: str) -> CliffRules:
    if not isinstance(data, Mapping):
        raise ValueError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    missing = [k for k in ("directions", "tasks") if k not in data]
    if missing:
        raise ValueError(f"{source}: missing field(s) {missing}")
    dirs_in = data["directions"]
    if not isinstance(dirs_in, Mapping) or not dirs_in:
        raise ValueError(f"{source}: directions must map a name to a unit step [dx, dy]")
    directions: dict[str, tuple[int, int]] = {}
    for name, step in dirs_in.items():
        ok = isinstance(step, (list, tuple)) and len(step) == 2
        ok = ok and all(isinstance(v, int) for v in step) and abs(step[0]) + abs(step[1]) == 1
        if not ok:
            raise ValueError(
                f"{source}: direction {name!r} has step {step!r}; expected a unit grid step, one "
                "of [0, 1], [1, 0], [0, -1], [-1, 0]"
            )
        directions[str(name)] = (int(step[0]), int(step[1]))
    if len(set(directions.values())) != len(directions):
        raise ValueError(f"{source}: two directions share a step: {directions}")
    tile_size = data.get("tile_size", 3.0)
    if not isinstance(tile_size, (int, float)) or not tile_size > 0:
        raise ValueError(f"{source}: tile_size={tile_size!r} must be a positive number of metres")
    seg = data.get("segment_length", [1, 3])
    if not (
        isinstance(seg, (list, tuple))
        and len(seg) == 2
        and all(isinstance(v, int) for v in seg)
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
            if s not in directions:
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
        ValueError: naming the offending entry, for unknown direction symbols, paths that can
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
    if isinstance(path, Mapping):
        return _parse_rules(path, "<dict>")
    path = default_rules_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"cliff paths file {str(path)!r} does not exist")
    with open(path) as f:
        data = yaml.safe_load(f)
    return _parse_rules(data, str(path))


def default_threads() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# ---------------------------------------------------------------------------------- the env
class CliffEnv(TaskWorld):
    """Batched cliff world (SPEC §5) over MuJoCo, as a stateful TorchRL environment.

    Every row is one ant on its own path of tiles; see the module docstring for the MJCF, the
    observation layout and the reward. Stand-alone, the env pays the shaped reward and
    terminates at the goal or at a fall; wrap it in
    :class:`torchrl_sketch.sketch_continuous.ContinuousSketchEnv` for the sketch-augmented MDP.

    Args:
        batch_size: number of envs, ``[n]`` with ``n >= 1``.
        rules: a :class:`CliffRules`, a path to a paths YAML file, or ``None`` for the paper's.
        device: device of the observation, reward and done tensors (physics runs on the CPU).
        max_steps: stand-alone time limit, in env steps of 0.05 s.
        seed: seed of the generator (paths, segment lengths and initial-state noise).
        n_threads: physics threads (``mujoco.rollout`` pool); ``None``: every usable core.
        frame_skip: physics steps per env step.
        progress_reward: reward per tile of progress along the path.
        goal_bonus: reward for reaching the goal tile.
        fall_penalty: subtracted when the torso falls below ``fall_height``.
        fall_height: torso height (metres; tile tops are at 0) below which the ant has fallen.
        ctrl_cost: weight of the ``|a|^2`` control cost (Ant-v5 uses 0.5; 0 by default here).
        reset_noise: scale of the initial-state noise (Ant-v5's ``reset_noise_scale``): uniform
            on ``qpos``, Gaussian on ``qvel``.
        obs_dtype: dtype of ``"observation"`` (float32 or float64).
        upright_min: if set, the ant has also fallen (``terminated``, ``fall_penalty``) when
            the cosine of its torso's tilt drops below it (0: on its side; -1: never).
        alive_bonus: reward per env step (each step the ant is simulated; Ant-v5's healthy
            reward), 0 by default.
        fall_forfeits_progress: if true, a fall also takes back the progress reward paid in
            the episode so far (``progress_reward`` times the path coordinate gained since
            the reset). The progress reward is then potential-based shaping that ends at 0 on
            a fall (Ng et al., 1999): a fall returns ``-fall_penalty`` however far the ant
            got, so diving forward and tipping over earns nothing.
        center_cost: potential-based shaping towards the path's centre line: each env step
            pays ``-center_cost`` times the change of the torso's distance to it (in tiles;
            the centre line runs through the tile centres, turning at the corner tiles).
            Drifting towards an edge costs at once what walking back refunds, so the
            learner sees the edge before the fall; as potential-based shaping (Ng et al.,
            1999; undiscounted, like the progress reward) a walk that ends back on the line
            is paid nothing for it in total. 0 (default): off.

    Reset input (optional): ``"_reset"`` (partial reset), ``"task"`` (long ``(n,)``),
    ``("layout", "segment_lengths")`` (long ``(n, L_max)``, tiles per segment; entries past
    the sketch are ignored), ``("layout", "qpos")`` ``(n, 15)`` and ``("layout", "qvel")``
    ``(n, 14)``: resetting rows start from these instead of drawing them.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = CliffEnv(batch_size=[4], seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(3, break_when_any_done=False)
        >>> td["next", "observation"].shape
        torch.Size([4, 3, 56])
    """

    _has_frame_skip = True  # frame_skip is physics steps per env step, done here (no transform)
    _state_names = (
        "task", "steps", "tiles", "n_tiles", "tile_dir", "progress", "start_progress", "tile_index",
        "step_reward",
    )  # fmt: skip

    def __init__(
        self,
        batch_size: int | Sequence[int] | torch.Size = (1,),
        rules: CliffRules | str | Path | None = None,
        device: torch.device | str | None = None,
        max_steps: int = 1000,
        seed: int | None = None,
        n_threads: int | None = None,
        frame_skip: int = FRAME_SKIP,
        progress_reward: float = 0.1,
        goal_bonus: float = 1.0,
        fall_penalty: float = 1.0,
        fall_height: float = -0.25,
        ctrl_cost: float = 0.0,
        reset_noise: float = 0.1,
        obs_dtype: torch.dtype = torch.float32,
        upright_min: float | None = None,
        alive_bonus: float = 0.0,
        fall_forfeits_progress: bool = False,
        center_cost: float = 0.0,
    ) -> None:
        if obs_dtype not in (torch.float32, torch.float64):
            raise ValueError(f"obs_dtype={obs_dtype} unsupported; expected float32 or float64")
        if frame_skip < 1:
            raise ValueError(f"frame_skip={frame_skip} must be a positive number of physics steps")
        if upright_min is not None and not -1.0 <= float(upright_min) < 1.0:
            raise ValueError(
                f"upright_min={upright_min} must be the cosine of a tilt, in [-1, 1), or None"
            )
        n_threads = default_threads() if n_threads is None else int(n_threads)
        if n_threads < 1:
            raise ValueError(f"n_threads={n_threads} must be at least 1")
        self.rules = rules if isinstance(rules, CliffRules) else load_cliff_rules(rules)
        r = self.rules
        super().__init__(
            task_names=[t.name for t in r.tasks], n_actions=N_MOTORS, batch_size=batch_size,
            device=device, max_steps=max_steps, seed=seed,
        )  # fmt: skip
        self.obs_dtype, self.frame_skip, self.n_threads = obs_dtype, int(frame_skip), n_threads
        self.progress_reward, self.goal_bonus = float(progress_reward), float(goal_bonus)
        self.fall_penalty, self.fall_height = float(fall_penalty), float(fall_height)
        self.ctrl_cost, self.reset_noise = float(ctrl_cost), float(reset_noise)
        self.upright_min = None if upright_min is None else float(upright_min)
        self.alive_bonus = float(alive_bonus)
        self.fall_forfeits_progress = bool(fall_forfeits_progress)
        self.center_cost = float(center_cost)
        if not math.isfinite(self.center_cost) or self.center_cost < 0:
            raise ValueError(f"center_cost={center_cost!r}: expected a finite number >= 0")
        self.tile_size = r.tile_size
        B, T, L = self.num_envs, r.max_tiles, r.max_sketch_len
        # the task table: one unit step per sketch position (0 past the sketch), sketch lengths
        steps = torch.zeros(len(r.tasks), L, 2, dtype=torch.long)
        for i, t in enumerate(r.tasks):
            steps[i, : len(t.sketch)] = torch.tensor([r.directions[s] for s in t.sketch])
        self._task_steps = steps
        self._task_len = torch.tensor([len(t.sketch) for t in r.tasks])
        # MuJoCo: one compiled model for every env (their tiles are their mocap positions)
        self.model = mujoco.MjModel.from_xml_string(ant_mjcf(T, r.tile_size))
        m = self.model
        self._tile0 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "tile_0")
        if m.nmocap != T or mujoco.mj_stateSize(m, _CONTROL) != N_MOTORS + 3 * T:
            raise RuntimeError(f"cliff MJCF has {m.nmocap} mocap tiles, expected {T}")
        self._parked = m.body_pos[m.geom_bodyid[self._tile0 : self._tile0 + T]].copy()
        # per env and physics step: torques (written each step), tile positions (at resets)
        self._control = np.zeros((B, self.frame_skip, N_MOTORS + 3 * T))
        self._control[:, :, N_MOTORS:] = self._parked.reshape(-1)
        self._model_list = [m] * B  # rollout with skip_checks takes one model per env
        self._datas = [mujoco.MjData(m) for _ in range(n_threads)]
        self._pool = mujoco.rollout.Rollout(nthread=0 if n_threads == 1 else n_threads)
        self.nq, self.nv = m.nq, m.nv
        self.nstate = mujoco.mj_stateSize(m, _FULL)
        self._qpos_at = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)  # state = t|qpos|qvel
        self._qvel_at = self._qpos_at + m.nq
        d = self._datas[0]
        mujoco.mj_resetData(m, d)
        state0 = np.zeros(self.nstate)
        mujoco.mj_getState(m, d, state0, _FULL)
        self._state0 = state0
        self._state = np.tile(state0, (B, 1))  # every env's physics state (float64, C order)
        self.qstate = torch.from_numpy(self._state)  # the same memory, for runtime_state
        self._out = np.zeros((B, self.frame_skip, self.nstate))
        # path state (CPU): tile grid coords in path order (padded far away), path directions
        far = torch.tensor([1 << 20, 1 << 20])
        self._far = far
        self.tiles = far.expand(B, T, 2).clone()
        self.n_tiles = torch.full((B,), 2, dtype=torch.long)
        self.tile_dir = torch.zeros(B, T, 2)
        self.progress = torch.zeros(B, dtype=torch.float64)
        self.start_progress = torch.zeros(B, dtype=torch.float64)  # path coordinate at reset
        self.tile_index = torch.zeros(B, dtype=torch.long)  # -1 while off the path
        self.step_reward = torch.zeros(B)
        self.obs_dim = (self.nq - 2) + self.nv + 2 + 2 + WINDOW * WINDOW
        self._renderer = None
        self._make_specs()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        super()._make_specs()
        self.action_spec = Bounded(
            -1.0, 1.0, shape=(*self.batch_size, N_MOTORS), dtype=torch.float32, device=self.device
        )

    def world_observation_specs(self) -> dict[str, TensorSpec]:
        return {
            "observation": Unbounded(
                shape=(*self.batch_size, self.obs_dim), dtype=self.obs_dtype, device=self.device
            )
        }

    # ------------------------------------------------------------------ path geometry
    def _locate(self, rows: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """Torso xy in tiles, the tile under it, its offset there and its path index (-1: off)."""
        st = self._state if rows is None else self._state[rows.numpy()]
        xy = torch.from_numpy(st[:, self._qpos_at : self._qpos_at + 2]) / self.tile_size
        cell = torch.floor(xy + 0.5).long()
        offset = xy - cell
        tiles = self.tiles if rows is None else self.tiles[rows]
        match = (tiles == cell[:, None, :]).all(-1)
        index = torch.where(match.any(1), match.long().argmax(1), -1)
        return cell, offset, index

    def _center_distance(self, rows: torch.Tensor) -> torch.Tensor:
        """Distance (tiles) of the torso to the path's centre line in the tile under it: the
        half-segments from the tile's entry edge to its centre and from there to its exit
        edge (the start tile has no entry, the goal tile no exit: both run straight through).
        Off the path, to the line of the tile at the held path coordinate, so that the
        distance grows on over the edge instead of jumping."""
        cell, offset, index = self._locate(rows)
        held = self.progress[rows].round().long().clamp(min=0)
        held = torch.minimum(held, self.n_tiles[rows] - 1)
        k = torch.where(index >= 0, index, held)
        offset = (cell - self.tiles[rows, k]).double() + offset
        out = self.tile_dir[rows, k].double()  # towards tile k + 1 (the goal: the way in)
        prev = self.tile_dir[rows, (k - 1).clamp(min=0)].double()
        into = torch.where((k > 0)[:, None], prev, out)

        def to_segment(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
            ab = b - a
            t = (((offset - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0, 1)
            return (offset - a - t[:, None] * ab).norm(dim=-1)

        zero = torch.zeros_like(offset)
        return torch.minimum(to_segment(-0.5 * into, zero), to_segment(zero, 0.5 * out))

    def _update_progress(self, rows: torch.Tensor | None = None) -> torch.Tensor:
        """Recomputes the path coordinate (held off the path); returns its change."""
        rows = torch.arange(self.num_envs) if rows is None else rows
        _, offset, index = self._locate(rows)
        on = index >= 0
        k = index.clamp(min=0)
        d = self.tile_dir[rows, k]
        phi = torch.where(on, k + (offset * d).sum(-1), self.progress[rows])
        delta = phi - self.progress[rows]
        self.progress[rows] = phi
        self.tile_index[rows] = index
        return delta

    def tile_positions(self, rows: torch.Tensor | None = None) -> np.ndarray:
        """Mocap positions (metres) of the tiles of ``rows`` (default: all), ``(n, T, 3)``:
        the path's tiles in path order, then the unused ones, parked far away."""
        rows = torch.arange(self.num_envs) if rows is None else rows
        return self._control[rows.numpy(), 0, N_MOTORS:].reshape(rows.numel(), -1, 3)

    def _place_tiles(self, rows: torch.Tensor) -> None:
        """Moves the tiles of ``rows`` to their paths: their mocap positions in the control."""
        T = self.rules.max_tiles
        pos = self.tiles[rows].double() * self.tile_size
        valid = torch.arange(T)[None, :] < self.n_tiles[rows][:, None]
        pos = torch.cat([pos, torch.full((*pos.shape[:2], 1), -TILE_THICKNESS / 2)], -1).numpy()
        pos = np.where(valid.numpy()[..., None], pos, self._parked)
        self._control[rows.numpy(), :, N_MOTORS:] = pos.reshape(rows.numel(), 1, 3 * T)

    def _build_paths(
        self, task: torch.Tensor, lengths: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Tiles (n, T, 2), tile counts (n,) and path directions (n, T, 2) of new paths."""
        n, L = lengths.shape
        T = self.rules.max_tiles
        lengths = lengths * (torch.arange(L)[None, :] < self._task_len[task][:, None])
        ends = lengths.cumsum(1)  # step p lies in segment #(ends <= p)
        total = ends[:, -1]
        p = torch.arange(T - 1)
        seg = (p[None, :, None] >= ends[:, None, :]).sum(-1).clamp(max=L - 1)
        step = self._task_steps[task].gather(1, seg[..., None].expand(n, T - 1, 2))
        step = step * (p[None, :] < total[:, None])[..., None]
        tiles = torch.cat([torch.zeros(n, 1, 2, dtype=torch.long), step.cumsum(1)], 1)
        valid = torch.arange(T)[None, :] <= total[:, None]
        tiles = torch.where(valid[..., None], tiles, self._far)
        # direction at tile k: towards tile k + 1; at the goal tile, the way in
        out = torch.cat([step, torch.zeros(n, 1, 2, dtype=torch.long)], 1)
        back = torch.cat([torch.zeros(n, 1, 2, dtype=torch.long), step], 1)
        at_goal = (torch.arange(T)[None, :] == total[:, None])[..., None]
        tile_dir = torch.where(at_goal, back, out).float()
        return tiles, total + 1, tile_dir

    # ------------------------------------------------------------------ TaskWorld hooks
    def reset_rows(
        self, rows: torch.Tensor, task: torch.Tensor, tensordict: TensorDictBase | None = None
    ) -> None:
        rows, task = rows.cpu(), task.cpu()
        n, L = rows.numel(), self.rules.max_sketch_len
        lo, hi = self.rules.segment_length
        layout = None
        if tensordict is not None and "layout" in tensordict.keys():
            layout = tensordict.get("layout")
        # draw everything first, so that explicit entries do not shift the random stream
        lengths = torch.randint(lo, hi + 1, (n, L), generator=self.rng, device=self.rng.device)
        u = torch.rand(n, self.nq, generator=self.rng, device=self.rng.device, dtype=torch.float64)
        g = torch.randn(n, self.nv, generator=self.rng, device=self.rng.device, dtype=torch.float64)
        lengths, u, g = lengths.cpu(), u.cpu(), g.cpu()
        qpos = torch.from_numpy(self.model.qpos0).expand(n, -1) + self.reset_noise * (2 * u - 1)
        qvel = self.reset_noise * g
        if layout is not None:
            if "segment_lengths" in layout.keys():
                lengths = layout.get("segment_lengths").cpu().long().reshape(self.num_envs, -1)
                if lengths.shape[1] != L:
                    raise ValueError(
                        f"layout segment_lengths has {lengths.shape[1]} columns, expected "
                        f"max_sketch_len={L}"
                    )
                lengths = lengths[rows]
                used = torch.arange(L)[None, :] < self._task_len[task][:, None]
                bad = used & ((lengths < lo) | (lengths > hi))
                if bad.any():
                    raise ValueError(
                        f"layout segment length {lengths[bad][0].item()} outside the rules' "
                        f"segment_length {lo}..{hi}"
                    )
            if "qpos" in layout.keys():
                qpos = self._check_q(layout.get("qpos"), self.nq, "qpos")[rows]
            if "qvel" in layout.keys():
                qvel = self._check_q(layout.get("qvel"), self.nv, "qvel")[rows]
        qpos = qpos.clone()
        qpos[:, 3:7] /= qpos[:, 3:7].norm(dim=-1, keepdim=True)
        tiles, n_tiles, tile_dir = self._build_paths(task, lengths)
        self.tiles[rows], self.n_tiles[rows], self.tile_dir[rows] = tiles, n_tiles, tile_dir
        self._place_tiles(rows)
        state = np.tile(self._state0, (n, 1))
        state[:, self._qpos_at : self._qvel_at] = qpos.numpy()
        state[:, self._qvel_at : self._qvel_at + self.nv] = qvel.numpy()
        self._state[rows.numpy()] = state
        self.progress[rows] = 0.0
        self._update_progress(rows)
        self.start_progress[rows] = self.progress[rows]
        self.step_reward[rows] = 0.0

    def _check_q(self, value: torch.Tensor, dim: int, name: str) -> torch.Tensor:
        v = value.detach().cpu().double().reshape(self.num_envs, -1)
        if v.shape[1] != dim or not torch.isfinite(v).all():
            raise ValueError(
                f"layout {name} must be finite with shape ({self.num_envs}, {dim}), "
                f"got {tuple(value.shape)}"
            )
        return v

    def validate_action(self, action: torch.Tensor) -> torch.Tensor:
        """Returns ``action`` as float ``(B, 8)`` clipped to ``[-1, 1]`` (MuJoCo's ctrlrange).

        Raises:
            ValueError: wrong shape, or a non-finite torque.
        """
        if action.shape != (self.num_envs, N_MOTORS):
            if action.numel() != self.num_envs * N_MOTORS:
                raise ValueError(
                    f"action of shape {tuple(action.shape)}: expected ({self.num_envs}, {N_MOTORS}) "
                    "motor torques"
                )
            action = action.reshape(self.num_envs, N_MOTORS)
        if not torch.isfinite(action).all():
            bad = action[~torch.isfinite(action)][0].item()
            raise ValueError(f"action holds {bad}: expected finite motor torques in [-1, 1]")
        return action.clamp(-1.0, 1.0)

    def advance(self, action: torch.Tensor, active: torch.Tensor | None = None) -> None:
        """``frame_skip`` physics steps of the active rows with torques ``action`` (B, 8)."""
        self.step_reward.zero_()
        if active is None:
            rows, n = None, self.num_envs
        else:
            rows = active.cpu().nonzero().squeeze(-1)
            n = rows.numel()
            if n == 0:
                return
            rows = None if n == self.num_envs else rows
        a = action.detach().cpu().double()
        self._control[:, :, :N_MOTORS] = a.numpy()[:, None]
        a = a if rows is None else a[rows]
        control = self._control if rows is None else self._control[rows.numpy()]
        state0 = self._state if rows is None else self._state[rows.numpy()]
        rows_t = torch.arange(self.num_envs) if rows is None else rows
        if self.center_cost:
            before = self._center_distance(rows_t)
        out = self._out[:n]
        self._pool.rollout(
            self._model_list[:n], self._datas, state0, control, control_spec=_CONTROL,
            skip_checks=True,
            nstep=self.frame_skip, state=out,
        )  # fmt: skip
        if rows is None:
            self._state[:] = out[:, -1]
        else:
            self._state[rows.numpy()] = out[:, -1]
        reward = self.progress_reward * self._update_progress(rows_t)
        if self.center_cost:
            reward = reward - self.center_cost * (self._center_distance(rows_t) - before)
        if self.ctrl_cost:
            reward = reward - self.ctrl_cost * (a**2).sum(-1)
        self.step_reward[rows_t] = (reward + self.alive_bonus).float()

    def goal(self) -> torch.Tensor:
        """Torso over the goal tile (the last tile of the path)."""
        return (self.tile_index == self.n_tiles - 1).to(self.device)

    def failed(self) -> torch.Tensor:
        """The ant has fallen off the path (torso below ``fall_height``) or, with
        ``upright_min``, tipped over (the cosine of the torso's tilt below it)."""
        q = torch.from_numpy(self._state[:, self._qpos_at : self._qpos_at + 7])
        failed = q[:, 2] < self.fall_height
        if self.upright_min is not None:
            # z component of the torso's up axis, from its quaternion (w, x, y, z)
            up = 1.0 - 2.0 * (q[:, 4] ** 2 + q[:, 5] ** 2)
            failed |= up < self.upright_min
        return failed.to(self.device)

    def reward(self, goal: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        """Reward of the last step: progress (and control cost), goal bonus, fall penalty (and,
        with ``fall_forfeits_progress``, the episode's progress reward taken back)."""
        penalty = self.fall_penalty
        if self.fall_forfeits_progress:
            gained = (self.progress - self.start_progress).float().to(self.device)
            penalty = penalty + self.progress_reward * gained
        bonus = self.goal_bonus * goal.float() - penalty * failed.float()
        return self.step_reward.to(self.device) + bonus

    def observe(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        rows = None if rows is None else rows.cpu()
        st = torch.from_numpy(self._state if rows is None else self._state[rows.numpy()])
        qpos = st[:, self._qpos_at : self._qvel_at]
        qvel = st[:, self._qvel_at : self._qvel_at + self.nv]
        cell, offset, _ = self._locate(rows)
        w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
        yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        tiles = self.tiles if rows is None else self.tiles[rows]
        # each path tile within the window marks its cell there (i east, j north: i * 5 + j);
        # the others (padding included) go to a spare column, dropped (paths never overlap)
        rel = tiles - cell[:, None, :] + WINDOW // 2  # (n, T, 2)
        inside = ((rel >= 0) & (rel < WINDOW)).all(-1)
        at = torch.where(inside, rel[..., 0] * WINDOW + rel[..., 1], WINDOW * WINDOW)
        window = torch.zeros(len(at), WINDOW * WINDOW + 1, dtype=st.dtype)
        window = window.scatter_(1, at, 1.0)[:, : WINDOW * WINDOW]
        obs = torch.cat(
            [qpos[:, 2:], qvel, offset, torch.cos(yaw)[:, None], torch.sin(yaw)[:, None], window],
            1,
        )
        return {"observation": obs.to(device=self.device, dtype=self.obs_dtype)}

    # ------------------------------------------------------------------ explicit state
    def physics_state(self) -> TensorDict:
        """``qpos`` (B, 15) and ``qvel`` (B, 14) of every row (float64 copies)."""
        st = torch.from_numpy(self._state.copy())
        return TensorDict(
            {
                "qpos": st[:, self._qpos_at : self._qvel_at],
                "qvel": st[:, self._qvel_at : self._qvel_at + self.nv],
            },
            batch_size=self.batch_size,
        )

    def set_physics_state(
        self,
        qpos: torch.Tensor,
        qvel: torch.Tensor | None = None,
        rows: torch.Tensor | Sequence[int] | None = None,
    ) -> None:
        """Moves the ants of ``rows`` (default: all) to ``qpos`` / ``qvel`` (one row each).

        The path coordinate is recomputed at the new place (held if it is off the path), so the
        next step's progress reward counts only the motion of that step (a teleport is not
        progress).

        Examples:
            >>> env = CliffEnv(batch_size=[1], seed=0)
            >>> _ = env.reset()
            >>> q = env.physics_state()["qpos"]
            >>> q[:, 2] = -5.0  # below the tiles
            >>> env.set_physics_state(q)
            >>> bool(env.failed()[0])
            True
        """
        rows = torch.arange(self.num_envs) if rows is None else torch.as_tensor(rows).reshape(-1)
        n = rows.numel()
        qpos = torch.as_tensor(qpos).detach().cpu().double().reshape(n, -1)
        if qpos.shape[1] != self.nq or not torch.isfinite(qpos).all():
            raise ValueError(f"qpos must be finite with shape ({n}, {self.nq})")
        idx = rows.numpy()
        self._state[idx, self._qpos_at : self._qvel_at] = qpos.numpy()
        if qvel is not None:
            qvel = torch.as_tensor(qvel).detach().cpu().double().reshape(n, -1)
            if qvel.shape[1] != self.nv or not torch.isfinite(qvel).all():
                raise ValueError(f"qvel must be finite with shape ({n}, {self.nv})")
            self._state[idx, self._qvel_at : self._qvel_at + self.nv] = qvel.numpy()
        # a teleport pays no progress, so fall_forfeits_progress must not take it back either
        self.start_progress[rows] += self._update_progress(rows)

    def tile_centers(self, index: int = 0) -> torch.Tensor:
        """World xy (metres) of the tiles of row ``index``, start first, goal last."""
        return self.tiles[index, : self.n_tiles[index]].double() * self.tile_size

    # ------------------------------------------------------------------ runtime state
    def runtime_state(self) -> dict[str, torch.Tensor]:
        state = super().runtime_state()
        state["physics"] = self.qstate.clone()
        return state

    def load_runtime_state(self, state: dict[str, torch.Tensor]) -> None:
        physics = state.get("physics")
        if physics is None or tuple(physics.shape) != self._state.shape:
            raise ValueError(
                f"runtime state 'physics' has shape "
                f"{None if physics is None else tuple(physics.shape)}, expected {self._state.shape}"
            )
        super().load_runtime_state(state)
        self._state[:] = physics.cpu().double().numpy()
        self._place_tiles(torch.arange(self.num_envs))

    # ------------------------------------------------------------------ rendering
    def _get_renderer(self, width: int, height: int):
        if not (0 < width <= 1280 and 0 < height <= 1280):
            raise ValueError(f"frame size {width}x{height}: expected 1..1280 pixels per side")
        if self._renderer is not None and (self._renderer.width, self._renderer.height) == (
            width,
            height,
        ):
            return self._renderer
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._render_model = copy.copy(self.model)
        self._render_data = mujoco.MjData(self._render_model)
        try:
            self._renderer = mujoco.Renderer(self._render_model, height, width)
        except Exception as e:  # no GL platform: AttributeError, FatalError, RuntimeError ...
            gl = os.environ.get("MUJOCO_GL")
            which = f"MUJOCO_GL={gl!r}" if gl else "MUJOCO_GL unset (glfw, which needs a display)"
            raise RuntimeError(
                f"CliffEnv rendering needs an offscreen OpenGL backend, and {which} gave none "
                f"({type(e).__name__}: {e}). Set MUJOCO_GL=egl (GPU or Mesa EGL) or "
                "MUJOCO_GL=osmesa (software; needs libOSMesa) before Python imports mujoco."
            ) from e
        return self._renderer

    def render_rgb(self, index: int = 0, width: int = 480, height: int = 480) -> torch.Tensor:
        """uint8 ``(H, W, 3)`` frame of row ``index``: its path from above and at an angle.

        Needs an offscreen GL backend (``MUJOCO_GL=egl`` or ``osmesa``). Without one, this
        raises the error below; the physics needs no GL. (A ``MUJOCO_GL`` naming a backend whose
        library is missing, e.g. ``osmesa`` without libOSMesa, makes ``import mujoco`` itself
        fail, and with it ``torchrl.envs``, before this module loads.)

        Raises:
            RuntimeError: no GL backend, with what to set.
        """
        if not 0 <= index < self.num_envs:
            raise IndexError(f"row {index} outside 0..{self.num_envs - 1}")
        renderer = self._get_renderer(width, height)
        m, d, t0, n = self._render_model, self._render_data, self._tile0, int(self.n_tiles[index])
        m.geom_rgba[t0 : t0 + self.rules.max_tiles] = TILE_RGBA
        m.geom_rgba[t0], m.geom_rgba[t0 + n - 1] = START_RGBA, GOAL_RGBA
        d.mocap_pos[:] = self.tile_positions(torch.tensor([index]))[0]
        mujoco.mj_setState(m, d, self._state[index], _FULL)
        mujoco.mj_forward(m, d)
        centers = self.tile_centers(index).numpy()
        lo, hi = centers.min(0), centers.max(0)
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]
        cam.distance = 1.6 * float(max(hi - lo)) + 3.0 * self.tile_size
        cam.azimuth, cam.elevation = 90.0, -60.0
        renderer.update_scene(d, camera=cam)
        return torch.from_numpy(renderer.render().copy())

    def render(self, mode: str = "rgb_array", index: int = 0):
        """``"rgb_array"``: uint8 ``(H, W, 3)`` frame of row ``index``."""
        if mode != "rgb_array":
            raise ValueError(f"render mode {mode!r} unknown; expected 'rgb_array'")
        return self.render_rgb(index)

"""The cliff world's MuJoCo model: the ant above a maximal set of mocap tiles.

**The robot.** The standard 8-motor ant of Gymnasium's ``Ant-v5`` (``assets/cliff_ant.xml``:
same bodies, joints, gears, RK4 integrator, 0.01 s timestep; frame skip 5, so one env step is
0.05 s). The action is the 8 motor torques in ``[-1, 1]``.

**The tiles.** One compiled ``MjModel`` serves every env. It holds a fixed, maximal set of
``1 + L_max * max_len`` tiles, each a box geom of its own mocap body: an env's tile positions
are its mocap positions (``mjSTATE_MOCAP_POS``), handed to ``mujoco.rollout`` with the torques
as part of each step's control, and a reset only rewrites that env's row of them (the unused
tiles are parked far away). The tiles collide with the ant's geoms and never with each other
(``contype="0"``); one body per tile gives each tile its own bounding box in the broadphase,
so only the tiles under the ant reach the narrowphase. The model's ``statistic`` extent is
fixed, or the parked tiles would push the camera's clip planes out of reach.

**Stepping.** ``mujoco.rollout.Rollout`` with a persistent thread pool (``n_threads``, default:
every core this process may use) steps the active envs for ``frame_skip`` physics steps in C,
outside the GIL, all with the one model; no Python loop runs per env or per physics step. The
full physics state (``mjSTATE_FULLPHYSICS``) of every env is one float64 array. Rollouts start
each env step with a zero solver warm start (``mujoco.rollout``'s rule), which makes every
step a pure function of the state and the action, whatever the threading.
"""

from __future__ import annotations

import importlib.resources
import os

import mujoco

__all__ = ["ant_mjcf", "default_threads", "N_MOTORS", "FRAME_SKIP"]

N_MOTORS = 8
FRAME_SKIP = 5  # as Gymnasium's Ant
TILE_THICKNESS = 0.5  # metres below the top face z = 0
PARK = 1.0e4  # unused tiles sit here, far from every path
FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
CTRL = mujoco.mjtState.mjSTATE_CTRL.value
# each step's control: the torques, then every tile's position (the env's mocap positions)
CONTROL = CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS.value

TILE_RGBA = (0.55, 0.55, 0.6, 1.0)
START_RGBA = (0.35, 0.55, 0.85, 1.0)
GOAL_RGBA = (0.9, 0.75, 0.2, 1.0)

_TILES_MARK = "    <!-- TILES -->"
_STATISTIC_MARK = "  <!-- STATISTIC -->\n"


def ant_xml() -> str:
    """The packaged MJCF template (``assets/cliff_ant.xml``), with its two markers."""
    return (importlib.resources.files(__package__) / "assets" / "cliff_ant.xml").read_text()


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
    xml = ant_xml()
    if _TILES_MARK not in xml or _STATISTIC_MARK not in xml:
        raise RuntimeError("assets/cliff_ant.xml lacks its TILES or STATISTIC marker")
    return xml.replace(_TILES_MARK, tiles, 1).replace(_STATISTIC_MARK, extent, 1)


def default_threads() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1

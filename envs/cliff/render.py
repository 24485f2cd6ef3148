"""Drawing of the cliff world: offscreen MuJoCo frames of a row's path and ant, and annotated
frames (the task, the sketch and the current subtask beside the view)."""

from __future__ import annotations

import copy
import os

import mujoco
import torch

from ..render import ICON_PX, annotate_frames, kind_icons, sketch_view
from .physics import FULL, GOAL_RGBA, START_RGBA, TILE_RGBA

__all__ = ["render_rgb", "render_frames", "get_renderer"]

_LIT = 1.47  # the tiles' colours in the view are their rgba times this (the scene's lighting)
_SKY = (20, 28, 40)  # the view's background, behind the ant's legend mark


def get_renderer(env, width: int, height: int):
    if not (0 < width <= 1280 and 0 < height <= 1280):
        raise ValueError(f"frame size {width}x{height}: expected 1..1280 pixels per side")
    if env._renderer is not None and (env._renderer.width, env._renderer.height) == (
        width,
        height,
    ):
        return env._renderer
    if env._renderer is not None:
        env._renderer.close()
        env._renderer = None
    env._render_model = copy.copy(env.model)
    env._render_data = mujoco.MjData(env._render_model)
    try:
        env._renderer = mujoco.Renderer(env._render_model, height, width)
    except Exception as e:  # no GL platform: AttributeError, FatalError, RuntimeError ...
        gl = os.environ.get("MUJOCO_GL")
        which = f"MUJOCO_GL={gl!r}" if gl else "MUJOCO_GL unset (glfw, which needs a display)"
        raise RuntimeError(
            f"CliffEnv rendering needs an offscreen OpenGL backend, and {which} gave none "
            f"({type(e).__name__}: {e}). Set MUJOCO_GL=egl (GPU or Mesa EGL) or "
            "MUJOCO_GL=osmesa (software; needs libOSMesa) before Python imports mujoco."
        ) from e
    return env._renderer


def render_rgb(env, index: int = 0, width: int = 480, height: int = 480) -> torch.Tensor:
    """uint8 ``(H, W, 3)`` frame of row ``index``: its path from above and at an angle.

    Needs an offscreen GL backend (``MUJOCO_GL=egl`` or ``osmesa``). Without one, this
    raises the error below; the physics needs no GL. (A ``MUJOCO_GL`` naming a backend whose
    library is missing, e.g. ``osmesa`` without libOSMesa, would make ``import mujoco`` itself
    fail inside PyOpenGL; :func:`torchrl_sketch.envs.gl.check_gl_backend` reports it with the
    fix when the package is imported, before TorchRL is.)

    Raises:
        RuntimeError: no GL backend, with what to set.
    """
    if not 0 <= index < env.num_envs:
        raise IndexError(f"row {index} outside 0..{env.num_envs - 1}")
    renderer = get_renderer(env, width, height)
    m, d, t0, n = env._render_model, env._render_data, env._tile0, int(env.n_tiles[index])
    m.geom_rgba[t0 : t0 + env.tile_slots] = TILE_RGBA
    start = int(env.start_tile[index])
    m.geom_rgba[t0 + start], m.geom_rgba[t0 + n - 1] = START_RGBA, GOAL_RGBA
    d.mocap_pos[:] = env.tile_positions(torch.tensor([index]))[0]
    mujoco.mj_setState(m, d, env._state[index], FULL)
    mujoco.mj_forward(m, d)
    centers = env.tile_centers(index).numpy()
    lo, hi = centers.min(0), centers.max(0)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]
    cam.distance = 1.6 * float(max(hi - lo)) + 3.0 * env.tile_size
    cam.azimuth, cam.elevation = 90.0, -60.0
    renderer.update_scene(d, camera=cam)
    return torch.from_numpy(renderer.render().copy())


def render_frames(env, width: int = 480, height: int = 480) -> torch.Tensor:
    """Annotated uint8 frames ``(n, H, W, 3)`` of every row: the view of :func:`render_rgb`, and
    beside it the task, the sketch (one direction per path segment) with the current subtask
    highlighted, and a legend of the tiles. ``env`` is a :class:`CliffEnv` or a sketch layer
    over one (which knows the sketch pointer). Needs an offscreen GL backend, as
    :func:`render_rgb` does; the rows are rendered one after the other.
    """
    world, tasks, sketches, steps, length = sketch_view(env)
    view = torch.stack([render_rgb(world, i, width, height) for i in range(world.num_envs)])
    lit = (torch.tensor([START_RGBA[:3], TILE_RGBA[:3], GOAL_RGBA[:3]]) * 255 * _LIT).clamp(max=255)
    colors = torch.cat([lit.round(), torch.tensor([_SKY])]).to(torch.uint8)
    tiles = kind_icons(colors, ICON_PX, ["block"] * 3 + ["full"], ["", "", "", "×"])
    legend = [("start tile", tiles[0]), ("path tile", tiles[1]), ("goal tile", tiles[2]),
              ("the ant (agent)", tiles[3])]  # fmt: skip
    status = [f"step {int(s)}" for s in env.steps.cpu()]
    return annotate_frames(view, tasks, sketches, steps, legend=legend, status=status,
                           max_sketch_len=length)  # fmt: skip

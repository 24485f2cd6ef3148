"""The sketch-augmented worlds behind Gymnasium's API (arXiv 1611.01796, §3, §4.2).

Two Gymnasium classes over one batched :class:`~torchrl_sketch.SketchEnv` (or
:class:`~torchrl_sketch.ContinuousSketchEnv` for the cliff world):

- :class:`SketchGymEnv`, a ``gymnasium.Env``: the batched env with one row;
- :class:`SketchVectorEnv`, a ``gymnasium.vector.VectorEnv``: the batched env with
  ``num_envs`` rows, stepped by one batched call (no loop over sub-environments).

Registered as ``torchrl_sketch/Craft-v0``, ``torchrl_sketch/Maze-v0`` and
``torchrl_sketch/Cliff-v0`` when this module is imported (:func:`register_envs`), so that
``gymnasium.make`` gives the single env and ``gymnasium.make_vec`` the vector env; the form
``gymnasium.make("torchrl_sketch.gymnasium_env:torchrl_sketch/Craft-v0")`` imports it first.

Observation: a ``Dict`` of the sketch layer's observation entries as numpy arrays, spaces made
from their TorchRL specs (:func:`spec_to_space`): ``"observation"`` (the world's features; a
``Box`` whose bounds are its spec's, ``(-inf, inf)`` for the worlds' Unbounded ones), ``"task"``
(``Discrete``: index into ``task_names``), ``"sketch"`` (``MultiDiscrete``: the task's symbol
indices padded with ``n_symbols``), ``"sketch_step"`` (``Discrete``) and ``"symbol"``
(``Discrete``: the current subtask). The layer's bookkeeping goes to ``info`` instead:
``"success"`` (the task was completed at this step: the 0/1 goal reward of ``reward_on``) and
``"force_stop"`` (the subtask cap is reached: the next action is replaced by STOP).

Action: ``Discrete(|A| + 1)`` for the grid worlds (the world's actions, then STOP); for the cliff
world ``Dict(action=Box(-1, 1, (8,)), stop=Discrete(2))``, ``stop=1`` being STOP.

Vector autoreset: ``AutoresetMode.SAME_STEP`` (the default, TorchRL's ``step_and_maybe_reset``: a
finished row returns its next episode's first observation, its last one in
``info["final_obs"]`` and its last info in ``info["final_info"]``) or ``AutoresetMode.DISABLED``
(finished rows wait for ``reset(options={"reset_mask": mask})``). ``NEXT_STEP`` is refused: the
batched world steps every row in one call, and a row cannot sit a step out.

The batched env behind both classes (:func:`make_batched`), its spaces (:func:`spec_to_space`)
and the conversions between numpy data and its tensordicts are in
:mod:`torchrl_sketch.gymnasium_bridge`; their names are importable from here too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from torchrl_sketch.envs import CliffEnv, TaskWorld
from torchrl_sketch.gymnasium_bridge import CONTINUOUS_OPTIONS as CONTINUOUS_OPTIONS
from torchrl_sketch.gymnasium_bridge import INFO_KEYS as INFO_KEYS
from torchrl_sketch.gymnasium_bridge import LAYER_OPTIONS as LAYER_OPTIONS
from torchrl_sketch.gymnasium_bridge import WORLDS, _Bridge, make_batched, spec_to_space

__all__ = [
    "WORLDS",
    "ENV_IDS",
    "SketchGymEnv",
    "SketchVectorEnv",
    "make_batched",
    "spec_to_space",
    "register_envs",
]

ENV_IDS = {name: f"torchrl_sketch/{name.capitalize()}-v0" for name in WORLDS}


def _masked(info: Mapping[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """``info`` in a vector env's layout: each entry beside its ``_key`` mask."""
    out = {}
    for k, v in info.items():
        out[k], out[f"_{k}"] = np.where(mask, v, np.zeros_like(v)), mask.copy()
    return out


def _check_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise TypeError(
            f"seed={seed!r}: expected one int >= 0 (the batched world has one generator) or None"
        )
    return int(seed)


def _render_modes(world: str) -> list[str]:
    return ["rgb_array"] if WORLDS[world] is CliffEnv else ["rgb_array", "ansi"]


def _fps(world: TaskWorld) -> float:
    model = getattr(world, "model", None)  # a MuJoCo world: one env step is frame_skip steps
    return 4.0 if model is None else 1.0 / (model.opt.timestep * world.frame_skip)


def _check_render_mode(render_mode: str | None, world: str) -> None:
    if render_mode is not None and render_mode not in _render_modes(world):
        raise ValueError(
            f"render_mode={render_mode!r} unknown for {world!r}; expected None or one of "
            f"{_render_modes(world)}"
        )


# ---------------------------------------------------------------------------- Gymnasium
class SketchGymEnv(gymnasium.Env):
    """One sketch-augmented world as a ``gymnasium.Env`` (the batched env with one row).

    Args:
        world: ``"craft"``, ``"maze"`` or ``"cliff"``.
        render_mode: ``None``, ``"rgb_array"`` or (grid worlds) ``"ansi"``.
        tasks: the task names to run (one name or a list); ``None``: all.
        device: the world's device.
        **options: the sketch layer's and the world's options (see :func:`make_batched`).

    ``reset(options={"task": name_or_index})`` starts the episode on that task (drawn
    uniformly otherwise). ``info``: ``success`` and ``force_stop`` (see the module docstring).

    Examples:
        >>> env = SketchGymEnv("craft", tasks="make plank")
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs), env.action_space
        (['observation', 'sketch', 'sketch_step', 'symbol', 'task'], Discrete(6))
        >>> obs, reward, terminated, truncated, info = env.step(5)  # STOP: the next subtask
        >>> int(obs["sketch_step"]), info
        (1, {'success': False, 'force_stop': False})
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(
        self,
        world: str = "craft",
        render_mode: str | None = None,
        *,
        tasks: str | Sequence[str] | None = None,
        device: torch.device | str | None = None,
        **options: Any,
    ) -> None:
        self._core = _Bridge(make_batched(world, 1, tasks=tasks, device=device, **options))
        _check_render_mode(render_mode, world)
        self.sketch_env = self._core.env
        self.render_mode = render_mode
        self.metadata = {
            "render_modes": _render_modes(world),
            "render_fps": _fps(self.sketch_env.world),
        }
        self.observation_space = self._core.obs_space
        self.action_space = self._core.action_space
        self.task_names, self.symbols = self.sketch_env.task_names, self.sketch_env.symbols

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        seed = _check_seed(seed)
        super().reset(seed=seed)
        self._core.seed(seed, self.np_random)
        self._core.reset(options, allowed=("task",))
        td = self._core.td
        return self._core.single_obs(td), {"success": False, "force_stop": bool(td["force_stop"])}

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if self._core.td is None:
            raise RuntimeError("call reset() before step()")
        out = self.sketch_env.step(self._core.action_td(action, batched=False))
        self._core.td = nxt = out["next"]
        info = {k: bool(v[0]) for k, v in self._core.info(nxt).items()}
        return (
            self._core.single_obs(nxt),
            float(nxt["reward"]),
            bool(nxt["terminated"]),
            bool(nxt["truncated"]),
            info,
        )

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            return None
        frame = self.sketch_env.render(self.render_mode, 0)
        return frame if isinstance(frame, str) else np.asarray(frame)

    def close(self) -> None:
        self.sketch_env.close()


class SketchVectorEnv(VectorEnv):
    """``num_envs`` sketch-augmented worlds as a ``gymnasium.vector.VectorEnv``: one batched
    env, one tensor step per call.

    Args:
        num_envs: number of worlds.
        world: ``"craft"``, ``"maze"`` or ``"cliff"``.
        autoreset_mode: ``AutoresetMode.SAME_STEP`` (default) or ``AutoresetMode.DISABLED``
            (or their values, ``"SameStep"``, ``"Disabled"``); see the module docstring.
        render_mode: ``None``, ``"rgb_array"`` or (grid worlds) ``"ansi"``: ``render()`` gives
            one frame per env.
        tasks: the task names to run (one name or a list); ``None``: all.
        device: the world's device.
        **options: the sketch layer's and the world's options (see :func:`make_batched`).

    ``reset(seed=s)`` seeds the one generator of the batch (rows draw different episodes from
    it). Reset options: ``"task"`` (a name or index, or one per env) and ``"reset_mask"`` (bool
    ``(num_envs,)``: reset only those rows).

    Examples:
        >>> envs = SketchVectorEnv(4, "craft")
        >>> obs, info = envs.reset(seed=0)
        >>> obs["observation"].shape, envs.action_space
        ((4, 1024), MultiDiscrete([6 6 6 6]))
        >>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        >>> reward.shape, terminated.dtype
        ((4,), dtype('bool'))
    """

    def __init__(
        self,
        num_envs: int = 1,
        world: str = "craft",
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        render_mode: str | None = None,
        tasks: str | Sequence[str] | None = None,
        device: torch.device | str | None = None,
        **options: Any,
    ) -> None:
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.NEXT_STEP:
            raise ValueError(
                "autoreset_mode=NEXT_STEP is not supported: the batched world steps every row in "
                "one call, so a finished row cannot sit the next step out; use SAME_STEP (the "
                "default) or DISABLED"
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: expected a positive int")
        core = _Bridge(make_batched(world, num_envs, tasks=tasks, device=device, **options))
        _check_render_mode(render_mode, world)
        self._core, self.sketch_env, self.num_envs = core, core.env, num_envs
        self.autoreset_mode, self.render_mode = mode, render_mode
        self.metadata = {
            "render_modes": _render_modes(world),
            "render_fps": _fps(self.sketch_env.world),
            "autoreset_mode": mode,
        }
        self.single_observation_space = core.obs_space
        self.single_action_space = core.action_space
        self.observation_space = batch_space(core.obs_space, num_envs)
        self.action_space = batch_space(core.action_space, num_envs)
        self.task_names, self.symbols = self.sketch_env.task_names, self.sketch_env.symbols

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        seed = _check_seed(seed)
        super().reset(seed=seed)
        self._core.seed(seed, self.np_random)
        rows = self._core.reset(options, allowed=("task", "reset_mask"))
        td = self._core.td
        info = {"success": np.zeros(self.num_envs, dtype=bool),
                "force_stop": td["force_stop"].cpu().numpy()}  # fmt: skip
        return self._core.obs(td), _masked(info, rows)

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        core = self._core
        if core.td is None:
            raise RuntimeError("call reset() before step()")
        inp = core.action_td(actions, batched=True)
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        if same_step:  # finished rows are reset in the same call (RowResetMixin: those rows only)
            out, core.td = self.sketch_env.step_and_maybe_reset(inp)
        else:
            out = self.sketch_env.step(inp)
            core.td = self.sketch_env.step_mdp(out)
        last = out["next"]
        reward = last["reward"].squeeze(-1).cpu().numpy().astype(np.float64)
        terminated = last["terminated"].squeeze(-1).cpu().numpy()
        truncated = last["truncated"].squeeze(-1).cpu().numpy()
        step_info = core.info(last)
        done = terminated | truncated if same_step else np.zeros(self.num_envs, dtype=bool)
        # as Gymnasium's vectorizers do, a reset row reports the first state of its new episode
        now = {
            "success": step_info["success"] & ~done,
            "force_stop": core.td["force_stop"].cpu().numpy(),
        }
        info = _masked(now, np.ones(self.num_envs, dtype=bool))
        if done.any():
            rows = np.flatnonzero(done)
            final = core.obs(last, rows)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for j, i in enumerate(rows):  # Gymnasium's layout: one observation dict per row
                final_obs[i] = {k: v[j] for k, v in final.items()}
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = _masked(step_info, done), done.copy()
        return core.obs(core.td), reward, terminated, truncated, info

    def render(self) -> tuple[np.ndarray | str, ...] | None:
        if self.render_mode is None:
            return None
        frames = (self.sketch_env.render(self.render_mode, i) for i in range(self.num_envs))
        return tuple(f if isinstance(f, str) else np.asarray(f) for f in frames)

    def close_extras(self, **kwargs: Any) -> None:
        self.sketch_env.close()


# ---------------------------------------------------------------------------- registration
def register_envs() -> None:
    """Registers ``torchrl_sketch/Craft-v0``, ``Maze-v0`` and ``Cliff-v0`` (once) with both
    entry points: ``gymnasium.make`` gives a :class:`SketchGymEnv`, ``gymnasium.make_vec`` a
    :class:`SketchVectorEnv` (``vectorization_mode="sync"`` or ``"async"``: Gymnasium's own
    vectorizers over single envs)."""
    for world, env_id in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=f"{__name__}:SketchGymEnv",
                vector_entry_point=f"{__name__}:SketchVectorEnv",
                kwargs={"world": world},
            )


register_envs()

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
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, TensorSpec

from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv, TaskWorld
from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv

__all__ = [
    "WORLDS",
    "ENV_IDS",
    "SketchGymEnv",
    "SketchVectorEnv",
    "make_batched",
    "spec_to_space",
    "register_envs",
]

WORLDS: dict[str, type[TaskWorld]] = {"craft": CraftEnv, "maze": MazeEnv, "cliff": CliffEnv}
ENV_IDS = {name: f"torchrl_sketch/{name.capitalize()}-v0" for name in WORLDS}
#: sketch-layer options (the rest go to the world's constructor)
LAYER_OPTIONS = ("max_steps", "max_subtask_steps", "reward_on")
CONTINUOUS_OPTIONS = ("quit_is_failure", "quit_penalty")
#: the layer's observation entries reported in ``info`` rather than in the observation
INFO_KEYS = ("success", "force_stop")
_HIDDEN = ("subtask_steps", *INFO_KEYS)
_SET_BY_LAYER = ("self", "batch_size", "device", "seed", "max_steps")


def make_batched(
    world: str = "craft",
    num_envs: int = 1,
    *,
    tasks: str | Sequence[str] | None = None,
    device: torch.device | str | None = None,
    **options: Any,
) -> SketchEnv:
    """The batched sketch env behind the Gymnasium classes: ``num_envs`` rows of ``world``.

    Args:
        world: ``"craft"``, ``"maze"`` or ``"cliff"``.
        num_envs: number of rows.
        tasks: the task names to run (one name or a list); ``None``: every task of the world.
        device: where the world's tensors live (observations come back as numpy arrays).
        **options: the sketch layer's ``max_steps``, ``max_subtask_steps``, ``reward_on``
            (and for the cliff ``quit_is_failure``, ``quit_penalty``); any other option goes to
            the world's constructor (e.g. ``rules``, ``obs_dtype`` as a dtype or its name,
            ``backend`` for craft, ``n_threads`` or ``frame_skip`` for the cliff). Defaults are
            the layer's and the world's own.

    Returns:
        A :class:`SketchEnv` (a :class:`ContinuousSketchEnv` for the cliff world).

    Raises:
        ValueError: an unknown world, task or option, naming it and the valid ones.

    Examples:
        >>> env = make_batched("maze", 4, tasks=["LL", "LD"], max_steps=50)
        >>> env.batch_size, env.task_names, env.max_steps
        (torch.Size([4]), ['LL', 'LD'], 50)
    """
    if world not in WORLDS:
        raise ValueError(f"unknown world {world!r}; expected one of {sorted(WORLDS)}")
    cls = WORLDS[world]
    continuous = cls is CliffEnv
    layer_names = LAYER_OPTIONS + (CONTINUOUS_OPTIONS if continuous else ())
    world_names = [p for p in inspect.signature(cls.__init__).parameters if p not in _SET_BY_LAYER]
    unknown = sorted(set(options) - set(layer_names) - set(world_names))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for world {world!r}; options: tasks, device, "
            f"{', '.join(layer_names)} (sketch layer), {', '.join(world_names)} (world)"
        )
    layer = {k: v for k, v in options.items() if k in layer_names}
    kwargs = {k: v for k, v in options.items() if k not in layer_names}
    if isinstance(kwargs.get("obs_dtype"), str):  # the config's spelling: "float32", "uint8"
        dtype = getattr(torch, kwargs["obs_dtype"], None)
        if not isinstance(dtype, torch.dtype):
            raise ValueError(f"obs_dtype={kwargs['obs_dtype']!r} is not a torch dtype name")
        kwargs["obs_dtype"] = dtype
    w = cls(batch_size=[num_envs], device=device, seed=0, **kwargs)
    sketches = w.rules.sketches
    names = list(sketches) if tasks is None else [tasks] if isinstance(tasks, str) else list(tasks)
    missing = [t for t in names if t not in sketches]
    if missing or not names:
        what = f"unknown task(s) {missing}" if missing else "tasks=[] leaves nothing to run"
        raise ValueError(f"{what}; the {world} tasks: {list(sketches)}")
    table = {t: sketches[t] for t in names}
    layer_cls = ContinuousSketchEnv if continuous else SketchEnv
    return layer_cls(w, table, **layer)


# ---------------------------------------------------------------------------- spaces
def _numpy_dtype(dtype: torch.dtype) -> np.dtype:
    try:
        return torch.empty(0, dtype=dtype).numpy().dtype
    except TypeError:
        raise ValueError(
            f"{dtype} has no numpy dtype; pick obs_dtype float32, float16 or uint8"
        ) from None


def spec_to_space(spec: TensorSpec) -> spaces.Space:
    """The Gymnasium space of one row of a batched TorchRL spec (its first dimension dropped)."""
    shape = tuple(spec.shape[1:])
    dtype = _numpy_dtype(spec.dtype)
    if isinstance(spec, Categorical):  # Binary included (n = 2)
        n = int(spec.space.n)
        if not shape:
            return spaces.Discrete(n)
        return spaces.MultiDiscrete(np.full(shape, n), dtype=dtype)
    if isinstance(spec, Bounded):
        low, high = (b[0].cpu().numpy().astype(dtype) for b in (spec.space.low, spec.space.high))
        return spaces.Box(low, high, shape, dtype)
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return spaces.Box(info.min, info.max, shape, dtype)
    return spaces.Box(-np.inf, np.inf, shape, dtype)


# ---------------------------------------------------------------------------- the bridge
class _Bridge:
    """What both Gymnasium classes share: the batched env, its spaces and the conversions
    between numpy data and its tensordicts."""

    def __init__(self, env: SketchEnv) -> None:
        self.env, self.n = env, env.num_envs
        self.continuous = isinstance(env, ContinuousSketchEnv)
        obs = env.observation_spec
        self.keys = sorted(k for k in obs.keys() if k not in _HIDDEN and k not in env.carry)
        self.obs_space = spaces.Dict({k: spec_to_space(obs[k]) for k in self.keys})
        self.discrete_keys = [
            k for k in self.keys if isinstance(self.obs_space[k], spaces.Discrete)
        ]
        if self.continuous:
            torque = env.full_action_spec["action"]
            self.action_space = spaces.Dict(action=spec_to_space(torque), stop=spaces.Discrete(2))
        else:
            self.action_space = spaces.Discrete(env.n_actions)
        self.seeded = False
        self.td: TensorDictBase | None = None  # the current observation, for partial resets

    # -------------------------------------------------------------- seeding and resets
    def seed(self, seed: int | None, np_random: np.random.Generator) -> None:
        """Seeds the world's generator with ``seed``; a first reset without one draws it from
        ``np_random`` (Gymnasium's entropy-seeded generator)."""
        if seed is None and self.seeded:
            return
        if seed is None:
            seed = int(np_random.integers(2**62))
        self.env.set_seed(int(seed), static_seed=True)
        self.seeded = True

    def task_index(self, task: Any) -> int:
        names = self.env.task_names
        if isinstance(task, str):
            if task not in names:
                raise ValueError(f"unknown task {task!r}; this env's tasks: {names}")
            return names.index(task)
        if isinstance(task, bool | np.bool_) or not isinstance(task, int | np.integer):
            raise TypeError(f"task {task!r}: expected a task name or an index 0..{len(names) - 1}")
        if not 0 <= task < len(names):
            raise ValueError(f"task {task} outside 0..{len(names) - 1} ({names})")
        return int(task)

    def reset(self, options: Mapping[str, Any] | None, allowed: Sequence[str]) -> np.ndarray:
        """Resets the rows of ``options["reset_mask"]`` (all by default, and at the first reset)
        to the tasks of ``options["task"]`` (drawn by default); returns the rows reset (bool)."""
        options = dict(options or {})
        unknown = sorted(set(options) - set(allowed))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; expected any of {list(allowed)}")
        n, dev = self.n, self.env.device
        rows = np.ones(n, dtype=bool)
        if options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"])
            if mask.dtype != np.bool_ or mask.shape != (n,) or not mask.any():
                raise ValueError(
                    f"reset_mask of dtype {mask.dtype} and shape {mask.shape}: expected a bool "
                    f"array of shape ({n},) with at least one True"
                )
            if self.td is not None:  # the first reset starts every row
                rows = mask.copy()
        task = options.get("task")
        if task is not None:
            many = not isinstance(task, str) and np.ndim(task) > 0
            index = [self.task_index(t) for t in task] if many else [self.task_index(task)] * n
            if len(index) != n:
                raise ValueError(f"{len(index)} tasks given: expected one per env ({n}) or one")
            task = torch.tensor(index, device=dev)
        if rows.all():
            inp = None if task is None else TensorDict({"task": task}, batch_size=[n], device=dev)
            self.td = self.env.reset(inp)
            return rows
        # only these rows: the others keep their state and observation
        reset = torch.as_tensor(rows, device=dev)
        inp = self.td.clone(False).set("_reset", reset[:, None])
        if task is None:  # the current "task" entries must not be read as requested tasks
            self.td = self.env.reset(inp, select_reset_only=True)
        else:
            self.td = self.env.reset(inp.set("task", torch.where(reset, task, self.td["task"])))
        return rows

    # -------------------------------------------------------------- actions
    def _array(self, value: Any, what: str, shape: tuple, kinds: str, expected: str) -> np.ndarray:
        a = np.asarray(value)
        if a.dtype.kind not in kinds:
            raise TypeError(f"{what} {value!r} of dtype {a.dtype}: expected {expected}")
        if a.shape != shape:
            raise ValueError(f"{what} of shape {a.shape}: expected shape {shape} ({expected})")
        return a

    def _indices(self, value: Any, what: str, n: int, shape: tuple, meaning: str) -> torch.Tensor:
        expected = f"one of 0..{n - 1} ({meaning})"
        a = self._array(value, what, shape, "iuf", expected)
        bad = (a < 0) | (a >= n) | ((a != np.round(a)) if a.dtype.kind == "f" else False)
        if bad.any():
            at = np.flatnonzero(bad)[0]
            where = f" (env {at})" if shape else ""
            raise ValueError(f"{what} {a.reshape(-1)[at]:g}{where} is not {expected}")
        return torch.as_tensor(a.reshape(self.n), dtype=torch.long, device=self.env.device)

    def action_td(self, action: Any, batched: bool) -> TensorDict:
        """The step input of ``action`` (one env's, or with ``batched`` one per env)."""
        lead = (self.n,) if batched else ()
        what = "actions" if batched else "action"
        if not self.continuous:
            n = self.env.n_actions
            meaning = f"0..{n - 2} the world's actions, {n - 1} STOP"
            a = self._indices(action, what, n, lead, meaning)
            return TensorDict({"action": a}, batch_size=[self.n], device=self.env.device)
        if not isinstance(action, Mapping) or set(action) != {"action", "stop"}:
            got = sorted(action) if isinstance(action, Mapping) else type(action).__name__
            raise ValueError(
                f"{what} {got}: expected a dict with 'action' (torques, shape {(*lead, 8)}) "
                f"and 'stop' (0 go, 1 STOP, shape {lead})"
            )
        dim = self.action_space["action"].shape
        torque = self._array(action["action"], f"{what}['action']", (*lead, *dim), "iuf",
                             "motor torques in [-1, 1]")  # fmt: skip
        stop = self._indices(action["stop"], f"{what}['stop']", 2, lead, "0 go, 1 STOP")
        torque = torch.as_tensor(torque, dtype=torch.float32, device=self.env.device)
        return TensorDict(
            {"action": torque.reshape(self.n, *dim), "stop": stop},
            batch_size=[self.n],
            device=self.env.device,
        )

    # -------------------------------------------------------------- observations and info
    def obs(self, td: TensorDictBase, rows: Any = None) -> dict[str, np.ndarray]:
        """Numpy arrays of the observation entries of ``td`` (of its rows ``rows``: numpy
        indexing, which a busy CPU does not stall as torch's threaded gather can)."""
        out = {}
        for k in self.keys:
            a = td.get(k).cpu().numpy()
            out[k] = a if rows is None else a[rows]
        return out

    def single_obs(self, td: TensorDictBase) -> dict[str, Any]:
        obs = self.obs(td, 0)
        for k in self.discrete_keys:
            obs[k] = np.int64(obs[k])
        return obs

    def info(self, step: TensorDictBase) -> dict[str, np.ndarray]:
        """``success`` and ``force_stop`` of a step's output (``"next"``): the 0/1 goal reward
        the layer pays (the continuous layer's ``success`` entry, its reward being shaped)."""
        success = step["success"] if self.continuous else step["reward"].squeeze(-1) != 0
        return {"success": success.cpu().numpy(), "force_stop": step["force_stop"].cpu().numpy()}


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

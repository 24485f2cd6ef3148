"""The batched sketch env behind the Gymnasium classes of :mod:`torchrl_sketch.gymnasium_env`.

:func:`make_batched` builds it from a world's name and options, :func:`spec_to_space` gives the
Gymnasium space of one row of its TorchRL specs, and ``_Bridge`` holds what both Gymnasium
classes share: the batched env, its spaces, seeding and (partial) resets, and the conversions
between numpy data and its tensordicts. :mod:`torchrl_sketch.gymnasium_env` re-exports the names
here.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, TensorSpec

from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv, TaskWorld
from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv

__all__ = ["WORLDS", "make_batched", "spec_to_space"]

WORLDS: dict[str, type[TaskWorld]] = {"craft": CraftEnv, "maze": MazeEnv, "cliff": CliffEnv}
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
            ``backend`` or ``n_threads`` for craft, ``n_threads`` or ``frame_skip`` for the
            cliff). Defaults are the layer's and the world's own.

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

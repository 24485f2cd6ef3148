"""Cliff world (Andreas, Klein & Levine 2017, arXiv 1611.01796, §4.2, Fig. 2b).

:class:`CliffEnv` wires the world's pieces together: its paths as data (``rules.py``), the
MuJoCo model and its stepping (``physics.py``, ``assets/cliff_ant.xml``), the path geometry
(``paths.py``), the reward table and terms (``reward.py``), the start states beyond the paper's
(``starts.py``), reading and setting the ants' physics state (``state.py``) and drawing
(``render.py``).

**Observation** ``"observation"`` (float32, 56):

- ``[0, 13)`` ``qpos[2:]``: torso height, torso quaternion (w, x, y, z), 8 joint angles;
- ``[13, 27)`` ``qvel``: torso linear and angular velocity, 8 joint velocities;
- ``[27, 29)`` torso offset from the centre of the tile under it, in tiles (``[-0.5, 0.5)``);
- ``[29, 31)`` heading: ``cos`` and ``sin`` of the torso yaw (0 = facing east);
- ``[31, 56)`` 5x5 window of the tile grid around the tile under the torso: index
  ``i * 5 + j`` is 1 if the tile ``(cx + i - 2, cy + j - 2)`` is on the path (``i`` east,
  ``j`` north; entry 12 is the tile under the torso itself).

**Reward**: the terms of :class:`CliffReward` (see :mod:`.reward`). **Termination**: at the goal
tile, or when the ant has fallen: its torso below ``fall_height`` or, with ``upright_min`` set,
tilted past that cosine (0: lying on its side, the usual point of no return: it cannot right
itself, so its episode ends there instead of idling to the time limit). ``truncated`` after
``max_steps``.

The sketch layer for this world is :class:`torchrl_sketch.sketch.ContinuousSketchEnv`
(the continuous ``"action"`` plus a separate discrete ``"stop"``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, TensorSpec, Unbounded

from ..base import TaskWorld
from . import render as cliff_render
from .paths import PathGeometry
from .physics import CONTROL, FRAME_SKIP, FULL, N_MOTORS, ant_mjcf, default_threads
from .reward import CliffReward, RewardTerms
from .rules import CliffRules, load_cliff_rules
from .starts import StartStates
from .state import PhysicsState

__all__ = ["CliffEnv"]

WINDOW = 5  # side of the tile window in the observation


class CliffEnv(PathGeometry, RewardTerms, StartStates, PhysicsState, TaskWorld):
    """Batched cliff world (paper §4.2) over MuJoCo, as a stateful TorchRL environment.

    Every row is one ant on its own path of tiles; see the module docstring for the MJCF, the
    observation layout and the reward. Stand-alone, the env pays the shaped reward and
    terminates at the goal or at a fall; wrap it in
    :class:`torchrl_sketch.sketch.ContinuousSketchEnv` for the sketch-augmented MDP.

    Args:
        batch_size: number of envs, ``[n]`` with ``n >= 1``.
        rules: a :class:`CliffRules`, a path to a paths YAML file, or ``None`` for the paper's.
        device: device of the observation, reward and done tensors (physics runs on the CPU).
        max_steps: stand-alone time limit, in env steps of 0.05 s.
        seed: seed of the generator (paths, segment lengths and initial-state noise).
        n_threads: physics threads (``mujoco.rollout`` pool); ``None``: every usable core.
        frame_skip: physics steps per env step.
        reward: the weights of the reward terms, a :class:`CliffReward` or a mapping of its
            fields; ``None``: the defaults.
        fall_height: torso height (metres; tile tops are at 0) below which the ant has fallen.
        reset_noise: scale of the initial-state noise (Ant-v5's ``reset_noise_scale``): uniform
            on ``qpos``, Gaussian on ``qvel``.
        obs_dtype: dtype of ``"observation"`` (float32 or float64).
        upright_min: if set, the ant has also fallen (``terminated``, the fall penalty) when
            the cosine of its torso's tilt drops below it (0: on its side; -1: never).
        start_yaw, start_offset, start_speed, start_tail: training aids beyond the paper (all
            0: its start): the start's yaw spread (radians), position spread (tiles), speed
            (m/s) and the tiles behind it; see :mod:`.starts`.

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

    layout_keys = ("segment_lengths", "qpos", "qvel")
    _has_frame_skip = True  # frame_skip is physics steps per env step, done here (no transform)
    _state_names = (
        "task", "steps", "tiles", "n_tiles", "tile_dir", "progress", "start_progress", "tile_index",
        "step_reward", "start_tile",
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
        reward: CliffReward | Mapping | None = None,
        fall_height: float = -0.25,
        reset_noise: float = 0.1,
        obs_dtype: torch.dtype = torch.float32,
        upright_min: float | None = None,
        start_yaw: float = 0.0,
        start_offset: float = 0.0,
        start_speed: float = 0.0,
        start_tail: int = 0,
    ) -> None:
        self._init_starts(start_yaw, start_offset, start_speed, start_tail)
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
        self.reward_config = CliffReward.of(reward)
        self.fall_height, self.reset_noise = float(fall_height), float(reset_noise)
        self.upright_min = None if upright_min is None else float(upright_min)
        self.tile_size = r.tile_size
        self.tile_slots = r.max_tiles + self.start_tail  # the path's tiles and a tail behind it
        B, T, L = self.num_envs, self.tile_slots, r.max_sketch_len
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
        if m.nmocap != T or mujoco.mj_stateSize(m, CONTROL) != N_MOTORS + 3 * T:
            raise RuntimeError(f"cliff MJCF has {m.nmocap} mocap tiles, expected {T}")
        self._parked = m.body_pos[m.geom_bodyid[self._tile0 : self._tile0 + T]].copy()
        # per env and physics step: torques (written each step), tile positions (at resets)
        self._control = np.zeros((B, self.frame_skip, N_MOTORS + 3 * T))
        self._control[:, :, N_MOTORS:] = self._parked.reshape(-1)
        self._model_list = [m] * B  # rollout with skip_checks takes one model per env
        self._datas = [mujoco.MjData(m) for _ in range(n_threads)]
        self._pool = mujoco.rollout.Rollout(nthread=0 if n_threads == 1 else n_threads)
        self.nq, self.nv = m.nq, m.nv
        self.nstate = mujoco.mj_stateSize(m, FULL)
        self._qpos_at = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)  # state = t|qpos|qvel
        self._qvel_at = self._qpos_at + m.nq
        d = self._datas[0]
        mujoco.mj_resetData(m, d)
        state0 = np.zeros(self.nstate)
        mujoco.mj_getState(m, d, state0, FULL)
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
        self.start_tile = torch.zeros(B, dtype=torch.long)  # path index of the start (the tail's)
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

    # ------------------------------------------------------------------ the world contract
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
        qpos, qvel, tail, turn = self._draw_starts(qpos, qvel)  # the training aids, if any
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
        tiles, n_tiles, tile_dir, start = self._build_paths(task, lengths, tail, turn)
        self.tiles[rows], self.n_tiles[rows], self.tile_dir[rows] = tiles, n_tiles, tile_dir
        self.start_tile[rows] = start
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
        """Returns ``action`` as float ``(B, 8)`` clipped to ``[-1, 1]``, as MuJoCo's
        ``ctrlrange`` clips the motors' controls (a torque of 1.7 acts as 1.0).

        Raises:
            TypeError: not a tensor, or bool or complex torques.
            ValueError: the wrong number of entries, another device, or a non-finite torque
                (naming its row).
        """
        if not isinstance(action, torch.Tensor):
            raise TypeError(
                f"action must be a tensor of motor torques, got {type(action).__name__}"
            )
        if action.numel() != self.num_envs * N_MOTORS:
            raise ValueError(
                f"action of shape {tuple(action.shape)}: expected ({self.num_envs}, {N_MOTORS}) "
                "motor torques"
            )
        if action.device != self.device:
            raise ValueError(f"action on {action.device}: expected the env's device {self.device}")
        if action.dtype == torch.bool or action.is_complex():
            raise TypeError(f"action of dtype {action.dtype}: expected real motor torques")
        action = action.reshape(self.num_envs, N_MOTORS)
        finite = torch.isfinite(action)
        if not finite.all():
            row = int((~finite).nonzero()[0, 0])
            bad = action[~finite][0].item()
            raise ValueError(
                f"action holds {bad} (row {row}): expected finite motor torques in [-1, 1]"
            )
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
        w = self.reward_config
        if w.center:
            before = self._center_distance(rows_t)
        out = self._out[:n]
        self._pool.rollout(
            self._model_list[:n], self._datas, state0, control, control_spec=CONTROL,
            skip_checks=True,
            nstep=self.frame_skip, state=out,
        )  # fmt: skip
        if rows is None:
            self._state[:] = out[:, -1]
        else:
            self._state[rows.numpy()] = out[:, -1]
        reward = self._reward_progress(self._update_progress(rows_t))
        if w.center:
            reward = reward - self._cost_center(before, self._center_distance(rows_t))
        if w.ctrl:
            reward = reward - self._cost_ctrl(a)
        self.step_reward[rows_t] = (reward + self._reward_alive()).float()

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
        """Reward of the last step: the step's terms (progress, centre shaping, control cost,
        alive bonus), the goal bonus where ``goal``, the fall penalty where ``failed``."""
        bonus = self._reward_goal(goal) - self._cost_fall(failed)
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
    def tile_centers(self, index: int = 0) -> torch.Tensor:
        """World xy (metres) of the tiles of row ``index`` in path order: the tail behind the
        start (``start_tile`` of them, from its far end), the start, ..., the goal."""
        return self.tiles[index, : self.n_tiles[index]].double() * self.tile_size

    # ------------------------------------------------------------------ runtime state
    def runtime_state(self) -> dict[str, torch.Tensor]:
        state = super().runtime_state()
        state["physics"] = self.qstate.clone()
        return state

    def load_runtime_state(self, state: dict[str, torch.Tensor]) -> None:
        if "start_tile" not in state:  # a state saved before tails existed: every start at 0
            state = {**state, "start_tile": torch.zeros(self.num_envs, dtype=torch.long)}
        physics = state.get("physics")
        if physics is None or tuple(physics.shape) != self._state.shape:
            raise ValueError(
                f"runtime state 'physics' has shape "
                f"{None if physics is None else tuple(physics.shape)}, expected {self._state.shape}"
            )
        super().load_runtime_state(state)
        self._state[:] = physics.cpu().double().numpy()
        self._place_tiles(torch.arange(self.num_envs))

    def render_rgb(self, index: int = 0, width: int = 480, height: int = 480) -> torch.Tensor:
        """uint8 ``(H, W, 3)`` frame of row ``index``: its path from above and at an angle.

        Needs an offscreen GL backend (``MUJOCO_GL=egl`` or ``osmesa``); see
        :func:`.render.render_rgb`.

        Raises:
            RuntimeError: no GL backend, with what to set.
        """
        return cliff_render.render_rgb(self, index, width, height)

    def render(self, mode: str = "rgb_array", index: int = 0):
        """``"rgb_array"``: uint8 ``(H, W, 3)`` frame of row ``index``."""
        if mode != "rgb_array":
            raise ValueError(f"render mode {mode!r} unknown; expected 'rgb_array'")
        return self.render_rgb(index)

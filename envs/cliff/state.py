"""Reading and setting the ants' physics state of the cliff world.

:class:`PhysicsState` is a base of :class:`~torchrl_sketch.envs.CliffEnv`: it reads and writes
the host's physics state (``_state``, float64 ``(B, nstate)``, ``qpos`` at ``_qpos_at`` and
``qvel`` at ``_qvel_at``) and keeps the path coordinate in step with a teleport.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict

__all__ = ["PhysicsState"]


class PhysicsState:
    """``physics_state`` / ``set_physics_state`` over the host's state arrays."""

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
            >>> from torchrl_sketch.envs import CliffEnv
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

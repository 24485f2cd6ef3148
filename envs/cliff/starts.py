"""Start states beyond the paper's, as training aids for the hand-over at a corner.

:class:`StartStates` is a base of :class:`~torchrl_sketch.envs.CliffEnv`. With its options at
0 (the default) every ant starts as the paper's: facing east, standing, in the middle of the
start tile, with nothing behind it. The options spread the start in yaw, position and speed,
and put a tail of tiles behind the start (laid out in ``paths.py``), so that a subpolicy also
starts as it takes over from another at a corner. Every draw comes after the world's other
draws, so a world with the options off keeps its random stream. Evaluation worlds leave them off
(``make_world(..., evaluation=True)``).
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["StartStates"]


class StartStates:
    """Spread start states and start tails over the host's generator ``rng``."""

    def _init_starts(self, yaw: float, offset: float, speed: float, tail: int) -> None:
        for name, value, hi in (("start_yaw", yaw, np.pi), ("start_offset", offset, 0.5),
                                ("start_speed", speed, np.inf)):  # fmt: skip
            if not 0.0 <= float(value) <= hi:
                raise ValueError(f"{name}={value}: expected a number in [0, {hi:g}]")
        if isinstance(tail, bool) or int(tail) != tail or tail < 0:
            raise ValueError(f"start_tail={tail}: expected a whole number of tiles >= 0")
        self.start_yaw, self.start_offset = float(yaw), float(offset)
        self.start_speed, self.start_tail = float(speed), int(tail)

    def _draw_starts(self, qpos: torch.Tensor, qvel: torch.Tensor):
        """``(qpos, qvel, tail, turn)``: the drawn start state spread as the options ask, and
        each row's tail length and the way it came in (None without a tail)."""
        if self.start_yaw or self.start_offset or self.start_speed:
            qpos, qvel = self._spread_starts(qpos, qvel)
        if not self.start_tail:
            return qpos, qvel, None, None
        n, rng = qpos.shape[0], self.rng
        tail = torch.randint(0, self.start_tail + 1, (n,), generator=rng, device=rng.device)
        turn = torch.randint(0, 3, (n,), generator=rng, device=rng.device)
        return qpos, qvel, tail.cpu(), turn.cpu()

    def _spread_starts(self, qpos: torch.Tensor, qvel: torch.Tensor):
        """The torso turned by a uniform yaw in ``[-start_yaw, start_yaw]``, moved by a uniform
        offset of up to ``start_offset`` tiles along each axis, and pushed at a uniform planar
        speed in ``[0, start_speed]`` m/s in a uniform direction."""
        n = qpos.shape[0]
        v = torch.rand(n, 5, generator=self.rng, device=self.rng.device, dtype=torch.float64)
        v = v.cpu()
        qpos, qvel = qpos.clone(), qvel.clone()
        half = self.start_yaw * (2 * v[:, 0] - 1) / 2  # the yaw's half angle
        w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
        c, s = torch.cos(half), torch.sin(half)  # (c, 0, 0, s) * (w, x, y, z)
        qpos[:, 3:7] = torch.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], 1)
        qpos[:, 0:2] += self.start_offset * self.tile_size * (2 * v[:, 1:3] - 1)
        speed, angle = self.start_speed * v[:, 3], 2 * np.pi * v[:, 4]
        qvel[:, 0] += speed * torch.cos(angle)
        qvel[:, 1] += speed * torch.sin(angle)
        return qpos, qvel

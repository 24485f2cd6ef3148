"""Path geometry of the cliff world: where the torso is on its path, and the tiles' places.

:class:`PathGeometry` is a base of :class:`~torchrl_sketch.envs.CliffEnv`: it reads the host's
physics state (``_state``, float64 ``(B, nstate)``) and path state (``tiles``, ``n_tiles``,
``tile_dir``, ``progress``, ``tile_index``) and writes the tile positions into the control
(``_control``) that ``mujoco.rollout`` takes each step.
"""

from __future__ import annotations

import numpy as np
import torch

from .physics import N_MOTORS, TILE_THICKNESS

__all__ = ["PathGeometry"]


class PathGeometry:
    """Batched path geometry over the host's path state (all on the CPU)."""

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
        T = self.tile_slots
        pos = self.tiles[rows].double() * self.tile_size
        valid = torch.arange(T)[None, :] < self.n_tiles[rows][:, None]
        pos = torch.cat([pos, torch.full((*pos.shape[:2], 1), -TILE_THICKNESS / 2)], -1).numpy()
        pos = np.where(valid.numpy()[..., None], pos, self._parked)
        self._control[rows.numpy(), :, N_MOTORS:] = pos.reshape(rows.numel(), 1, 3 * T)

    def _build_paths(
        self,
        task: torch.Tensor,
        lengths: torch.Tensor,
        tail: torch.Tensor | None = None,
        turn: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Tiles (n, slots, 2), tile counts (n,), path directions (n, slots, 2) and start
        indices (n,) of new paths: with ``tail`` (n,) tiles behind the start, come along the
        first segment's direction (``turn`` 0) or one of its perpendiculars (1: left, 2:
        right); the start tile stays at the origin."""
        tiles, count, dirs = self._task_paths(task, lengths)
        n, K = task.numel(), self.start_tail
        if K == 0:
            return tiles, count, dirs, torch.zeros(n, dtype=torch.long)
        if tail is None:  # no tail drawn: every start at the tail's slot, the tail empty
            tail = turn = torch.zeros(n, dtype=torch.long)
        d1 = self._task_steps[task][:, 0]
        left = torch.stack([-d1[:, 1], d1[:, 0]], 1)
        came = torch.stack([d1, left, -left], 1)[torch.arange(n), turn]  # the way in
        j = torch.arange(K, 0, -1)  # K tiles back, ..., 1 tile back
        back = -j[None, :, None] * came[:, None, :]  # (n, K, 2), the far end first
        on_path = (back[:, :, None, :] == tiles[:, None, :, :]).all(-1).any(-1)  # far tiles: no
        tail = torch.where((on_path & (j[None, :] <= tail[:, None])).any(1), 0, tail)
        far = self._far.expand(n, K, 2)
        cand = torch.cat([back, tiles, far], 1)
        cand_dir = torch.cat(
            [came.float()[:, None, :].expand(n, K, 2), dirs, torch.zeros(n, K, 2)], 1
        )
        index = ((K - tail)[:, None] + torch.arange(self.tile_slots)[None, :])[..., None]
        tiles = cand.gather(1, index.expand(-1, -1, 2))
        dirs = cand_dir.gather(1, index.expand(-1, -1, 2))
        return tiles, count + tail, dirs, tail

    def _task_paths(
        self, task: torch.Tensor, lengths: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The tasks' own paths from the origin: tiles (n, max_tiles, 2), tile counts (n,) and
        path directions (n, max_tiles, 2)."""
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

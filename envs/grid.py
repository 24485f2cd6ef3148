"""What the two grid worlds (crafting, maze) share beyond the world contract: text maps for
every row and the ``render`` modes (an RGB frame or an ANSI text view)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

__all__ = ["GridViews"]


class GridViews:
    """Mixin for a :class:`~torchrl_sketch.envs.TaskWorld` with ``render_rgb(cell_px)`` (frames
    of every row) and ``render_text(index, color)``."""

    num_envs: int

    def _parse_maps(self, maps: Sequence[str] | str, parse: Callable[[str], dict]) -> list[dict]:
        """``parse`` of one text map for every row, or of one map per row."""
        maps = [maps] * self.num_envs if isinstance(maps, str) else list(maps)
        if len(maps) != self.num_envs:
            raise ValueError(f"got {len(maps)} text maps for {self.num_envs} envs")
        return [parse(m) for m in maps]

    def render(self, mode: str = "rgb_array", index: int = 0) -> torch.Tensor | str:
        """``"rgb_array"``: uint8 ``(H, W, 3)`` frame of row ``index``; ``"ansi"``: its text view."""
        if mode == "rgb_array":
            return self.render_rgb()[index]
        if mode == "ansi":
            return self.render_text(index, color=True)
        raise ValueError(f"render mode {mode!r} unknown; expected 'rgb_array' or 'ansi'")

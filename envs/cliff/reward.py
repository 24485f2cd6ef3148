"""The cliff world's reward: one table of weights (:class:`CliffReward`) and one term each.

Per env step the world pays ``progress * (phi' - phi)``, where ``phi`` is the torso's coordinate
along the path in tiles (``k + u . d_k`` on the path's ``k``-th tile, ``u`` the torso's offset
from the tile centre and ``d_k`` the direction of the path at that tile; held while the torso is
off the path); minus ``center`` times the change of the torso's distance to the path's centre
line; minus ``ctrl * |a|^2``; plus ``alive``; plus ``goal`` when the torso is over the goal tile;
minus ``fall`` when the ant has fallen (``terminated`` both). With ``fall_forfeits_progress`` a
fall also takes back the progress reward of the episode so far. The defaults pay 0.1 per tile
of progress (at most 0.9 over a whole path), +1 at the goal, -1 for a fall, nothing else.

Progress and centre shaping are potential-based (Ng et al., 1999; undiscounted): a walk that
ends back where it started is paid nothing for them in total, and with
``fall_forfeits_progress`` a fall returns ``-fall`` however far the ant got, so diving forward
earns nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import torch

__all__ = ["CliffReward", "RewardTerms"]


@dataclass(frozen=True)
class CliffReward:
    """Weights of the cliff world's reward terms (per env step).

    Examples:
        >>> CliffReward(progress=60.0, goal=100.0).fall
        1.0
        >>> CliffReward(center=-1.0)
        Traceback (most recent call last):
        ...
        ValueError: CliffReward center=-1.0: expected a finite number >= 0
    """

    progress: float = 0.1
    """Reward per tile of progress along the path (the change of the path coordinate)."""
    goal: float = 1.0
    """Reward for reaching the goal tile (terminates)."""
    fall: float = 1.0
    """Penalty for falling off the path or tipping over (terminates)."""
    ctrl: float = 0.0
    """Weight of the control cost ``|a|^2`` (Ant-v5 uses 0.5)."""
    alive: float = 0.0
    """Reward per simulated env step (Ant-v5's healthy reward)."""
    center: float = 0.0
    """Weight of the potential-based shaping towards the path's centre line (tiles)."""
    fall_forfeits_progress: bool = False
    """Whether a fall also takes back the progress reward paid in the episode so far."""

    _NON_NEGATIVE = ("center",)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "fall_forfeits_progress":
                if not isinstance(value, bool):
                    raise ValueError(f"CliffReward {f.name}={value!r}: expected true or false")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"CliffReward {f.name}={value!r}: expected a number")
            value = float(value)
            lower = " >= 0" if f.name in self._NON_NEGATIVE else ""
            if not math.isfinite(value) or (lower and value < 0):
                raise ValueError(f"CliffReward {f.name}={value!r}: expected a finite number{lower}")
            object.__setattr__(self, f.name, value)

    @classmethod
    def of(cls, reward: CliffReward | Mapping | None) -> CliffReward:
        """``reward`` as a :class:`CliffReward` (``None``: the defaults; a mapping: its fields).

        Raises:
            ValueError: a mapping with a key that is no field (naming the fields).
        """
        if reward is None:
            return cls()
        if isinstance(reward, cls):
            return reward
        if not isinstance(reward, Mapping):
            raise ValueError(f"reward={reward!r}: expected a CliffReward, a mapping or None")
        names = [f.name for f in fields(cls)]
        unknown = [k for k in reward if k not in names]
        if unknown:
            raise ValueError(f"unknown reward term(s) {unknown}; CliffReward has {names}")
        return cls(**reward)


class RewardTerms:
    """The reward terms of :class:`~torchrl_sketch.envs.CliffEnv`, one method each.

    The host holds ``reward_config`` (a :class:`CliffReward`), the path coordinates
    ``progress`` and ``start_progress`` (float64) and its ``device``.
    """

    reward_config: CliffReward

    def _reward_progress(self, delta: torch.Tensor) -> torch.Tensor:
        """Progress along the path: ``delta`` the change of the path coordinate (float64)."""
        return self.reward_config.progress * delta

    def _cost_center(self, before: torch.Tensor, after: torch.Tensor) -> torch.Tensor:
        """Potential-based shaping: the change of the distance to the path's centre line."""
        return self.reward_config.center * (after - before)

    def _cost_ctrl(self, action: torch.Tensor) -> torch.Tensor:
        """Control cost of the torques ``action`` (float64 ``(n, 8)``)."""
        return self.reward_config.ctrl * (action**2).sum(-1)

    def _reward_alive(self) -> float:
        """Paid every simulated env step."""
        return self.reward_config.alive

    def _reward_goal(self, goal: torch.Tensor) -> torch.Tensor:
        """Paid where ``goal`` (bool ``(B,)``) holds."""
        return self.reward_config.goal * goal.float()

    def _cost_fall(self, failed: torch.Tensor) -> torch.Tensor:
        """Charged where ``failed`` (bool ``(B,)``): the fall penalty and, with
        ``fall_forfeits_progress``, the progress reward of the episode so far."""
        w = self.reward_config
        penalty = w.fall
        if w.fall_forfeits_progress:
            gained = (self.progress - self.start_progress).float().to(self.device)
            penalty = penalty + w.progress * gained
        return penalty * failed.float()

"""Stock TorchRL losses on sketch batches: forced STOPs dropped (arXiv 1611.01796, §3).

When a subtask reaches its step cap the sketch layer replaces the action taken in that state by
STOP and marks the state ``force_stop``. The recorded action was never executed, so no learner
may train on it: :class:`~torchrl_sketch.objectives.SketchActorCriticLoss` leaves such rows out
of every term (means over the kept rows). TorchRL's own losses (``A2CLoss``, ``ClipPPOLoss``,
...) average over every row they are given; :class:`DropForcedStops` hands them only the kept
rows, after the advantage has been computed on the time-ordered batch, so that they train on
exactly what ``SketchActorCriticLoss`` trains on.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs import Transform

__all__ = ["DropForcedStops"]


class DropForcedStops(Transform):
    """Keeps the transitions a learner may train on: those whose action no forced STOP replaced.

    The output is the kept rows, flattened: batch size ``[n_kept]`` for an input of any batch
    shape (``[T]``, ``[B, T]``, or an already flat ``[N]``), every entry (nested ones and
    ``"next"`` included) indexed alike. ``force_stop`` stays in (all false), so a
    :class:`~torchrl_sketch.objectives.SketchActorCriticLoss` on the output still trains on
    every row. The discrete and the continuous sketch layers write the same flag.

    Dropping rows breaks the time order that returns are computed along, so the advantage must
    be in the batch first; a stock loss handed a batch without it would estimate it on the
    dropped rows, silently wrong. Pass ``value_estimator`` to have it computed here.

    An all-forced batch gives batch size ``[0]``: nothing to train on. ``SketchActorCriticLoss``
    returns zero losses for it; a stock loss's mean over no rows is NaN, so skip that update
    (``if batch.numel() == 0``).

    Uses:

    - a callable: ``kept = DropForcedStops()(data)``;
    - a replay-buffer transform, ``ReplayBuffer(..., transform=DropForcedStops())``: ``extend``
      stores the kept rows only (``sample`` finds nothing left to drop);
    - a collector ``postproc``: ``Collector(..., postproc=DropForcedStops(value_estimator=
      loss.value_estimator))`` yields kept rows with their advantages.

    It changes the batch size, so it is no environment transform: appended to a
    ``TransformedEnv`` it raises at the first reset.

    Args:
        force_stop_key: the forced-STOP flag (bool, one per transition).
        advantage_key: the entry the value estimator writes, checked before rows are dropped;
            ``None`` skips the check (for a loss that needs no advantage, e.g. one-step TD).
        value_estimator: called (under ``torch.no_grad()``) on the time-ordered batch when the
            advantage is missing, e.g. ``loss.value_estimator``; ``None``: a missing advantage
            is an error.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> data = TensorDict(
        ...     {"force_stop": torch.tensor([[False, True], [True, False]]),
        ...      "advantage": torch.arange(4.0).reshape(2, 2, 1)},
        ...     batch_size=[2, 2],
        ... )
        >>> kept = DropForcedStops()(data)
        >>> kept.batch_size, kept["advantage"].flatten().tolist()
        (torch.Size([2]), [0.0, 3.0])
    """

    def __init__(
        self,
        force_stop_key: NestedKey = "force_stop",
        advantage_key: NestedKey | None = "advantage",
        value_estimator: Callable[[TensorDictBase], TensorDictBase] | None = None,
    ) -> None:
        super().__init__(in_keys=[force_stop_key], out_keys=[])
        self.force_stop_key = force_stop_key
        self.advantage_key = advantage_key
        # kept out of the module tree: a collector moves its postproc to the storing device,
        # and that must not move the critic the estimator holds
        self.__dict__["value_estimator"] = value_estimator

    def keep_mask(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The rows to keep (bool, ``tensordict.batch_size``): those not forced to STOP."""
        key = self.force_stop_key
        force = tensordict.get(key, None)
        if force is None:
            raise KeyError(
                f"DropForcedStops: no {key!r} in the batch (entries: "
                f"{sorted(map(str, tensordict.keys()))}); the sketch layer writes it in the "
                "observation; pass force_stop_key= if it is stored under another key"
            )
        if force.dtype != torch.bool:
            raise TypeError(f"DropForcedStops: {key!r} has dtype {force.dtype}, expected bool")
        event = force.shape[tensordict.ndim :]
        if event.numel() != 1:
            raise ValueError(
                f"DropForcedStops: {key!r} has shape {tuple(force.shape)}; expected one flag "
                f"per transition, shape {tuple(tensordict.batch_size)} (or with a trailing 1)"
            )
        return ~force.reshape(tensordict.batch_size)

    def _with_advantage(self, tensordict: TensorDictBase) -> TensorDictBase:
        key = self.advantage_key
        if key is None or tensordict.get(key, None) is not None:
            return tensordict
        if self.value_estimator is None:
            raise KeyError(
                f"DropForcedStops: no {key!r} in the batch. Compute it on the time-ordered batch "
                "first (e.g. `loss.value_estimator(data)` under torch.no_grad()) or pass "
                "value_estimator=: once forced STOPs are dropped the rows are no longer "
                "trajectories, and a stock loss would estimate the advantage on them"
            )
        with torch.no_grad():
            out = self.value_estimator(tensordict)
        tensordict = tensordict if out is None else out
        if tensordict.get(key, None) is None:
            raise KeyError(
                f"DropForcedStops: the value estimator wrote no {key!r}; set advantage_key= to "
                "the entry it writes"
            )
        return tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The kept rows of ``tensordict`` (advantage computed first), flattened."""
        keep = self.keep_mask(tensordict).reshape(-1)
        tensordict = self._with_advantage(tensordict)
        return tensordict.reshape(-1)[keep]

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        # ``ReplayBuffer.extend``: store the kept rows only
        return self.forward(tensordict)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError(
            "DropForcedStops changes the batch size and is no environment transform; use it on "
            "collected batches: called directly, as a replay-buffer transform or as a "
            "collector postproc"
        )

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(force_stop_key={self.force_stop_key!r}, "
            f"advantage_key={self.advantage_key!r})"
        )

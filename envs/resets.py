"""Partial resets whose cost grows with the rows reset, not with the batch.

TorchRL's ``EnvBase.reset`` merges a full-batch reset output into its input with
``torch.where`` over every key. :class:`RowResetMixin` (a base of every task world and of the
sketch layers) computes the observation of the reset rows only and copies it into the input's
tensors at those rows, reusing a *spare* copy of the last step's output where the world made
one in the same pass.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDict, TensorDictBase

__all__ = ["RowResetMixin", "reset_output"]


def reset_output(
    obs: Mapping[str, torch.Tensor],
    batch_size: Sequence[int] | torch.Size,
    device: torch.device | str | None,
) -> TensorDict:
    """A reset's output: the observation ``obs`` and all-false done flags.

    Args:
        obs: the observation tensors, batched over ``batch_size``.
        batch_size: the output's batch size (all rows, or only the rows reset).
        device: the output's device.

    Returns:
        ``{**obs, "done", "terminated", "truncated"}`` with bool ``(*batch_size, 1)`` zeros.
    """
    zeros = torch.zeros((*batch_size, 1), dtype=torch.bool, device=device)
    return TensorDict(
        {**obs, "done": zeros, "terminated": zeros.clone(), "truncated": zeros.clone()},
        batch_size=batch_size,
        device=device,
    )


class RowResetMixin:
    """Partial resets whose cost grows with the rows reset, not with the batch.

    TorchRL's ``reset`` merges a full-batch reset output into the input with ``torch.where``
    over every key. Through ``reset()`` (and so ``maybe_reset``/``step_and_maybe_reset`` and the
    collectors), a partial reset here computes observations for the reset rows only and copies
    them into fresh tensors at those rows; the tensors of the previous step (which the caller
    may still hold as ``"next"`` data) are never written. A direct ``_reset`` call, as
    ``TransformedEnv`` makes, gets the ordinary full-batch output.

    Subclasses call :meth:`_reset_output` at the end of their ``_reset``.

    A subclass may also hand over *spares* (:meth:`_observe_step`): for an output tensor of its
    last step, a second tensor with the same values that nothing else holds. The merge then
    writes the reset rows into the spare in place instead of copying the whole tensor; a spare
    is used only for the very tensor it was made for, unmodified since (its version counter),
    and only in the reset that follows that step. Where three spares in a row go unused (a
    ``TransformedEnv`` merges resets itself, for instance), no more are made.
    """

    _rows_only_reset = False
    _pending_rows: torch.Tensor | None = None
    _spares: dict | None = None
    _spare_misses = 0

    def _begin_step(self) -> bool:
        """Called at the start of each step: drops an unused spare; returns whether making
        spares still pays."""
        if self._spares is not None:
            self._spare_misses += 1
            self._spares = None
        return self._spare_misses < 3

    def _observe_step(self, world, done: torch.Tensor, want_spares: bool) -> dict:
        """The step's observation (``self._observe``); where rows are done and ``world`` can
        make spares, from ``world.observe_with_spares`` with the spares kept for the merge
        that follows."""
        if want_spares and world.spares_useful and bool(done.any()):
            pair = world.observe_with_spares()
            if pair is not None:
                obs = self._observe(world_obs=pair[0])
                self._spares = {k: (obs[k], obs[k]._version, v) for k, v in pair[1].items()}
                return obs
        return self._observe()

    def reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self._rows_only_reset = tensordict is not None
        try:
            return super().reset(tensordict, **kwargs)
        finally:
            self._rows_only_reset = False
            self._pending_rows = None

    def _reset_output(self, rows: torch.Tensor) -> TensorDictBase:
        """Reset output: the reset rows only when the caller's merge allows it, else all rows."""
        if self._rows_only_reset and rows.numel() < self.num_envs:
            self._pending_rows, obs, batch = rows, self._observe(rows), torch.Size([rows.numel()])
        else:
            obs, batch = self._observe(), self.batch_size
        return reset_output(obs, batch, self.device)

    def _reset_proc_data(self, tensordict, tensordict_reset):
        rows, self._pending_rows = self._pending_rows, None
        if rows is None:
            return super()._reset_proc_data(tensordict, tensordict_reset)
        keys = list(tensordict_reset.keys(True, True))
        present = set(tensordict.keys(True, True))
        if not all(k in present for k in keys):  # nothing to merge into: the full output
            self._rows_only_reset = False
            return super()._reset_proc_data(tensordict, self._reset_output(rows))
        tensordict.pop("_reset", None)
        spares, self._spares = self._spares or {}, None
        used = False
        for key in keys:
            cur, new = tensordict.get(key), tensordict_reset.get(key)
            spare = spares.get(key)
            if spare is not None and spare[0] is cur and spare[1] == cur._version:
                tensordict.set(key, spare[2].index_copy_(0, rows, new))
                used = True
            else:
                tensordict.set(key, cur.index_copy(0, rows, new))
        if spares:
            self._spare_misses = 0 if used else self._spare_misses + 1
        return tensordict

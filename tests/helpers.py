"""Helpers shared by the test folders."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def with_nonzeros(td: TensorDict, width: int | None = None) -> TensorDict:
    """Adds ``observation_index``/``observation_value`` as a world with ``emit_index`` writes
    them: each row's non-zero columns in ascending order, then padding (column 0, value 0)."""
    x = td["observation"]
    d = x.shape[-1]
    width = width or max(1, int((x != 0).sum(-1).max()))
    cols = torch.arange(d).expand_as(x)
    key = torch.where(x != 0, cols, d + cols).sort(-1).values[..., :width]
    pad = key >= d
    index = torch.where(pad, 0, key)
    value = torch.where(pad, 0.0, x.gather(-1, index).float())
    return td.set("observation_index", index).set("observation_value", value)

"""Helpers of the rendering tests: a batch of random grid worlds, the pixels of a cell, and
colour look-ups in an image."""

from __future__ import annotations

import torch

N_KINDS = 20
SIZE = 10
CELL = 12
EMPTY = N_KINDS


def cell_patch(
    img: torch.Tensor, x: int, y: int, height: int = SIZE, c: int = CELL
) -> torch.Tensor:
    """Pixels of cell (x, y) of one image (row 0 of the image is y = height - 1)."""
    r = (height - 1 - y) * c
    return img[r : r + c, x * c : (x + 1) * c]


def random_batch(batch: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    gen = torch.Generator().manual_seed(seed)
    grid = torch.randint(0, N_KINDS + 1, (batch, SIZE, SIZE), generator=gen)
    pos = torch.randint(0, SIZE, (batch, 2), generator=gen)
    direction = torch.randint(0, 4, (batch,), generator=gen)
    inv = torch.randint(0, 5, (batch, N_KINDS), generator=gen).float()
    mark = torch.rand(batch, SIZE, SIZE, generator=gen) < 0.1
    return grid, pos, direction, inv, mark


def has_color(img: torch.Tensor, rgb) -> bool:
    return bool((img == torch.tensor(rgb, dtype=torch.uint8)).all(-1).any())


def color_rows(img: torch.Tensor, rgb) -> torch.Tensor:
    """Indices of the image rows holding at least one pixel of colour ``rgb``."""
    return (img == torch.tensor(rgb, dtype=torch.uint8)).all(-1).any(-1).nonzero().squeeze(1)

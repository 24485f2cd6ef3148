"""A reset whose ``"_reset"`` mask selects no row changes nothing, in every world and sketch
layer (the maze's observation of zero rows used to fail in a reshape: "cannot reshape tensor
of 0 elements into shape [0, 14, -1]")."""

from __future__ import annotations

import pytest
import torch
from strategies import assert_rows_equal, per_row_state
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv

from torchrl_sketch import ContinuousSketchEnv, SketchEnv

B = 3
MAKERS = {
    "craft-torch": lambda: CraftEnv(batch_size=[B], seed=0, backend="torch"),
    "craft-numba": lambda: CraftEnv(batch_size=[B], seed=0, backend="numba"),
    "maze": lambda: MazeEnv(batch_size=[B], seed=0),
    "cliff": lambda: CliffEnv(batch_size=[B], seed=0, n_threads=1),
    "sketch-craft": lambda: SketchEnv(CraftEnv(batch_size=[B], seed=0)),
    "sketch-maze": lambda: SketchEnv(MazeEnv(batch_size=[B], seed=0)),
    "sketch-cliff": lambda: ContinuousSketchEnv(CliffEnv(batch_size=[B], seed=0, n_threads=1)),
}


@pytest.mark.parametrize("name", list(MAKERS))
def test_a_reset_of_no_rows_changes_nothing(name):
    env = MAKERS[name]()
    td = env.reset()
    before = per_row_state(env.runtime_state())
    td["_reset"] = torch.zeros(B, 1, dtype=torch.bool)
    out = env.reset(td.clone())
    rows = torch.arange(B)
    assert_rows_equal(before, per_row_state(env.runtime_state()), rows, name)
    assert_rows_equal(td.exclude("_reset"), out, rows, name)

"""The crafting world's non-zero feature indices (``CraftEnv(emit_index=True)``)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs
from torchrl_sketch.envs import CraftEnv
from torchrl_sketch.envs.craft import kernels
from torchrl_sketch.envs.craft import rules as craft_rules

from torchrl_sketch import SketchEnv

BACKENDS = ["torch"] + (["numba"] if kernels.HAVE_NUMBA else [])
KEYS = ("observation", "observation_index", "observation_value")


def dense_from_index(index: torch.Tensor, value: torch.Tensor, dim: int) -> torch.Tensor:
    """Scatters ``(index, value)`` rows back into dense float32 rows of width ``dim``."""
    return torch.zeros(index.shape[0], dim).scatter_add_(1, index.long(), value)


def check_index(env: CraftEnv, td: TensorDict) -> None:
    """Index and value reproduce the dense observation exactly, in ascending column order."""
    obs = td["observation"].reshape(-1, env.obs_dim)
    index = td["observation_index"].reshape(-1, env.index_width)
    value = td["observation_value"].reshape(-1, env.index_width)
    assert index.dtype == env.index_dtype == torch.int16 and value.dtype == torch.float32
    assert torch.equal(dense_from_index(index, value, env.obs_dim), obs.float())
    nnz = (obs != 0).sum(1)
    assert int(nnz.max()) <= env.index_width
    slot = torch.arange(env.index_width)[None, :]
    used = slot < nnz[:, None]
    assert torch.equal(value != 0, used)  # the non-zeros first, then padding
    assert (index[~used] == 0).all()
    rows, cols = obs.nonzero(as_tuple=True)
    assert torch.equal(index[used].long(), cols)  # nonzero()'s order: by row, columns ascending
    assert torch.equal(value[used], obs[rows, cols].float())


def test_index_width_is_the_bound_of_the_non_zeros():
    env = CraftEnv(batch_size=[1], seed=0, emit_index=True)
    ring = env._ring_feat.shape[1]
    assert env.index_width == 25 + env.n_interior + ring + env.n_kinds + 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_index_and_value_reproduce_the_observation(backend: str):
    env = CraftEnv(batch_size=[16], seed=2, backend=backend, emit_index=True, max_steps=7)
    td = env.reset()
    check_index(env, td)
    g = torch.Generator().manual_seed(0)
    for _ in range(30):  # resets every 7 steps: partial-reset merges (and spares) included
        td["action"] = torch.randint(0, env.n_actions, (16,), generator=g)
        data, td = env.step_and_maybe_reset(td)
        check_index(env, data["next"])
        check_index(env, td)


def many_kinds_rules(extra: int) -> dict:
    """The paper's rules with ``extra`` more grabbable kinds (past 63 kinds: the kernel's
    coarse view keeps a block's kinds and the empty kind's bit in words of 64 bits)."""
    data = yaml.safe_load((Path(craft_rules.__file__).parent.parent / "data" / "craft.yaml")
                          .read_text())  # fmt: skip
    data["kinds"] = [*data["kinds"], *(f"ore_{i}" for i in range(extra))]
    data["glyphs"] = {f"ore_{i}": chr(0x100 + i) for i in range(extra)}  # distinct, unused
    return data


def packed_layout(env: CraftEnv) -> TensorDict:
    """Two worlds whose interior cells each hold a kind other than their neighbours'."""
    r = env.rules
    kinds = [k for k in range(r.n_kinds) if k != r.kind(r.boundary)]
    grid = torch.full((2, 10, 10), r.kind(r.boundary), dtype=torch.long)
    for x in range(1, 9):
        for y in range(1, 9):  # every interior cell a different kind from its neighbours
            grid[:, x, y] = kinds[(x * 8 + y) % len(kinds)]
    pos = torch.tensor([[1, 1], [5, 4]])
    grid[0, 1, 1] = grid[1, 5, 4] = -1  # the agent's own cell is empty
    layout = TensorDict(
        {
            "grid": grid,
            "agent_pos": pos,
            "agent_dir": torch.tensor([0, 3]),
            "inventory": torch.arange(1, r.n_kinds + 1).float().expand(2, -1),
        },
        batch_size=[2],
    )
    return TensorDict({"layout": layout}, batch_size=[2])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_grid_packed_full_stays_within_the_width(backend: str):
    env = CraftEnv(batch_size=[2], seed=0, backend=backend, emit_index=True)
    td = env.reset(packed_layout(env))
    check_index(env, td)
    nnz = (td["observation"] != 0).sum(1)
    assert int(nnz.min()) > env.index_width - 30  # a tight case, not an empty one


# 32 kinds; 63 (the empty kind's bit is a word's sign bit); 64 and 80 (two words a block)
@pytest.mark.parametrize("extra", [12, 43, 44, 60])
def test_many_kinds_index_alike_on_both_backends(extra: int):
    envs = [CraftEnv(batch_size=[2], seed=0, backend=be, emit_index=True,
                     rules=many_kinds_rules(extra)) for be in BACKENDS]  # fmt: skip
    assert envs[0].n_kinds == 20 + extra
    tds = [env.reset(packed_layout(env)) for env in envs]
    for env, td in zip(envs, tds):
        check_index(env, td)
        K = env.n_kinds
        coarse = td["observation"][:, 25 * K : 50 * K].nonzero()[:, 1]
        assert (coarse % K >= min(K - 1, 64)).any()  # the top kinds, past the first word too
    for k in KEYS:
        assert torch.equal(tds[0][k], tds[-1][k]), k


def test_both_backends_emit_identical_tensors():
    if not kernels.HAVE_NUMBA:
        pytest.skip("numba not installed")
    a, b = (
        CraftEnv(batch_size=[32], seed=1, backend=be, emit_index=True, max_steps=5)
        for be in ("numba", "torch")
    )
    ta, tb = a.reset(), b.reset()
    g = torch.Generator().manual_seed(3)
    for _ in range(25):
        action = torch.randint(0, 5, (32,), generator=g)
        ta["action"], tb["action"] = action, action.clone()
        da, ta = a.step_and_maybe_reset(ta)
        db, tb = b.step_and_maybe_reset(tb)
        for k in KEYS:
            assert torch.equal(da["next", k], db["next", k]), k
            assert torch.equal(ta[k], tb[k]), k


@pytest.mark.parametrize("batch", [1, 8])
@pytest.mark.parametrize("backend", BACKENDS)
def test_specs_hold_with_emit_index(backend: str, batch: int):
    env = CraftEnv(batch_size=[batch], seed=0, backend=backend, emit_index=True)
    spec = env.observation_spec
    assert spec["observation_index"].shape == (batch, env.index_width)
    assert spec["observation_index"].space.high.max() == env.obs_dim - 1
    check_env_specs(env)
    check_env_specs(
        SketchEnv(CraftEnv(batch_size=[batch], seed=0, backend=backend, emit_index=True))
    )


def test_emit_index_is_off_by_default():
    env = CraftEnv(batch_size=[2], seed=0)
    assert set(env.reset().keys()) == {"observation", "task", "done", "terminated", "truncated"}
    assert "observation_index" not in env.observation_spec.keys()


@pytest.mark.parametrize("dtype", [torch.float32, torch.uint8])
@pytest.mark.parametrize("backend", BACKENDS)
def test_dense_false_emits_the_same_non_zeros_alone(backend: str, dtype):
    kw = {"seed": 1, "emit_index": True, "backend": backend, "obs_dtype": dtype}
    full = CraftEnv(batch_size=[64], **kw)
    alone = CraftEnv(batch_size=[64], dense=False, **kw)
    assert "observation" not in alone.observation_spec.keys()
    check_env_specs(CraftEnv(batch_size=[8], seed=0, emit_index=True, dense=False,
                             backend=backend))  # fmt: skip
    a, b = full.reset(), alone.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(150):  # resets included: episodes of random actions end at the time limit
        act = torch.randint(0, 5, (64,), generator=g)
        out_a, a = full.step_and_maybe_reset(a.set("action", act))
        out_b, b = alone.step_and_maybe_reset(b.set("action", act))
        assert "observation" not in out_b["next"].keys() and "observation" not in b.keys()
        for key in KEYS[1:]:
            assert torch.equal(out_a["next", key], out_b["next", key])
            assert torch.equal(a[key], b[key])
    alone.set_dense(True)  # back on: the specs follow
    assert "observation" in alone.observation_spec.keys()
    with pytest.raises(ValueError, match=r"dense=False\) needs emit_index=True"):
        CraftEnv(batch_size=[2], dense=False)
    with pytest.raises(ValueError, match=r"dense=False\) needs emit_index=True"):
        CraftEnv(batch_size=[2], emit_index=True, dense=False).set_emit_index(False)

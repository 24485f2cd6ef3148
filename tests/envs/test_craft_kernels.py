"""The crafting world's compiled kernels (envs/craft/kernels.py) against its tensor code.

Same seed, same actions: both backends must give the same data bit for bit, through the
stand-alone world, the sketch layer (STOP leaves a row untouched), partial resets, explicit
layouts, every observation dtype the kernels write and the multi-threaded chunking.
"""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from test_craft_diff import random_layout
from torchrl_sketch.envs import CraftEnv
from torchrl_sketch.envs.craft import kernels as craft_kernels

from torchrl_sketch import SketchEnv

pytestmark = pytest.mark.skipif(not craft_kernels.HAVE_NUMBA, reason="numba not installed")


def step_both(a, b, n_actions: int, steps: int, seed: int, use_bias: bool = True):
    """Steps ``a`` and ``b`` with the same random actions; asserts equal data at every step."""
    B = a.batch_size[0]
    g = torch.Generator().manual_seed(seed)
    ta, tb = a.reset(), b.reset()
    assert (ta == tb).all()
    seen_done = 0
    for t in range(steps):
        # bias towards USE (4) so that crafting, bridges and grabs happen
        p = torch.ones(n_actions)
        if use_bias:
            p[4] = 3.0
        act = torch.multinomial(p, B, replacement=True, generator=g)
        ta["action"], tb["action"] = act, act.clone()
        sa, ta = a.step_and_maybe_reset(ta)
        sb, tb = b.step_and_maybe_reset(tb)
        assert (sa == sb).all(), f"step {t}: data differ"
        assert (ta == tb).all(), f"step {t}: reset data differ"
        seen_done += int(sa["next", "done"].sum())
    return seen_done


@pytest.mark.parametrize("batch", [1, 7, 300])
@pytest.mark.parametrize("dtype", [torch.float32, torch.uint8, torch.float64])
def test_world_backends_agree(batch: int, dtype: torch.dtype):
    a = CraftEnv(batch_size=[batch], seed=5, max_steps=30, obs_dtype=dtype, backend="torch")
    b = CraftEnv(batch_size=[batch], seed=5, max_steps=30, obs_dtype=dtype, backend="numba")
    assert b.backend == "numba" and a.backend == "torch"
    assert step_both(a, b, 5, 120, seed=batch) > 0  # auto-resets happened
    for name in ("grid", "pos", "dir", "inv"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name


def test_sketch_backends_agree_with_stop():
    a = SketchEnv(CraftEnv(batch_size=[64], seed=2, backend="torch"), max_subtask_steps=15)
    b = SketchEnv(CraftEnv(batch_size=[64], seed=2, backend="numba"), max_subtask_steps=15)
    # 6 actions: STOP (5) rows must stay exactly as they are in both
    assert step_both(a, b, 6, 150, seed=9) > 0


def test_dense_layouts_and_partial_resets_agree():
    import random

    rng = random.Random(0)
    B = 48
    envs = [CraftEnv(batch_size=[B], seed=1, max_steps=60, backend=k) for k in ("torch", "numba")]
    lays = [random_layout(rng, envs[0].n_kinds) for _ in range(B)]
    layout = TensorDict({k: torch.stack([lay[k] for lay in lays]) for k in lays[0]}, [B])
    tds = [e.reset(TensorDict({"layout": layout}, [B])) for e in envs]
    assert (tds[0] == tds[1]).all()
    g = torch.Generator().manual_seed(3)
    crafted = 0
    for t in range(80):
        act = torch.multinomial(torch.tensor([1.0, 1, 1, 1, 4]), B, True, generator=g)
        outs = []
        for e, td in zip(envs, tds):
            td["action"] = act.clone()
            outs.append(e.step(td))
        assert (outs[0] == outs[1]).all(), f"step {t}"
        crafted += int((outs[0]["next", "observation"][:, 1000:1020] > 1).any(1).sum())
        reset = torch.rand(B, generator=g) < 0.1
        tds = []
        for e, out in zip(envs, outs):
            td = e.step_mdp(out)
            td.set("_reset", reset.unsqueeze(-1))
            tds.append(e.reset(td))
        assert (tds[0] == tds[1]).all(), f"reset {t}"
    assert crafted > 0  # inventories above one: the rules fired


def test_threaded_chunks_match_one_chunk():
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert len(craft_kernels._chunks(2048)) == 1
        a = CraftEnv(batch_size=[2048], seed=4, backend="numba")
        torch.set_num_threads(2)
        assert len(craft_kernels._chunks(2048)) == 2
        b = CraftEnv(batch_size=[2048], seed=4, backend="numba")
        ga, gb = torch.Generator().manual_seed(0), torch.Generator().manual_seed(0)
        ta, tb = a.reset(), b.reset()
        for _ in range(40):
            torch.set_num_threads(1)
            ta["action"] = torch.randint(0, 5, (2048,), generator=ga)
            sa, ta = a.step_and_maybe_reset(ta)
            torch.set_num_threads(2)
            tb["action"] = torch.randint(0, 5, (2048,), generator=gb)
            sb, tb = b.step_and_maybe_reset(tb)
            assert (sa == sb).all()
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("obs_dtype, emit_index, dense", [(torch.float32, False, True),
                                                          (torch.uint8, True, True),
                                                          (torch.float32, True, False)])  # fmt: skip
def test_kernel_threads_apart_from_torch_threads(obs_dtype, emit_index, dense, monkeypatch):
    """``n_threads`` sets the kernels' chunks whatever torch's thread count; the data do not
    depend on it (rows are split, each row computed alone)."""
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert len(craft_kernels._chunks(2048)) == 1
        assert len(craft_kernels._chunks(2048, 2)) == 2
        assert len(craft_kernels._chunks(300, 2)) == 1  # under two chunks' minimum
        kw = {"obs_dtype": obs_dtype, "emit_index": emit_index, "dense": dense}
        a = CraftEnv(batch_size=[2048], seed=5, backend="numba", **kw)
        b = CraftEnv(batch_size=[2048], seed=5, backend="numba", n_threads=2, **kw)
        calls = []
        run = craft_kernels.run_split

        def spy(kernel, n, min_chunk, *args, threads=None):
            calls.append(threads)
            return run(kernel, n, min_chunk, *args, threads=threads)

        monkeypatch.setattr(craft_kernels, "run_split", spy)
        step_both(a, b, 5, 30, seed=3)
        assert set(calls) == {None, 2}  # a's kernels followed torch, b's ran on two
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_kernel_threads_bad_value(bad):
    with pytest.raises(ValueError, match=rf"n_threads={bad!r}: expected a positive int"):
        CraftEnv(batch_size=[2], n_threads=bad)


def test_backend_choice_and_errors():
    assert CraftEnv(batch_size=[2]).backend == "numba"  # auto on the CPU
    assert CraftEnv(batch_size=[2], obs_dtype=torch.bfloat16).backend == "torch"
    with pytest.raises(ValueError, match=r"backend='gpu' unknown"):
        CraftEnv(batch_size=[2], backend="gpu")
    with pytest.raises(ValueError, match=r"cannot run: the kernels write .*bfloat16"):
        CraftEnv(batch_size=[2], obs_dtype=torch.bfloat16, backend="numba")
    with pytest.raises(
        ValueError, match=r"cannot run: the kernels run on the CPU, the env is on meta"
    ):
        CraftEnv(batch_size=[2], device="meta", backend="numba")


def test_runtime_state_restores_under_kernels():
    env = CraftEnv(batch_size=[16], seed=0, backend="numba")
    td = env.reset()
    g = torch.Generator().manual_seed(1)
    for _ in range(10):
        td["action"] = torch.randint(0, 5, (16,), generator=g)
        _, td = env.step_and_maybe_reset(td)
    state = env.runtime_state()
    act = [torch.randint(0, 5, (16,), generator=g) for _ in range(20)]

    def run(td):
        outs = []
        for a in act:
            td["action"] = a
            out, td = env.step_and_maybe_reset(td)
            outs.append(out["next", "observation"])
        return torch.stack(outs)

    first = run(td.clone())
    td2 = env.reset(restore=state)
    assert torch.equal(run(td2), first)


def _desynced(env, B: int):
    """Steps twice, then resets every other row: later time limits hit half the rows."""
    td = env.reset()
    for _ in range(2):
        td["action"] = torch.zeros(B, dtype=torch.long)
        td = env.step_mdp(env.step(td))
    mask = torch.zeros(B, 1, dtype=torch.bool)
    mask[::2] = True
    td["_reset"] = mask
    return env.reset(td)


@pytest.mark.parametrize("sketch", [False, True])
def test_partial_resets_take_the_spare_instead_of_a_copy(sketch: bool):
    B = 64
    world = CraftEnv(batch_size=[B], seed=0, max_steps=5, backend="numba")
    env = SketchEnv(world, max_steps=5) if sketch else world
    ref_world = CraftEnv(batch_size=[B], seed=0, max_steps=5, backend="torch")
    ref = SketchEnv(ref_world, max_steps=5) if sketch else ref_world
    td, td_ref = _desynced(env, B), _desynced(ref, B)
    made = used = 0
    for _ in range(12):
        td["action"] = td_ref["action"] = torch.zeros(B, dtype=torch.long)
        out, out_ref = env.step(td), ref.step(td_ref)
        spares = env._spares
        td, td_ref = env.maybe_reset(env.step_mdp(out)), ref.maybe_reset(ref.step_mdp(out_ref))
        assert (td == td_ref).all() and (out == out_ref).all()
        if spares is not None:
            made += 1
            used += td["observation"] is spares["observation"][2]
            # the step's own output is untouched by the merge
            assert out["next", "observation"] is spares["observation"][0]
    assert made >= 3 and used == made


def test_a_modified_output_is_merged_by_copy():
    B = 64
    env = CraftEnv(batch_size=[B], seed=0, max_steps=5, backend="numba")
    td = _desynced(env, B)
    for _ in range(3):
        td["action"] = torch.zeros(B, dtype=torch.long)
        td = env.step_mdp(env.step(td))
    td["action"] = torch.zeros(B, dtype=torch.long)
    out = env.step(td)
    assert env._spares is not None
    nxt = env.step_mdp(out)
    nxt["observation"].mul_(3)  # in place: the spare no longer holds these values
    done = nxt["done"].squeeze(-1)
    assert 0 < int(done.sum()) < B
    root = env.maybe_reset(nxt)
    assert torch.equal(root["observation"][~done], out["next", "observation"][~done])
    assert root["observation"][~done].max() == 3


def test_no_spares_are_made_where_none_is_taken():
    from torchrl.envs import StepCounter, TransformedEnv

    B = 64
    base = CraftEnv(batch_size=[B], seed=0, max_steps=3, backend="numba")
    env = TransformedEnv(base, StepCounter())  # merges resets itself: spares go unused
    td = env.reset()
    for _ in range(20):
        td["action"] = torch.randint(0, 5, (B,))
        _, td = env.step_and_maybe_reset(td)
    assert base._spare_misses >= 3 and base._begin_step() is False


def test_kernel_threads_reach_the_world_from_the_config():
    from torchrl_sketch.trainer import make_config
    from torchrl_sketch.trainer.builders import make_world

    assert make_world(make_config({"env": {"name": "craft"}}), 2, 0).n_threads is None
    cfg = make_config({"env": {"name": "craft", "n_threads": 2}})
    assert make_world(cfg, 2, 0).n_threads == 2
    with pytest.raises(ValueError, match=r"n_threads=0: expected a positive int"):
        make_world(make_config({"env": {"name": "craft", "n_threads": 0}}), 2, 0)

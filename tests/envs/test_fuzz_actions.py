"""Fuzzing the action boundary of every world and sketch layer: any dtype, shape and value.

The property: a refused action is a ``ValueError``/``TypeError`` naming the bad part and leaves
the env's state as it was; an accepted one acts as its exact integer or float value. ``pytest
-s`` prints the inputs tried.
"""

from __future__ import annotations

import collections
import functools
import math

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from torchrl_sketch.envs import (
    CliffEnv,
    CraftEnv,
    MazeEnv,
)

from torchrl_sketch.sketch import ContinuousSketchEnv, SketchEnv

B = 3
TRIED: collections.Counter = collections.Counter()


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    yield
    print("\nfuzz inputs tried:", dict(sorted(TRIED.items())))


# ---------------------------------------------------------------------------- actions
MAKERS = {
    "craft-torch": lambda: CraftEnv(batch_size=[B], seed=0, backend="torch"),
    "craft-numba": lambda: CraftEnv(batch_size=[B], seed=0, backend="numba"),
    "maze": lambda: MazeEnv(batch_size=[B], seed=0),
    "cliff": lambda: CliffEnv(batch_size=[B], seed=0, n_threads=1),
    "sketch-craft": lambda: SketchEnv(CraftEnv(batch_size=[B], seed=0), max_subtask_steps=2),
    "sketch-maze": lambda: SketchEnv(MazeEnv(batch_size=[B], seed=0)),
    "sketch-cliff": lambda: ContinuousSketchEnv(CliffEnv(batch_size=[B], seed=0, n_threads=1)),
}
DTYPES = [
    torch.bool, torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64, torch.float16,
    torch.bfloat16, torch.float32, torch.float64, torch.complex64, torch.complex128,
]  # fmt: skip
SPECIAL = [math.nan, math.inf, -math.inf, 0.5, -0.0, 1e30, -1e-30]


@functools.cache
def prepared(name: str):
    """The env and its state after a reset and one step (every fuzzed step starts there)."""
    env = MAKERS[name]()
    td = env.reset()
    td.update(env.full_action_spec.zero())
    env.step(td)
    return env, env.runtime_state()


@st.composite
def tensors(draw, tail: tuple[int, ...], lo: int, hi: int) -> torch.Tensor:
    """A tensor of batch ``B`` (its leading dimension, as a TensorDict entry needs) of any
    dtype, with ``tail`` or another trailing shape, holding in-range values, values just out
    of range, fractions, NaN and infinities, or anything the dtype holds."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = (B, *draw(st.one_of(st.just(tail), st.lists(st.integers(0, 9), max_size=2))))
    near = st.integers(lo - 2, hi + 2)
    if dtype == torch.bool:
        values = st.booleans()
    elif dtype.is_floating_point:
        values = st.one_of(near.map(float), st.sampled_from(SPECIAL), st.floats())
    elif dtype.is_complex:
        values = st.one_of(near.map(complex), st.complex_numbers())
    else:
        info = torch.iinfo(dtype)
        values = st.one_of(
            near.filter(lambda v: info.min <= v <= info.max), st.integers(info.min, info.max)
        )
    flat = draw(st.lists(values, min_size=math.prod(shape), max_size=math.prod(shape)))
    wide = (
        torch.float64
        if dtype.is_floating_point
        else torch.complex128
        if dtype.is_complex
        else dtype
    )
    return torch.tensor(flat, dtype=wide).to(dtype).reshape(shape)


def bad_parts(a: torch.Tensor, n: int | None) -> list[list[str]]:
    """What is wrong with action ``a`` (``n`` actions, or ``None``: 8 torques per row), each as
    the strings of which a message must hold all to name it; ``[]``: a valid action."""
    per_row = 1 if n is not None else 8
    if a.numel() != B * per_row:
        return [[str(tuple(a.shape))]]
    parts = []
    if a.dtype == torch.bool or a.is_complex():
        return [[str(a.dtype)]]
    v = a.reshape(B, per_row)
    bad = ~torch.isfinite(v) if v.is_floating_point() else torch.zeros_like(v, dtype=torch.bool)
    if n is not None:
        if v.is_floating_point():
            bad |= v != v.round()
        for r in bad.any(1).nonzero().flatten().tolist():
            parts.append([f"row {r}", f"{v[r, 0].item():g}"])
        if not parts:
            out = (v < 0) | (v >= n)
            for r in out.any(1).nonzero().flatten().tolist():
                parts.append([f"row {r}", str(int(v[r, 0].item()))])
    else:
        for r, c in bad.nonzero().tolist():
            parts.append([f"row {r}", str(v[r, c].item())])
    return parts


def step_from_start(name: str, inputs: dict):
    env, start = prepared(name)
    td = env.reset(restore=start)
    td.update(inputs)
    return env, start, env.step(td)


def assert_state_is(env, state: dict, where: str) -> None:
    now = env.runtime_state()
    for k, v in state.items():
        assert torch.equal(now[k], v), f"{where}: a refused action changed {k!r}"


def check_action(name: str, key: str, value: torch.Tensor, n: int | None, canonical) -> None:
    """Steps ``name`` from its start with ``value`` at ``key`` (the other action entries
    valid): a refusal names a bad part and leaves the state, an acceptance equals the step
    with ``canonical(value)``."""
    env, start = prepared(name)
    others = {k: v for k, v in env.full_action_spec.zero().items() if k != key}
    parts = bad_parts(value, n)
    try:
        _, _, out = step_from_start(name, {**others, key: value})
    except (ValueError, TypeError) as e:
        msg = str(e)
        assert parts, f"{name}: a valid {key} {value.dtype} {tuple(value.shape)} refused: {msg}"
        assert key in msg, f"{name}: the message does not name {key!r}: {msg}"
        assert any(all(s in msg for s in p) for p in parts), (
            f"{name}: {msg!r} names none of {parts}"
        )
        assert_state_is(env, start, name)
        return
    assert not parts, f"{name}: the invalid {key} {value.tolist()} ({value.dtype}) was accepted"
    _, _, want = step_from_start(name, {**others, key: canonical(value)})
    for k in want["next"].keys(True, True):
        assert torch.equal(out["next", k], want["next", k]), (
            f"{name}: {key} acted differently ({k})"
        )


DISCRETE = [
    ("craft-torch", 5),
    ("craft-numba", 5),
    ("maze", 5),
    ("sketch-craft", 6),
    ("sketch-maze", 6),
]


@pytest.mark.parametrize("name, n", DISCRETE, ids=[d[0] for d in DISCRETE])
@given(data=st.data())
def test_fuzzed_discrete_actions(name, n, data):
    value = data.draw(tensors((), 0, n - 1))
    TRIED[f"actions/{name}"] += 1
    check_action(name, "action", value, n, lambda v: v.reshape(B).long())


@pytest.mark.parametrize("name", ["cliff", "sketch-cliff"])
@given(data=st.data())
def test_fuzzed_torques(name, data):
    value = data.draw(tensors((8,), -3, 3))
    TRIED[f"torques/{name}"] += 1
    check_action(name, "action", value, None, lambda v: v.reshape(B, 8).double())


@given(value=tensors((), 0, 1))
def test_fuzzed_stop_flags(value):
    TRIED["stop/sketch-cliff"] += 1
    if value.numel() != B:
        parts = [[str(tuple(value.shape))]]
    else:
        v = value.reshape(B)
        bad = ((v != 0) & (v != 1)).nonzero().flatten().tolist()
        parts = [[f"row {r}"] for r in bad]
    env, start = prepared("sketch-cliff")
    try:
        _, _, out = step_from_start("sketch-cliff", {"action": torch.zeros(B, 8), "stop": value})
    except (ValueError, TypeError) as e:
        assert parts, f"valid stop flags {value.tolist()} refused: {e}"
        assert "stop" in str(e) and any(all(s in str(e) for s in p) for p in parts), str(e)
        assert_state_is(env, start, "stop")
        return
    assert not parts, f"invalid stop flags {value.tolist()} ({value.dtype}) accepted"
    stop = (value.reshape(B) != 0).long()
    _, _, want = step_from_start("sketch-cliff", {"action": torch.zeros(B, 8), "stop": stop})
    assert torch.equal(out["next", "sketch_step"], want["next", "sketch_step"])
    assert torch.equal(out["next", "observation"], want["next", "observation"])

"""Actions are checked at the boundary, once, for every world and sketch layer: a bad action is
a clear error naming the value and its row, never a crash in a compiled kernel or a silent cast."""

from __future__ import annotations

import pytest
import torch
from torchrl_sketch.envs import CliffEnv, CraftEnv, MazeEnv

from torchrl_sketch import ContinuousSketchEnv, SketchEnv


def worlds():
    yield CraftEnv(batch_size=[4], seed=0, backend="numba")
    yield CraftEnv(batch_size=[4], seed=0, backend="torch")
    yield MazeEnv(batch_size=[4], seed=0)
    yield SketchEnv(CraftEnv(batch_size=[4], seed=0))
    yield SketchEnv(MazeEnv(batch_size=[4], seed=0))


def step(env, action):
    td = env.reset()
    td["action"] = action
    return env.step(td)


@pytest.mark.parametrize("env", list(worlds()), ids=lambda e: type(e).__name__)
def test_bad_discrete_actions_are_refused_naming_the_value_and_row(env):
    n = env.action_spec.n
    ok = torch.zeros(4, dtype=torch.long)
    nan = ok.float().clone()
    nan[2] = float("nan")
    with pytest.raises(ValueError, match=r"action nan \(row 2\) is not an action index"):
        step(env, nan)
    frac = ok.float().clone()
    frac[1] = 2.7
    with pytest.raises(ValueError, match=r"action 2.7 \(row 1\) is not an action index"):
        step(env, frac)
    inf = ok.float().clone()
    inf[3] = float("inf")
    with pytest.raises(ValueError, match=r"action inf \(row 3\)"):
        step(env, inf)
    with pytest.raises(TypeError, match=r"dtype torch.bool: expected integer indices"):
        step(env, torch.ones(4, dtype=torch.bool))
    high = ok.clone()
    high[3] = n
    with pytest.raises(ValueError, match=rf"action {n} is outside .* 0..{n - 1} \(row 3\)"):
        step(env, high)
    with pytest.raises(ValueError, match=r"action -1 is outside"):
        step(env, ok - 1)
    with pytest.raises(ValueError, match=r"shape \(4, 2\): expected one action index per env"):
        step(env, torch.zeros(4, 2, dtype=torch.long))
    # exact integers in a float tensor (as some TorchRL specs produce) and other int dtypes
    assert step(env, torch.full((4,), 1.0))["next", "observation"].shape[0] == 4
    assert step(env, torch.ones(4, dtype=torch.int32))["next", "observation"].shape[0] == 4


def test_integral_float_actions_act_as_their_integers():
    envs = [SketchEnv(CraftEnv(batch_size=[8], seed=1)) for _ in range(2)]
    actions = torch.randint(0, 6, (8,))
    out = [step(e, a) for e, a in zip(envs, (actions, actions.double()))]
    assert torch.equal(out[0]["next", "observation"], out[1]["next", "observation"])


def test_bad_torques_and_stop_flags_are_refused():
    world = CliffEnv(batch_size=[2], seed=0, n_threads=1)
    torques = torch.zeros(2, 8)
    torques[1, 3] = float("nan")
    with pytest.raises(ValueError, match=r"action holds nan \(row 1\): expected finite"):
        step(world, torques)
    with pytest.raises(TypeError, match=r"dtype torch.bool: expected real motor torques"):
        step(world, torch.ones(2, 8, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"shape \(2, 7\): expected \(2, 8\) motor torques"):
        step(world, torch.zeros(2, 7))
    big = step(world, torch.full((2, 8), 7.0))  # clipped as MuJoCo's ctrlrange does
    assert big["next", "observation"].isfinite().all()
    env = ContinuousSketchEnv(CliffEnv(batch_size=[2], seed=0, n_threads=1))
    td = env.reset()
    td["action"] = torch.zeros(2, 8)
    td["stop"] = torch.tensor([0.0, float("nan")])
    with pytest.raises(ValueError, match=r"stop=nan \(row 1\) is not a STOP flag"):
        env.step(td)
    td["stop"] = torch.zeros(2, 3, dtype=torch.long)
    with pytest.raises(ValueError, match=r"stop of shape \(2, 3\): expected one STOP flag"):
        env.step(td)


def test_a_torque_past_the_bounds_acts_as_the_bound():
    a, b = (CliffEnv(batch_size=[2], seed=3, n_threads=1) for _ in range(2))
    torques = torch.rand(2, 8, generator=torch.Generator().manual_seed(0)) * 4 - 2
    out_a, out_b = step(a, torques), step(b, torques.clamp(-1, 1))
    assert torch.equal(out_a["next", "observation"], out_b["next", "observation"])


def test_layouts_outside_the_layout_key_or_with_unknown_entries_are_refused():
    from tensordict import TensorDict

    env = SketchEnv(CraftEnv(batch_size=[2], seed=0))
    text = "\n".join(["#" * 10, "#v" + "." * 7 + "#"] + ["#" + "." * 8 + "#"] * 7 + ["#" * 10])
    lay = env.world.layouts_from_maps(text)
    with pytest.raises(ValueError, match=r"\['agent_dir', 'agent_pos', 'grid'\] at its top level"):
        env.reset(TensorDict(lay.to_dict(), batch_size=[2]))
    lay["agnet_pos"] = lay["agent_pos"]
    with pytest.raises(ValueError, match=r"layout has \['agnet_pos'\], which CraftEnv does not"):
        env.reset(TensorDict({"layout": lay}, batch_size=[2]))
    maze = MazeEnv(batch_size=[1], seed=0)
    with pytest.raises(ValueError, match=r"\['rooms'\] at its top level"):
        maze.reset(TensorDict({"rooms": torch.ones(1, 2, dtype=torch.long)}, batch_size=[1]))
    cliff = CliffEnv(batch_size=[1], seed=0, n_threads=1)
    with pytest.raises(ValueError, match=r"layout has \['qacc'\], which CliffEnv"):
        cliff.reset(TensorDict({"layout": {"qacc": torch.zeros(1, 14)}}, batch_size=[1]))

"""The Q automaton (paper §4.3 (b)): Q-learning over (state, symbol) with STOP bootstrapping."""

from __future__ import annotations

import copy

import pytest
import torch

from tests.helpers import cliff_cfg
from torchrl_sketch.trainer import Trainer


def cfg(**over):
    base = {"seed": 4, "threads": 1, "env": {"n_envs": 16},
            "agent": {"name": "q_automaton", "learn_starts": 64, "batch_size": 32,
                      "buffer_size": 500, "target_every": 3, "loss_function": "l2"},
            "collector": {"frames_per_batch": 160, "max_updates": 2},
            "eval": {"every": 0}, "logger": {"backend": "none"}, "checkpoint": {"every": 0}}  # fmt: skip
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return base


def _values(net, td):
    return net(td.clone())["action_value"]


def test_a_stop_bootstraps_from_the_next_symbols_max_q_and_the_last_stop_from_nothing():
    t = Trainer(cfg())
    target = copy.deepcopy(t.policy)  # the target network: the online one at construction
    with torch.no_grad():  # the online network moves away from it
        for p in t.policy.parameters():
            p.add_(torch.randn_like(p))
    batch = next(iter(t.collector)).reshape(-1)  # epsilon 1: random actions, STOP included
    stop = t.env.stop_action
    batch["action"] = torch.where(batch["force_stop"], stop, batch["action"])
    is_stop = batch["action"] == stop
    last = is_stop & batch["next", "terminated"].reshape(-1)
    middle = is_stop & ~batch["next", "done"].reshape(-1)
    assert last.any() and middle.any() and (~is_stop).any()
    # a STOP moves to the next symbol of the sketch
    nxt = batch[middle]
    assert torch.equal(nxt["next", "sketch_step"], nxt["sketch_step"] + 1)
    want_symbol = nxt["sketch"].gather(1, nxt["next", "sketch_step"][:, None]).squeeze(1)
    assert torch.equal(nxt["next", "symbol"], want_symbol)

    gamma = t.cfg.loss.gamma
    next_q = _values(target, batch["next"]).max(-1).values
    terminal = batch["next", "terminated"].reshape(-1).float()
    target_value = batch["next", "reward"].reshape(-1) + gamma * (1 - terminal) * next_q
    assert torch.equal(target_value[last], batch["next", "reward"].reshape(-1)[last])
    chosen = _values(t.policy, batch).gather(1, batch["action"][:, None]).squeeze(1)
    want = ((chosen - target_value) ** 2).mean()
    torch.testing.assert_close(t.loss(batch)["loss"], want)


def test_forced_stops_are_stored_as_the_stop_that_ran():
    t = Trainer(cfg(env={"n_envs": 16, "max_subtask_steps": 2}))
    batch = next(iter(t.collector))
    forced = batch["force_stop"].reshape(-1)
    assert forced.any() and (batch["action"].reshape(-1)[forced] != t.env.stop_action).any()
    stored = t.learner._transitions(batch)
    assert bool((stored["action"][forced] == t.env.stop_action).all())
    keep = ~forced
    assert torch.equal(stored["action"][keep], batch["action"].reshape(-1)[keep])
    assert torch.equal(
        stored["observation_index"].long(), batch["observation_index"].reshape(-1, 118)
    )


@pytest.mark.parametrize("target_every", [40, 41])
def test_epsilon_falls_with_env_steps_and_the_target_copies_every_target_every_steps(target_every):
    t = Trainer(cfg(agent={"name": "q_automaton", "eps_frames": 320, "eps_end": 0.2,
                           "learn_starts": 64, "batch_size": 32, "target_every": target_every}))  # fmt: skip
    assert float(t.learner.egreedy.eps) == 1.0
    t.train()  # 2 updates of 160 env steps: the end of the schedule, 2 x 20 gradient steps
    assert float(t.learner.egreedy.eps) == pytest.approx(0.2)
    assert t.learner.grad_steps == 2 * round(4.0 * 160 / 32) == 40
    online = t.loss.value_network_params.flatten_keys()
    target = t.loss.target_value_network_params.flatten_keys()
    copied = all(torch.equal(online[k], target[k]) for k in online.keys())
    assert copied == (target_every == 40)  # copied at the 40th step, not yet at 41


def test_resume_is_exact_with_the_replay_buffer(tmp_path):
    agent = {"name": "q_automaton", "learn_starts": 64, "batch_size": 32, "buffer_size": 400,
             "target_every": 3, "loss_function": "l2"}  # fmt: skip
    full = Trainer(cfg(agent=agent, collector={"max_updates": 6}), run_dir=tmp_path / "full")
    full.train()
    part = Trainer(cfg(agent=agent, checkpoint={"every": 3}, collector={"max_updates": 3}),
                   run_dir=tmp_path / "part")  # fmt: skip
    part.train()
    # 480 transitions in 400 places: saved after the buffer wrapped around
    assert len(part.learner.buffer) == 400 and part.learner.grad_steps > 0
    resumed = Trainer(cfg(agent=agent, collector={"max_updates": 6},
                          checkpoint={"resume": str(tmp_path / "part" / "checkpoint.pt")}))  # fmt: skip
    assert torch.equal(resumed.learner.buffer[:400]["action"], part.learner.buffer[:400]["action"])
    resumed.train()
    assert len(resumed.learner.buffer) == 400
    assert resumed.learner.grad_steps == full.learner.grad_steps
    for a, b in zip(resumed.policy.parameters(), full.policy.parameters()):
        assert torch.equal(a, b)
    ta = resumed.loss.target_value_network_params.flatten_keys()
    tb = full.loss.target_value_network_params.flatten_keys()
    assert all(torch.equal(ta[k], tb[k]) for k in ta.keys())


def test_the_cliff_world_is_refused_naming_the_agent_and_the_worlds():
    with pytest.raises(ValueError, match=r"agent 'q_automaton' is defined for the worlds "
                                         r"\['craft', 'maze'\], not for 'cliff'"):  # fmt: skip
        Trainer({**cliff_cfg(), "agent": {"name": "q_automaton"}})


def test_the_maze_runs_with_the_dense_network():
    t = Trainer(cfg(env={"name": "maze", "n_envs": 16}))
    assert t.train()["updates"] == 2 and t.learner.grad_steps > 0


def test_evaluation_uses_the_evaluation_epsilon():
    t = Trainer(cfg(agent={"name": "q_automaton", "eval_eps": 0.0}))
    assert float(t.eval_actor[-1].eps) == 0.0 and float(t.actor[-1].eps) == 1.0
    per_task = t.evaluate()
    assert per_task.shape == (len(t.env.task_names),)


def test_minibatches_drawn_together_are_the_rows_of_one_draw_per_step():
    t = Trainer(cfg())
    t.train()
    learner, b = t.learner, t.learner.batch_size
    torch.manual_seed(11)
    drawn = learner._draw(3)
    torch.manual_seed(11)
    one_by_one = [learner.buffer.sample(b) for _ in range(3)]
    assert drawn.shape == (3 * b,)
    for i, sample in enumerate(one_by_one):
        assert torch.equal(drawn["index"][i * b : (i + 1) * b], sample["index"])
        assert (drawn[i * b : (i + 1) * b] == sample).all()

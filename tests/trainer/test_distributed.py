"""Collection on Ray workers (``collector.mode=distributed``): two worker processes on this
machine give the batches the same workers give in this process, take the learner's weights and
task distribution before every batch, and a run resumes exactly; errors."""

from __future__ import annotations

import functools
import os
import sys

import pytest
import torch

ray = pytest.importorskip("ray", reason="the [distributed] extra is not installed")

from torchrl_sketch.trainer import Trainer  # noqa: E402
from torchrl_sketch.trainer.config import ConfigError  # noqa: E402
from torchrl_sketch.trainer.distributed import (  # noqa: E402
    RAY_MISSING,
    SliceWorker,
    make_worker_env,
    worker_config,
    worker_seed,
)

N_ENVS, FRAMES = 8, 48


def _cfg(**collector):
    return {"seed": 3, "env": {"n_envs": N_ENVS, "max_steps": 6},
            "collector": {"frames_per_batch": FRAMES, "mode": "distributed", "workers": 2,
                          "max_updates": 2, **collector},
            "eval": {"every": 0}, "logger": {"backend": "none"}}  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def ray_runtime():
    """One local Ray for the module (each collector would otherwise start and stop its own)."""
    os.environ.setdefault("RAY_worker_niceness", "0")  # nice 15 starves beside a busy process
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=4, include_dashboard=False, log_to_driver=False)
    yield
    if started:
        ray.shutdown()


def _in_process_batch(trainer):
    """What the run's workers collect next, computed by the same workers in this process."""
    plain = worker_config(trainer.cfg)
    per = N_ENVS // 2
    batches = []
    for w in range(2):
        s = worker_seed(trainer.cfg.seed, w)
        worker = SliceWorker(functools.partial(make_worker_env, plain, per, s), cfg=plain,
                             seed=s + 1, frames_per_batch=FRAMES // 2,
                             exclude=trainer.unread_entries)  # fmt: skip
        worker.sync(trainer.actor.state_dict(), trainer.env.task_probs)
        batches.append(worker.next().clone())
    return batches


def _assert_same(a, b):
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        torch.testing.assert_close(a.get(key), b.get(key), rtol=0, atol=0, msg=str(key))


def test_ray_workers_collect_what_the_same_workers_collect_here_with_the_learners_weights():
    trainer = Trainer(_cfg(), run_dir=None)
    try:
        expected = _in_process_batch(trainer)
        batch = trainer.collector.next_batch()
        assert batch.batch_size == torch.Size([N_ENVS, FRAMES // N_ENVS])
        _assert_same(batch, torch.cat(expected, 0))
        # the second batch: every worker takes the changed weights and task distribution
        with torch.no_grad():
            for p in trainer.actor.parameters():
                p.add_(0.5 * torch.randn_like(p))
        probs = torch.zeros(len(trainer.env.task_names))
        probs[2] = 1.0
        trainer.env.task_probs = probs
        state = trainer.collector.state_dict()  # the workers' worlds and generators now
        second = trainer.collector.next_batch()
        sent = trainer.collector.state_dict()["workers"]
        for worker_state in sent:
            torch.testing.assert_close(worker_state["env"]["task_probs"], probs)
        # the same batch from in-process workers restored to the state before it
        plain = worker_config(trainer.cfg)
        here = []
        for w in range(2):
            s = worker_seed(trainer.cfg.seed, w)
            worker = SliceWorker(functools.partial(make_worker_env, plain, N_ENVS // 2, s),
                                 cfg=plain, seed=0, frames_per_batch=FRAMES // 2,
                                 exclude=trainer.unread_entries)  # fmt: skip
            worker.load_state_dict(state["workers"][w])
            worker.sync(trainer.actor.state_dict(), probs)
            here.append(worker.next().clone())
        _assert_same(second, torch.cat(here, 0))
    finally:
        trainer.shutdown()


def test_a_distributed_run_is_reproducible_and_resumes_exactly(tmp_path):
    straight = Trainer(_cfg(max_updates=4), run_dir=None)
    straight.train()
    straight.shutdown()
    first = Trainer({**_cfg(max_updates=2), "checkpoint": {"every": 2}}, run_dir=tmp_path)
    first.train()
    first.shutdown()
    resumed = Trainer({**_cfg(max_updates=4),
                       "checkpoint": {"every": 0, "resume": str(tmp_path / "checkpoint.pt")}},
                      run_dir=None)  # fmt: skip
    resumed.train()
    resumed.shutdown()
    assert resumed.frames == straight.frames == 4 * FRAMES
    assert resumed.episodes == straight.episodes > 0
    for a, b in zip(straight.policy.parameters(), resumed.policy.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_bad_worker_counts_and_a_missing_ray_are_named(monkeypatch):
    with pytest.raises(ValueError, match=r"collector.workers=3: expected a positive divisor of "
                                         r"env.n_envs=8"):  # fmt: skip
        Trainer(_cfg(workers=3), run_dir=None)
    with pytest.raises(ValueError, match=r"collector.worker_cpus=0.0"):
        Trainer(_cfg(worker_cpus=0.0), run_dir=None)
    with pytest.raises(ConfigError, match=r"collector.overlap=true with collector.mode=distrib"):
        Trainer(_cfg(overlap=True), run_dir=None)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    with pytest.raises(ImportError, match=r"pip install 'torchrl-sketch\[distributed\]'"):
        Trainer(_cfg(), run_dir=None)
    assert "collector.mode=distributed" in RAY_MISSING

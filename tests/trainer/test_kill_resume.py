"""Training survives being killed: SIGKILL at random moments and in the middle of checkpoint
writes never leaves a half-written checkpoint, and the resumed run ends with the very
parameters of a run that was never interrupted."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import torch

UPDATES = 40
CHILD = textwrap.dedent(
    """
    import io, os, sys, time
    import torch
    from torchrl_sketch.trainer import Trainer
    from torchrl_sketch.trainer import checkpoint as ckpt

    run_dir, updates, slow = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "slow"
    real_save = torch.save

    def slow_save(obj, f):  # a checkpoint write that takes long enough to be killed in
        buf = io.BytesIO()
        real_save(obj, buf)
        data = buf.getvalue()
        with open(f, "wb") as out:
            out.write(data[: len(data) // 2])
            out.flush()
            print("WRITING", flush=True)
            time.sleep(0.4)
            out.write(data[len(data) // 2 :])

    if slow:
        ckpt.torch.save = slow_save
    path = os.path.join(run_dir, "checkpoint.pt")
    cfg = {
        "seed": 5, "threads": 1, "env": {"n_envs": 8},
        "collector": {"frames_per_batch": 80, "max_updates": updates},
        "eval": {"every": 0}, "logger": {"backend": "none"}, "checkpoint": {"every": 1},
    }
    if os.path.exists(path):
        cfg["checkpoint"]["resume"] = path
    t = Trainer(cfg, run_dir=run_dir)
    update = t._update

    def paced(batch):  # 50 ms per update, so that a kill at a random moment lands mid-run
        time.sleep(0.05)
        return update(batch)

    t._update = paced
    print("START", t.updates, flush=True)
    t.train()
    print("DONE", t.updates, flush=True)
    """
)


def start(script: Path, run_dir: Path, slow: bool) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(script), str(run_dir), str(UPDATES), "slow" if slow else "fast"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def wait_for(proc: subprocess.Popen, word: str, timeout: float = 120.0) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if line.startswith(word):
            return line
        if not line and proc.poll() is not None:
            raise AssertionError(f"child ended before {word!r}: {proc.stderr.read()[-2000:]}")
    raise AssertionError(f"no {word!r} within {timeout} s")


def params(path: Path) -> torch.Tensor:
    state = torch.load(path, weights_only=True)
    return torch.cat([v.flatten().float() for v in state["policy"].values()])


def test_sigkill_mid_run_and_mid_write_then_resume_matches_an_uninterrupted_run(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    rng = random.Random(0)
    killed = tmp_path / "killed"
    killed.mkdir()
    seen = []
    kills = 0
    for round_ in range(4):
        mid_write = round_ % 2 == 0
        proc = start(script, killed, slow=mid_write)
        begun = int(wait_for(proc, "START").split()[1])
        if mid_write:
            wait_for(proc, "WRITING")  # killed with half a checkpoint on disk
        else:
            time.sleep(rng.uniform(0.2, 1.5))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        kills += 1
        path = killed / "checkpoint.pt"
        if not path.is_file():  # killed in the very first write: no checkpoint, not half a one
            files = sorted(f.name for f in killed.iterdir())
            assert not seen and mid_write and begun == 0, (round_, begun, seen, files)
            continue
        state = torch.load(path, weights_only=True)  # complete: it loads
        done = state["counters"]["updates"]
        assert begun <= done < UPDATES  # the resumed run continued from the last checkpoint
        seen.append(done)  # (a write cut short, mid-write or at random, leaves only its .tmp)
    assert seen == sorted(seen) and kills == 4 and len(seen) >= 3
    proc = start(script, killed, slow=False)
    assert int(wait_for(proc, "START").split()[1]) == seen[-1]
    assert int(wait_for(proc, "DONE").split()[1]) == UPDATES
    proc.wait(timeout=60)
    whole = tmp_path / "whole"
    whole.mkdir()
    proc = start(script, whole, slow=False)
    wait_for(proc, "DONE")
    proc.wait(timeout=60)
    assert torch.equal(params(killed / "checkpoint.pt"), params(whole / "checkpoint.pt"))
    print(f"kills survived: {kills}; resumed from updates {seen}")
    for p in (killed, whole):
        assert not any(f.name.endswith(".tmp") and f.stat().st_size == 0 for f in p.iterdir())
    os.sync()

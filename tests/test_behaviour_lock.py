"""The behaviour lock: fixed-seed rollouts of every world (sketch layers, partial resets and
explicit layouts included) and short training runs give the same tensors, bit for bit, as when
``tests/data/behaviour_lock.json`` was recorded (see ``tests/behaviour_lock.py``)."""

from __future__ import annotations

import json

import behaviour_lock as lock
import pytest

RECORDED = json.loads(lock.LOCK_FILE.read_text())


@pytest.mark.parametrize("name", sorted(lock.CASES))
def test_same_tensors_as_recorded(name):
    here = lock.fingerprint()
    if RECORDED["fingerprint"] != here:
        pytest.skip(f"lock recorded on {RECORDED['fingerprint']}, this machine is {here}")
    assert lock.run_case(name) == RECORDED["digests"][name], (
        f"{name}: the tensors differ from the recorded ones; a behaviour change (intended? "
        "then `python tests/behaviour_lock.py --write` and say so in the commit)"
    )


def test_every_case_is_recorded():
    assert sorted(RECORDED["digests"]) == sorted(lock.CASES)


def test_digest_sees_one_bit():
    import torch

    a = torch.zeros(3)
    b = a.clone()
    b.view(torch.int32)[1] = 1  # the smallest subnormal: one bit
    assert lock.digest({"x": a}) != lock.digest({"x": b})
    assert lock.digest({"x": a}) == lock.digest({"x": a.clone()})

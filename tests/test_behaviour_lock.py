"""The behaviour lock: fixed-seed rollouts of every world (sketch layers, partial resets and
explicit layouts included) and short training runs give the same tensors, bit for bit, as when
``tests/data/behaviour_lock.json`` was recorded (see ``tests/behaviour_lock.py``)."""

from __future__ import annotations

import json

import behaviour_lock as lock
import pytest

RECORDS = lock.load()


@pytest.mark.parametrize("name", sorted(lock.CASES))
def test_same_tensors_as_recorded(name):
    here = lock.fingerprint()
    mine = lock.record_for(RECORDS, here)
    if mine is None:
        pytest.skip(
            f"no record for this machine ({here}): `python tests/behaviour_lock.py --write`"
        )
    if name not in mine["digests"]:
        pytest.skip(f"{name}: changed on another machine since this one was recorded")
    assert lock.run_case(name) == mine["digests"][name], (
        f"{name}: the tensors differ from the recorded ones; a behaviour change (intended? "
        "then `python tests/behaviour_lock.py --write` and say so in the commit)"
    )


def test_every_case_is_recorded():
    assert RECORDS, "no machine recorded"
    assert {n for r in RECORDS for n in r["digests"]} == set(lock.CASES)
    assert len({json.dumps(r["fingerprint"], sort_keys=True) for r in RECORDS}) == len(RECORDS)


def test_digest_sees_one_bit():
    import torch

    a = torch.zeros(3)
    b = a.clone()
    b.view(torch.int32)[1] = 1  # the smallest subnormal: one bit
    assert lock.digest({"x": a}) != lock.digest({"x": b})
    assert lock.digest({"x": a}) == lock.digest({"x": a.clone()})

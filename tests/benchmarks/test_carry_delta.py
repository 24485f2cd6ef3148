"""benchmarks/carry_delta.py and ``carry_runs.py --delta``: a real run's checkpoint stored XOR
its update-0 state comes back bit for bit, smaller, and resumes as the original does; a
rebuilt update-0 state that differs is refused."""

from __future__ import annotations

import gzip
import io
import json
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from carry_delta import DeltaError, delta, initial_state, undelta  # noqa: E402
from carry_runs import CarryError, restore, save  # noqa: E402

from torchrl_sketch.trainer import Trainer  # noqa: E402


def small_cfg(**over):
    cfg = {
        "seed": 3,
        "env": {"n_envs": 8},
        "collector": {"frames_per_batch": 80, "max_updates": 4},
        "eval": {"every": 0, "final_episodes_per_task": 1},
        "logger": {"backend": "none"},
        "checkpoint": {"every": 2},
    }
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v)
    return cfg


def same(a, b, path=""):
    """Equal in every bit: tensors by their bytes and dtype, the rest by value."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape, path
        assert torch.equal(a.reshape(-1).view(torch.uint8), b.reshape(-1).view(torch.uint8)), path
    elif isinstance(a, dict):
        assert list(a) == list(b), path
        for k in a:
            same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (u, v) in enumerate(zip(a, b)):
            same(u, v, f"{path}/{i}")
    else:
        assert a == b or (a != a and b != b), path  # NaN == NaN here


def gz(obj) -> int:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return len(gzip.compress(buf.getvalue(), 6))


@pytest.fixture(scope="module")
def part(tmp_path_factory):
    """A crafting run stopped after 2 of 4 updates, in a sweep folder as experiments.py makes."""
    runs = tmp_path_factory.mktemp("sweep") / "fig3a_fast"
    Trainer(small_cfg(collector={"max_updates": 2}), run_dir=runs / "modular_seed3").train()
    (runs / "modular_seed3" / "result.json").unlink(missing_ok=True)  # unfinished, to carry
    (runs / "manifest.json").write_text(json.dumps({"experiment": "fig3a"}))
    return runs


def test_delta_comes_back_bit_for_bit_and_smaller(part):
    ckpt = torch.load(part / "modular_seed3" / "checkpoint.pt", weights_only=False)
    packed = delta(ckpt)
    assert packed["xor"]  # the networks were XOR'd...
    assert all(k.split("/")[0] in ("policy", "critic", "learner") for k in packed["xor"])
    same(undelta(packed), ckpt)  # ...and come back
    # two updates touch few rows of the sparse tables: the rest XOR to zeros
    assert gz(packed) < 0.6 * gz(ckpt)
    # the caller's random stream is not moved by rebuilding the update-0 state
    torch.manual_seed(11)
    want = torch.rand(3)
    torch.manual_seed(11)
    initial_state(ckpt)
    assert torch.equal(torch.rand(3), want)


def test_a_different_update0_state_is_refused(part):
    ckpt = torch.load(part / "modular_seed3" / "checkpoint.pt", weights_only=False)
    packed = delta(ckpt)
    other = initial_state({**ckpt, "config": {**ckpt["config"], "seed": 4}})
    with pytest.raises(DeltaError, match="differs from the saved one"):
        undelta(packed, init=other)
    with pytest.raises(DeltaError, match="no config"):
        delta({"policy": {}})
    with pytest.raises(DeltaError, match="carry_format=None"):
        undelta({"state": {}})


def test_carry_runs_delta_resumes_as_the_original(part, tmp_path):
    saved = save(part, dest=tmp_path / "resume" / part.name, delta=True)
    assert sorted(p.name for p in saved) == ["manifest.json", "modular_seed3.delta.pt.gz"]
    back = tmp_path / "back"
    restore(tmp_path / "resume" / part.name, dest=back)
    original = part / "modular_seed3" / "checkpoint.pt"
    restored = back / "modular_seed3" / "checkpoint.pt"
    same(torch.load(restored, weights_only=False), torch.load(original, weights_only=False))

    def resumed(path):
        t = Trainer(
            small_cfg(checkpoint={"resume": str(path)}), run_dir=tmp_path / path.parent.name
        )
        t.train()
        return torch.cat([p.detach().flatten() for p in t.params])

    assert torch.equal(resumed(restored), resumed(original))
    # a delta that no longer matches the code (here: its digests) is an error, not a run
    bad = tmp_path / "resume" / part.name / "modular_seed3.delta.pt.gz"
    obj = torch.load(io.BytesIO(gzip.decompress(bad.read_bytes())), weights_only=False)
    first = next(iter(obj["xor"]))
    obj["xor"][first] = "0" * 40
    buf = io.BytesIO()
    torch.save(obj, buf)
    bad.write_bytes(gzip.compress(buf.getvalue()))
    with pytest.raises(CarryError, match=f"{first}: restored tensor differs"):
        restore(tmp_path / "resume" / part.name, dest=tmp_path / "bad", force=True)

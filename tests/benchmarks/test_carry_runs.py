"""benchmarks/carry_runs.py: unfinished runs' checkpoints out of a sweep folder and back; big
checkpoints and overwrites refused."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from carry_runs import CarryError, restore, save, summary  # noqa: E402


def checkpoint(path: Path, updates: int, tag: str | bytes | torch.Tensor = "") -> bytes:
    """A file with a checkpoint's counters (what ``save`` reads of it); returns its bytes."""
    torch.save({"counters": {"updates": updates}, "tag": tag}, path)
    return path.read_bytes()


def sweep(root: Path) -> Path:
    runs = root / "runs" / "fig3b_faithful"
    for name, done in (("modular_seed0", False), ("modular_seed1", True)):
        (runs / name).mkdir(parents=True)
        checkpoint(runs / name / "checkpoint.pt", 5, name)
        if done:
            (runs / name / "result.json").write_text("{}")
    torch.save({"updates": [5, 5], "seeds": [0, 1], "population": {}},
               runs / "modular_population_seeds0-1.pt")  # fmt: skip
    (runs / "joint_seed0").mkdir()
    (runs / "joint_seed0" / "result.json").write_text("{}")
    (runs / "joint_population_seeds0.pt").write_bytes(b"done")  # its runs ended: not carried
    (runs / "manifest.json").write_text(json.dumps({"experiment": "fig3b"}))
    return runs


def test_save_then_restore_gives_the_unfinished_runs_back(tmp_path):
    runs = sweep(tmp_path)
    saved = save(runs, dest=tmp_path / "resume" / runs.name)
    assert sorted(p.name for p in saved) == ["manifest.json", "modular_population_seeds0-1.pt.gz",
                                             "modular_seed0.pt.gz"]  # fmt: skip
    fresh = tmp_path / "fresh"
    restore(tmp_path / "resume" / runs.name, dest=fresh)
    for name in ("modular_seed0/checkpoint.pt", "modular_population_seeds0-1.pt"):
        assert (fresh / name).read_bytes() == (runs / name).read_bytes()
    assert not (fresh / "modular_seed1").exists()  # finished: its result file is committed
    with pytest.raises(CarryError, match="already there"):
        restore(tmp_path / "resume" / runs.name, dest=fresh)
    restore(tmp_path / "resume" / runs.name, force=True, dest=fresh)
    # a folder saved before the compression (plain .pt files) restores as it is
    old = tmp_path / "old" / runs.name
    old.mkdir(parents=True)
    (old / "manifest.json").write_text("{}")
    (old / "joint_seed2.pt").write_bytes(b"plain")
    restore(old, dest=fresh)
    assert (fresh / "joint_seed2" / "checkpoint.pt").read_bytes() == b"plain"
    # a later save replaces the earlier one's files: runs finished since are not carried on
    (runs / "modular_seed0" / "result.json").write_text("{}")  # its population ended with it
    again = save(runs, dest=tmp_path / "resume" / runs.name)
    assert (
        sorted(p.name for p in (tmp_path / "resume" / runs.name).iterdir())
        == [p.name for p in again]
        == ["manifest.json"]
    )


def test_the_compressed_size_is_what_counts(tmp_path):
    runs = sweep(tmp_path)
    big = checkpoint(runs / "modular_seed0" / "checkpoint.pt", 5, b"\0" * (3 << 20))  # zeros
    assert len(big) > 3 << 20
    saved = save(runs, dest=tmp_path / "out")
    assert (tmp_path / "out" / "modular_seed0.pt.gz") in saved
    restore(tmp_path / "out", dest=tmp_path / "back")
    assert (tmp_path / "back" / "modular_seed0" / "checkpoint.pt").read_bytes() == big


def test_big_checkpoints_and_other_folders_are_refused(tmp_path):
    runs = sweep(tmp_path)
    noise = torch.randint(256, (3 << 20,), dtype=torch.uint8)  # incompressible
    checkpoint(runs / "modular_seed0" / "checkpoint.pt", 5, noise)
    with pytest.raises(CarryError, match="larger than --max-mb 2: .*3.0 MB compressed"):
        save(runs, dest=tmp_path / "out")
    assert not (tmp_path / "out").exists()
    with pytest.raises(CarryError, match="no manifest.json"):
        save(tmp_path, dest=tmp_path / "out")


def test_an_unchanged_checkpoint_is_saved_as_the_same_bytes(tmp_path):
    # no timestamp in the gzip header: a run that did not move since the last save gives
    # git nothing new to store
    runs = sweep(tmp_path)
    dest = tmp_path / "resume" / runs.name
    save(runs, dest=dest)
    first = (dest / "modular_seed0.pt.gz").read_bytes()
    os.utime(runs / "modular_seed0" / "checkpoint.pt", (1, 1))
    time.sleep(1.1)  # a header timestamp (seconds) would differ now
    save(runs, dest=dest)
    assert (dest / "modular_seed0.pt.gz").read_bytes() == first


def test_a_population_is_carried_from_its_state_files_update(tmp_path):
    # a running population writes its runs' checkpoints, then its state file: copied between
    # the two, each run's checkpoint of the state file's update is the previous one
    runs = sweep(tmp_path)
    run = runs / "modular_seed0"
    prev = (run / "checkpoint.pt").replace(run / "checkpoint.prev.pt").read_bytes()
    checkpoint(run / "checkpoint.pt", 6, "ahead")
    save(runs, dest=tmp_path / "resume" / runs.name)
    restore(tmp_path / "resume" / runs.name, dest=tmp_path / "fresh")
    assert (tmp_path / "fresh" / "modular_seed0" / "checkpoint.pt").read_bytes() == prev
    checkpoint(run / "checkpoint.prev.pt", 4)  # neither is from update 5: nothing copied
    with pytest.raises(CarryError, match="is from update 5 of modular_seed0"):
        save(runs, dest=tmp_path / "again")
    assert not (tmp_path / "again").exists()


def test_a_saved_run_is_described_by_its_counters(tmp_path, capsys):
    runs = sweep(tmp_path)
    counters = {"updates": 5, "frames": 9_000_000, "episodes": 460_000, "elapsed": 900.0,
                "calls": 2}  # fmt: skip
    torch.save({"counters": counters}, runs / "modular_seed0" / "checkpoint.pt")  # update 5
    save(runs, dest=tmp_path / "resume" / runs.name)
    line = "modular_seed0: 5 updates, 9.0M env steps, 0.46M episodes, 15.0 min, 2 calls"
    assert line in capsys.readouterr().out
    torch.save({"counters": {"updates": 3}}, tmp_path / "bare.pt")
    assert summary(tmp_path / "bare.pt") == "3 updates"


def test_table1_runs_are_carried_phase_by_phase(tmp_path):
    runs = tmp_path / "runs" / "table1_faithful"
    (runs / "independent_seed0" / "train").mkdir(parents=True)  # training, as a population
    (runs / "independent_seed1" / "adapt").mkdir(parents=True)  # trained, now adapting
    (runs / "independent_seed1" / "train").mkdir()
    checkpoint(runs / "independent_seed0" / "train" / "checkpoint.pt", 7, "s0 train")
    checkpoint(runs / "independent_seed1" / "train" / "checkpoint.pt", 9, "s1 train")
    checkpoint(runs / "independent_seed1" / "adapt" / "checkpoint.pt", 3, "s1 adapt")
    torch.save({"updates": [7, 9], "seeds": [0, 1], "population": {}},
               runs / "independent_population_seeds0-1.pt")  # fmt: skip
    (runs / "manifest.json").write_text(json.dumps({"experiment": "table1"}))
    saved = save(runs, dest=tmp_path / "resume" / runs.name)
    assert sorted(p.name for p in saved) == [
        "independent_population_seeds0-1.pt.gz", "independent_seed0.train.pt.gz",
        "independent_seed1.adapt.pt.gz", "independent_seed1.train.pt.gz", "manifest.json"]  # fmt: skip
    restore(tmp_path / "resume" / runs.name, dest=tmp_path / "fresh")
    for phase in ("independent_seed0/train", "independent_seed1/train", "independent_seed1/adapt"):
        name = f"{phase}/checkpoint.pt"
        assert (tmp_path / "fresh" / name).read_bytes() == (runs / name).read_bytes()
    # the population's state names update 7 of seed 0: its previous checkpoint if the newer
    # one is ahead of the state file
    train = runs / "independent_seed0" / "train"
    prev = (train / "checkpoint.pt").replace(train / "checkpoint.prev.pt").read_bytes()
    checkpoint(train / "checkpoint.pt", 8, "ahead")
    save(runs, dest=tmp_path / "resume2")
    restore(tmp_path / "resume2", dest=tmp_path / "fresh2")
    assert (
        tmp_path / "fresh2" / "independent_seed0" / "train" / "checkpoint.pt"
    ).read_bytes() == prev
    # a name with a phase this layout does not have is refused
    (tmp_path / "resume2" / "independent_seed2.warmup.pt.gz").write_bytes(b"")
    with pytest.raises(CarryError, match=r"phase 'warmup', expected one of \('train', 'adapt'\)"):
        restore(tmp_path / "resume2", dest=tmp_path / "fresh3")

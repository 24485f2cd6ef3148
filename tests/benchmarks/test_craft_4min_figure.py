"""benchmarks/craft_4min_figure.py: the 4-minute runs grouped by settings, one figure."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from craft_4min_figure import main  # noqa: E402

CMD = "python benchmarks/craft_multitask.py --recipe fast --minutes 4 --target 0.90 --seed {s}"


def result(path: Path, seed: int, mean: float, extra: str = "", commit: str = "abc1234"):
    history = [{"minutes": m, "completion": c} for m, c in ((0.5, 0.2), (2.0, 0.7), (3.9, mean))]
    path.write_text(json.dumps({
        "mean": mean, "fps": 100_000.0 + seed, "minutes": 3.9, "commit": commit,
        "command": CMD.format(s=seed) + extra, "history": [*history, {"completion": mean}],
    }))  # fmt: skip


def test_runs_are_grouped_by_settings_and_drawn(tmp_path, capsys):
    res = tmp_path / "res"
    res.mkdir()
    result(res / "modular_fast_seed0.json", 0, 0.88, " threads=1", commit="aaa")
    result(res / "modular_fast_seed1.json", 1, 0.90, " threads=1", commit="bbb")
    result(res / "plain_2026-12-25_seed0.json", 0, 0.85)
    # the same code and settings measured again: named by its file's last part, not dropped
    result(res / "plain_2026-12-25b_seed0.json", 0, 0.84)
    groups = main(["--results", str(res), "--out", str(tmp_path / "fig" / "craft_4min")])
    assert list(groups) == ["threads=1 (aaa/bbb)", "the recipe as it is (abc1234)",
                            "the recipe as it is (abc1234, 2026-12-25b)"]  # fmt: skip
    out = capsys.readouterr().out
    assert (
        "threads=1 (aaa/bbb): final 0.880, 0.900 (mean 0.890), 100,000-100,001 env steps/s" in out
    )
    assert (tmp_path / "fig" / "craft_4min.png").stat().st_size > 10_000
    assert (tmp_path / "fig" / "craft_4min.svg").is_file()


def test_an_empty_folder_and_a_file_that_is_no_result_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="no result files in"):
        main(["--results", str(tmp_path), "--out", str(tmp_path / "f")])
    (tmp_path / "x_seed0.json").write_text(json.dumps({"mean": 0.5}))
    with pytest.raises(SystemExit, match=r"x_seed0.json: no history, fps, minutes, command"):
        main(["--results", str(tmp_path), "--out", str(tmp_path / "f")])

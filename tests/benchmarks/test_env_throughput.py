"""``benchmarks/env_throughput.py``'s thread table and the crafting world's headline."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import env_throughput  # noqa: E402

FORMS = ["float32", "uint8", "uint8 + emit_index", "emit_index, dense=False"]


def test_thread_table_interleaves_each_forms_three_settings(capsys, monkeypatch):
    built, measured = [], []
    make, rate = env_throughput.make_craft, env_throughput.loop_rate

    def spy_make(batch, sketch, **kwargs):
        built.append(kwargs.get("n_threads"))
        return make(batch, sketch, **kwargs)

    def spy_rate(env, seconds):
        measured.append((torch.get_num_threads(), env.n_threads))
        return rate(env, seconds)

    monkeypatch.setattr(env_throughput, "make_craft", spy_make)
    monkeypatch.setattr(env_throughput, "loop_rate", spy_rate)
    threads = torch.get_num_threads()
    table = env_throughput.thread_table(0.01, rounds=3)
    assert torch.get_num_threads() == threads  # restored
    assert built == [None, None, 2] * 4  # one world per setting, reused over the rounds
    assert measured == [(1, None), (2, None), (1, 2)] * 12  # interleaved within each round
    lines = capsys.readouterr().out.strip().splitlines()
    assert "median of 3 interleaved rounds" in lines[0]
    rows = lines[3:]
    assert [r.split("|")[1].strip() for r in rows] == FORMS
    assert list(table) == FORMS
    for row, form in zip(rows, FORMS):
        cells = [c.strip() for c in row.strip("|").split("|")]
        rates = [float(c.replace(",", "")) for c in (cells[1], cells[2], cells[4])]
        assert rates == [round(v) for v in table[form].values()], row
        assert all(r > 0 for r in rates), row
        assert re.fullmatch(r"\d+\.\d\dx", cells[3]) and re.fullmatch(r"\d+\.\d\dx", cells[5])


def test_craft_headline_names_the_best_setting(capsys, monkeypatch):
    table = {f: {"1 thread": 1.0, "2 torch threads": 2.0, "1 torch + 2 kernel threads": 3.0}
             for f in FORMS}  # fmt: skip
    table["float32"] = {"1 thread": 500.0, "2 torch threads": 900.0,
                        "1 torch + 2 kernel threads": 800.0}  # fmt: skip
    monkeypatch.setattr(env_throughput, "thread_table", lambda seconds, rounds: table)
    monkeypatch.setattr(env_throughput, "scalar_craft_rate", lambda seconds: 100.0)
    env_throughput.main(["--env", "craft", "--batches", "64", "4096", "--seconds", "0.01"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == (
        "craft: 900 steps/s at batch 4096 (float32, 2 torch threads, median), "
        "9x the scalar reference"
    )

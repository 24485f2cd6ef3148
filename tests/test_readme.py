"""The README's Python snippets run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_the_snippet_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # what a snippet writes (outputs/...) stays out of the checkout
    exec(compile(BLOCKS[index], f"README.md python block {index}", "exec"), {})

"""Shared test set-up: the test folders are sorted by layer (``envs/``, ``agent/``,
``trainer/``, ``benchmarks/``); helpers at this level (``behaviour_lock``) import from any."""

from __future__ import annotations

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

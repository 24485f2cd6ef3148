"""Shared test set-up: the test folders are sorted by layer (``envs/``, ``agent/``,
``trainer/``, ``benchmarks/``); helpers at this level (``behaviour_lock``, ``helpers``) import
from any. Hypothesis profiles: ``ci`` (the default, a bounded example budget so that the
property tests stay within the suite's time) and ``long`` (``--hypothesis-profile=long``, for
a nightly-style run)."""

from __future__ import annotations

import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

settings.register_profile(
    "ci", max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "long", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci")

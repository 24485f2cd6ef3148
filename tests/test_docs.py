"""The ``Examples`` blocks of every module's docstrings run and print what they show."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest
import torchrl_sketch.envs

import torchrl_sketch

MODULES = sorted(
    {
        m.name
        for pkg in (torchrl_sketch, torchrl_sketch.envs)  # envs/ is installed as a sub-package
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
        if m.name != "torchrl_sketch.train"  # the CLI entry point
    }
)


def test_every_layer_is_found():
    for layer in ("envs.craft.world", "sketch.discrete", "modules.policy", "trainer.loop"):
        assert f"torchrl_sketch.{layer}" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"

"""torchrl_sketch sets OMP_WAIT_POLICY=PASSIVE where torch is not loaded yet, never over the
user's own setting (torch's spinning OpenMP threads take the second core from the kernels)."""

import os
import subprocess
import sys

import pytest

CODE = "import os, sys; {first}import torchrl_sketch; print(os.environ.get('OMP_WAIT_POLICY'))"


@pytest.mark.parametrize(
    ("first", "env", "expected"),
    [("", None, "PASSIVE"), ("", "ACTIVE", "ACTIVE"), ("import torch; ", None, "None")],
)
def test_wait_policy(first, env, expected):
    environ = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if env is not None:
        environ["OMP_WAIT_POLICY"] = env
    out = subprocess.run([sys.executable, "-c", CODE.format(first=first)], env=environ,
                         capture_output=True, text=True, check=True)  # fmt: skip
    assert out.stdout.strip().splitlines()[-1] == expected

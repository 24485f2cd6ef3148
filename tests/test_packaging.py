"""The wheel: built from the repository, installed (not editable) into a fresh virtual
environment, it carries its Hydra configs and console scripts, and trains and evaluates from a
folder outside the checkout."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.cfg", "README.md", "LICENSE", "torchrl_sketch", "envs", "conf")


def _run(cmd: list[str], cwd: Path, env: dict | None = None, timeout: int = 300):
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    return res


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    """(venv python, its bin folder, a work folder outside the checkout)."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    dist = root / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--quiet", "-w", str(dist), str(src)], cwd=root)  # fmt: skip
    (wheel,) = dist.glob("torchrl_sketch-*.whl")
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=root)
    py = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
          "--quiet", str(wheel)], cwd=root)  # fmt: skip
    # the dependencies (torch, torchrl, ...) come from this interpreter's site-packages, after
    # the fresh environment's own (which holds the wheel's torchrl_sketch)
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=root).stdout.strip())  # fmt: skip
    (site / "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    work = root / "work"
    work.mkdir()
    return py, venv / "bin", work, wheel


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env["WANDB_MODE"] = "offline"
    return env


def test_wheel_holds_the_configs_and_scripts(wheel_env):
    *_, wheel = wheel_env
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        entry = next(n for n in names if n.endswith("entry_points.txt"))
        scripts = z.read(entry).decode()
    assert "torchrl_sketch/conf/config.yaml" in names
    assert "torchrl_sketch/conf/recipe/fast.yaml" in names
    assert "torchrl_sketch/envs/data/craft.yaml" in names
    assert "torchrl_sketch/envs/cliff/assets/cliff_ant.xml" in names
    assert "torchrl-sketch-train = torchrl_sketch.train:main" in scripts
    assert "torchrl-sketch-evaluate = torchrl_sketch.evaluate:main" in scripts


def test_installed_wheel_trains_and_evaluates_outside_the_checkout(wheel_env):
    py, bin_dir, work, _ = wheel_env
    env = _clean_env()
    where = _run([str(py), "-c", "import torchrl_sketch, torchrl_sketch.train as t; "
                  "print(torchrl_sketch.__file__); print(t.CONF)"], cwd=work, env=env).stdout  # fmt: skip
    module, conf = where.split()
    assert str(REPO) not in module and str(work.parent / "venv") in module
    assert conf.endswith("torchrl_sketch/conf") and str(REPO) not in conf
    job = _run([str(bin_dir / "torchrl-sketch-train"), "--cfg", "job"], cwd=work, env=env).stdout
    assert "frames_per_batch: 16384" in job and "recipe: fast" in job
    run = work / "run"
    _run([str(bin_dir / "torchrl-sketch-train"), "logger=csv", "threads=1", "env.n_envs=8",
          "collector.frames_per_batch=80", "collector.max_updates=3", "eval.every=0",
          "eval.episodes_per_task=2", "eval.n_envs=20", f"hydra.run.dir={run}"],
         cwd=work, env=env)  # fmt: skip
    final = json.loads((run / "final.json").read_text())
    assert final["update"] == 3 and final["frames"] == 240
    result = json.loads((run / "result.json").read_text())
    assert result["calls"] == 1 and result["final"] == final and result["frames"] == 240
    assert result["config"]["collector"]["max_updates"] == 3
    res = _run([str(bin_dir / "torchrl-sketch-evaluate"), f"checkpoint={run / 'checkpoint.pt'}",
                "episodes=2", "n_envs=20", f"out={work / 'eval'}"], cwd=work, env=env)  # fmt: skip
    table = json.loads((work / "eval" / "evaluation.json").read_text())
    assert table["update"] == 3 and set(table["per_task"]) == set(final["per_task"])
    assert "completion" in res.stdout

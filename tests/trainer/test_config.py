"""Configuration from one source: the schemas hold every default and type; the YAML groups only
select a schema and override; bad keys and values fail at start-up, naming them."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_sketch.trainer import Trainer
from torchrl_sketch.trainer.config import (
    AGENT_CONFIGS,
    ENV_CONFIGS,
    CollectorConfig,
    ConfigError,
    CurriculumConfig,
    EvalConfig,
    LoggerConfig,
    LossConfig,
    OptimConfig,
    make_config,
)

REPO = Path(__file__).resolve().parents[2]
CONF = REPO / "conf"
SCHEMAS = {"loss": LossConfig, "optim": OptimConfig, "curriculum": CurriculumConfig,
           "collector": CollectorConfig, "eval": EvalConfig, "logger": LoggerConfig}  # fmt: skip


def composed(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def test_a_typo_in_a_key_fails_at_start_up_naming_it():
    with pytest.raises(Exception, match=r"max_subtask_stpes"):
        composed("env.max_subtask_stpes=5")
    with pytest.raises(ConfigError, match=r"Key 'max_subtask_stpes' not in 'CraftEnvConfig'"):
        make_config({"env": {"max_subtask_stpes": 5}})
    with pytest.raises(ConfigError, match=r"full_key: sead"):
        Trainer({"sead": 3})


def test_a_wrong_typed_value_fails_at_start_up_naming_the_key():
    with pytest.raises(Exception, match=r"Error merging override loss.gamma=fast"):
        composed("loss.gamma=fast")
    with pytest.raises(ConfigError, match=r"(?s)'many'.*full_key: env.n_envs"):
        make_config({"env": {"n_envs": "many"}})
    with pytest.raises(ConfigError, match=r"(?s)full_key: agent.critic_hidden\[1\]"):
        make_config({"agent": {"critic_hidden": [64, "wide"]}})


def test_unknown_world_or_agent_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown env 'doom'; valid envs: \['cliff', 'craft'"):
        make_config({"env": {"name": "doom"}})
    valid = re.escape(str(sorted(AGENT_CONFIGS)))
    with pytest.raises(ConfigError, match=rf"unknown agent 'jointt'; valid agents: {valid}"):
        make_config({"agent": {"name": "jointt"}})


def test_the_cli_refuses_a_typo_before_building_anything():
    out = subprocess.run(
        [sys.executable, "-m", "torchrl_sketch.train", "eval.evry=3"],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode != 0
    assert "evry" in out.stderr and "EvalConfig" in out.stderr


def test_python_mappings_and_the_cli_get_the_same_defaults():
    cli = composed("recipe=slices")
    py = make_config({})
    assert OmegaConf.to_container(cli.env) == OmegaConf.to_container(py.env)
    for group in [*SCHEMAS, "agent", "checkpoint"]:
        assert OmegaConf.to_container(cli[group]) == OmegaConf.to_container(py[group]), group
    assert make_config({"env": {"name": "cliff"}}).env.max_subtask_steps == 500


@pytest.mark.parametrize("group", sorted([*SCHEMAS, "env", "agent"]))
def test_group_files_only_select_and_override(group):
    """No group file repeats a schema default (which would be a second source of truth)."""
    for path in sorted((CONF / group).glob("*.yaml")):
        data = yaml.safe_load(path.read_text()) or {}
        defaults = data.pop("defaults")
        assert defaults[-1] == "_self_" and defaults[0].startswith("schema"), path
        if group == "env":
            schema = ENV_CONFIGS[defaults[0].removeprefix("schema_")]
        elif group == "agent":
            schema = AGENT_CONFIGS[defaults[0].removeprefix("schema_")]
        else:
            schema = SCHEMAS[group]
        base = {f.name: getattr(schema(), f.name) for f in fields(schema)}
        for key, value in data.items():
            assert key in base, f"{path}: {key} is not an option of {schema.__name__}"
            assert value != base[key], f"{path}: {key}={value!r} repeats the schema default"

"""One loader for every world's data file (``envs/data/{craft,maze,cliff}.yaml``).

Each world keeps its rules as data: a YAML file (or an already-parsed mapping) read here and
handed, with a label naming its source, to the world's own parse function, which validates every
entry and builds a frozen rules dataclass. Bad input fails early: a missing file, a YAML syntax
error (named by file, line and column), a top level that is not a mapping, a missing field or an
unknown one (a misspelt ``recipies:`` is refused, naming the fields the world knows).
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

__all__ = ["default_rules_path", "read_rules", "check_fields", "as_list", "load_rules"]

R = TypeVar("R")
DICT_SOURCE = "<dict>"


def default_rules_path(name: str) -> Path:
    """Path of the packaged data file ``envs/data/{name}.yaml``."""
    return Path(str(importlib.resources.files("torchrl_sketch.envs") / "data" / f"{name}.yaml"))


def read_rules(
    path: str | Path | Mapping[str, Any] | None, name: str, what: str
) -> tuple[Any, str]:
    """Reads a world's data file.

    Args:
        path: a YAML file, an already-parsed mapping, or ``None`` for the packaged default.
        name: the world's name (``craft``, ``maze``, ``cliff``): the default file's stem.
        what: how error messages call the file (``"crafting rules"``, ...).

    Returns:
        ``(data, source)``: the parsed YAML and the label error messages name it by (the path,
        or ``"<dict>"`` for a mapping).

    Raises:
        FileNotFoundError: no such file.
        ValueError: a YAML syntax error, naming the file, line and column; a file that is not
            UTF-8 text, naming the file and the byte.
    """
    if isinstance(path, Mapping):
        return path, DICT_SOURCE
    path = default_rules_path(name) if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file {str(path)!r} does not exist")
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8")), str(path)
    except UnicodeDecodeError as e:
        raise ValueError(
            f"{path}: byte {e.start}: the {what} file is not UTF-8 text ({e.reason})"
        ) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "?"
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ValueError(f"{path}: {where}: invalid YAML in the {what} file: {problem}") from None


def check_fields(
    data: Any, source: str, required: Collection[str], optional: Collection[str] = ()
) -> Mapping[str, Any]:
    """Checks the top level of a data file: a mapping with every required field and no others.

    Returns:
        ``data`` (a mapping).

    Raises:
        ValueError: not a mapping, missing fields, or an unknown field (naming the known ones).
    """
    if not isinstance(data, Mapping):
        raise ValueError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{source}: missing field(s) {missing}")
    known = [*required, *optional]
    unknown = [k for k in data if k not in known]
    if unknown:
        raise ValueError(f"{source}: unknown field(s) {unknown}; known fields: {known}")
    return data


def as_list(value: Any, what: str, source: str) -> list:
    """``value`` as a list, refusing anything but a list or tuple."""
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{source}: {what} must be a list, got {value!r}")
    return list(value)


def load_rules(
    path: str | Path | Mapping[str, Any] | None,
    name: str,
    what: str,
    parse: Callable[[Any, str], R],
) -> R:
    """Reads a world's data file (:func:`read_rules`) and parses it with ``parse(data, source)``."""
    data, source = read_rules(path, name, what)
    return parse(data, source)

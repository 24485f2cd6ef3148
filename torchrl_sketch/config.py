"""Reading nested Hydra-style config mappings."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["cfg_get"]


def cfg_get(cfg: Mapping, path: str, default: Any = None) -> Any:
    """``cfg["a"]["b"]`` for ``path="a.b"``; ``default`` where a level is missing or None."""
    node: Any = cfg
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node or node[part] is None:
            return default
        node = node[part]
    return node

"""Generate every ``schemas/*.json`` file: ``python -m goalnet_data.sources.schema_files [--check]``.

The shard schema's files come from :mod:`goalnet_data.shards.schema_files`, each source's own (the MCAP input
contract) from its registry plugin's ``schema_files``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from goalnet_data.shards import schema_files as shard_files
from goalnet_data.sources.registry import available_plugins

SCHEMAS_DIR = shard_files.SCHEMAS_DIR


def all_generators() -> dict[str, Callable[[], dict[str, Any]]]:
    """File name -> content function, the shard schema's and every registered source's.

    Raises:
        ValueError: two owners declare one file name.
    """
    out = dict(shard_files.GENERATORS)
    for plugin in available_plugins():
        for name, fn in plugin.schema_files().items():
            if name in out:
                raise ValueError(f"schema file {name} is declared twice (source {plugin.name})")
            out[name] = fn
    return out


GENERATORS = all_generators()
"""Every generated file (computed at import)."""


def render(name: str) -> str:
    """The exact text of one generated file."""
    return shard_files.render(name, GENERATORS)


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check, compare) every generated schema file."""
    return shard_files.main(argv, GENERATORS)


if __name__ == "__main__":
    sys.exit(main())

"""Generate the shard schema files in ``schemas/`` from code: ``python -m goalnet_data.shards.schema_files``.

``--check`` exits non-zero when the files on disk differ from what the code declares (the drift test runs it).
This module knows only the shard schema (``shards/`` imports no source); the sources' own schema files (the MCAP
input contract) are declared by their registry plugins, and ``python -m goalnet_data.sources.schema_files``
writes or checks every file, the shard schema's included.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from goalnet_data.shards import schema as shard_schema

SCHEMAS_DIR = Path(__file__).resolve().parents[2] / "schemas"

GENERATORS: dict[str, Callable[[], dict[str, Any]]] = {
    "actor_sample.schema.json": shard_schema.describe,
}
"""File name in schemas/ -> function returning its JSON content."""


def render(name: str, generators: dict[str, Callable[[], dict[str, Any]]] | None = None) -> str:
    """The exact text of one generated file."""
    return json.dumps((generators or GENERATORS)[name](), indent=2, sort_keys=False) + "\n"


def main(argv: list[str] | None = None, generators: dict[str, Callable[[], dict[str, Any]]] | None = None) -> int:
    """Write (or with --check, compare) every generated schema file (``generators``: default :data:`GENERATORS`)."""
    generators = generators or GENERATORS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    parser.add_argument("--dir", type=Path, default=SCHEMAS_DIR)
    args = parser.parse_args(argv)
    stale = []
    for name in generators:
        path = args.dir / name
        text = render(name, generators)
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(str(path))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print("stale schema files (run python -m goalnet_data.sources.schema_files): " + ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

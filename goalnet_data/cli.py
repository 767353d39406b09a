"""The ``goalnet-data`` command line: one subcommand per stage, a thin layer over library functions.

Subcommands register themselves through a ``register(subparsers)`` function in their own module, listed in
:data:`SUBCOMMAND_MODULES`; a module that cannot be imported (an optional dependency missing) is skipped and
its subcommand reports why when called.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from goalnet_data import __version__

SUBCOMMAND_MODULES: tuple[str, ...] = (
    "goalnet_data.pipeline.cli",
    "goalnet_data.sources.synthetic.cli",
    "goalnet_data.realism.cli",
)
"""Modules providing ``register(subparsers)``; each adds one or more subcommands."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="goalnet-data",
        description="goalnet preprocessing: driving logs -> sharded, schema-versioned Arrow datasets",
    )
    parser.add_argument("--version", action="version", version=f"goalnet-data {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and name.startswith(exc.name):
                continue  # the subcommand's module is not part of this version
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``goalnet-data``; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())

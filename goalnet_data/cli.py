"""The ``goalnet-data`` command line: one subcommand per stage, a thin layer over library functions.

Subcommands register themselves through a ``register(subparsers)`` function in their own module, listed in
:data:`SUBCOMMAND_MODULES`; a module that cannot be imported (an optional dependency missing) is skipped and
its subcommand reports why when called.

Every goalnet command line (``goalnet-data`` and its subcommands, ``goalnet-train``, ``goalnet-eval``, the
experiment runner) is made with :class:`Parser`, so they behave alike: no prefix matching of option names,
every option's default in ``--help``, a description for every subcommand (its one-line help when none is
given), docstring markup stripped (:func:`plain_text`). :func:`check_out_file` / :func:`check_out_dir` check an
``--out`` before any work starts.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys
import textwrap
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from goalnet_data import __version__, _ext

SUBCOMMAND_MODULES: tuple[str, ...] = (
    "goalnet_data.pipeline.cli",
    "goalnet_data.sources.synthetic.cli",
    "goalnet_data.export.cli",
    "goalnet_data.realism.cli",
)
"""Modules providing ``register(subparsers)``; each adds one or more subcommands."""


class HelpFormatter(argparse.HelpFormatter):
    """Shows every optional option's default (unless its help says it; ``none``: not given); keeps paragraphs."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            not action.option_strings
            or action.required
            or default is False
            or default == argparse.SUPPRESS
            or "default" in text.lower()
            or isinstance(action, argparse._VersionAction | argparse._HelpAction)
        ):
            return action.help
        if default is None:
            shown = "none"
        elif isinstance(default, list | tuple):
            shown = ", ".join(map(str, default))
        else:
            shown = "%(default)s"
        return f"{text} (default: {shown})".lstrip()

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        paragraphs = [p for p in re.split(r"\n\s*\n", text.strip()) if p.strip()]
        return "\n\n".join(
            textwrap.fill(" ".join(p.split()), width, initial_indent=indent, subsequent_indent=indent)
            for p in paragraphs
        )


class _Subcommands(argparse._SubParsersAction):  # type: ignore[type-arg]
    """``add_subparsers`` action whose parsers are :class:`Parser` s with a description."""

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        help_text = kwargs.get("help")
        if kwargs.get("description") is None and isinstance(help_text, str) and help_text:
            kwargs["description"] = help_text[0].upper() + help_text[1:] + "."
        kwargs.setdefault("allow_abbrev", False)
        kwargs.setdefault("formatter_class", HelpFormatter)
        parser: argparse.ArgumentParser = super().add_parser(name, **kwargs)
        return parser


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with goalnet's conventions (see the module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        kwargs.setdefault("formatter_class", HelpFormatter)
        if isinstance(kwargs.get("description"), str):
            kwargs["description"] = plain_text(kwargs["description"])
        super().__init__(*args, **kwargs)
        self.register("action", "parsers", _Subcommands)

    def add_subparsers(self, **kwargs: Any) -> Any:
        """As argparse's, with sub-parsers of this class."""
        kwargs.setdefault("parser_class", Parser)
        return super().add_subparsers(**kwargs)


def plain_text(doc: str) -> str:
    """A docstring as help text: RST roles and literals (``:class:`X```, double backquotes, ``::``) made plain."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", doc)
    text = text.replace("``", "").replace("::", ":")
    return text


def check_out_file(path: str | Path, option: str = "--out", suffixes: Iterable[str] | None = None) -> Path:
    """Check an output file path before any work: not a directory, a known suffix, a writable folder.

    Args:
        path: the path given.
        option: the option's name, for the message.
        suffixes: allowed suffixes (lower case, with the dot); None: any.

    Returns:
        The path.

    Raises:
        ValueError: a one-line message naming the option and the path.
    """
    out = Path(path)
    if out.is_dir():
        raise ValueError(f"{option} {out}: is a directory, expected a file name")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if out.suffix.lower() not in allowed:
            raise ValueError(
                f"{option} {out}: unknown file type {out.suffix or '(none)'!r}, use one of {', '.join(allowed)}"
            )
    _check_parent(out, option)
    return out


def check_out_dir(path: str | Path, option: str = "--out") -> Path:
    """Check an output directory path before any work: not an existing file, inside a writable folder."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{option} {out}: exists and is not a directory")
    if out.is_dir():
        if not os.access(out, os.W_OK | os.X_OK):
            raise ValueError(f"{option} {out}: directory is not writable")
        return out
    _check_parent(out, option)
    return out


def _check_parent(out: Path, option: str) -> None:
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {out}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {out}: cannot write in {parent}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand."""
    parser = Parser(
        prog="goalnet-data",
        description="goalnet preprocessing: driving logs -> sharded, schema-versioned Arrow datasets",
    )
    parser.add_argument("--version", action="version",
                        version=f"goalnet-data {__version__} (build kernels: {_ext.backend()})")  # fmt: skip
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

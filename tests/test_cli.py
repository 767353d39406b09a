"""One CLI: the conventions every goalnet command line shares (goalnet_data.cli.Parser)."""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from goalnet_data.cli import build_parser, check_out_dir, check_out_file, main, plain_text


def _model_parsers() -> list[argparse.ArgumentParser]:
    pytest.importorskip("torch")
    from goalnet_model.cli import eval_parser, train_parser

    return [train_parser(), eval_parser()]


def _all_parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    root = build_parser()
    yield "goalnet-data", root
    for action in root._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield f"goalnet-data {name}", sub
    for p in _model_parsers():
        yield p.prog, p


def test_no_prefix_matching_anywhere() -> None:
    for name, parser in _all_parsers():
        assert parser.allow_abbrev is False, name


def test_every_option_shows_its_default_and_every_command_has_a_description() -> None:
    for name, parser in _all_parsers():
        assert parser.description, f"{name} has no description"
        assert "``" not in parser.format_help(), f"{name}: raw RST in help"
        formatter = parser._get_formatter()
        for action in parser._actions:
            if not action.option_strings or action.help == argparse.SUPPRESS:
                continue
            default = action.default
            if action.required or default in (False, argparse.SUPPRESS) or isinstance(action, argparse._VersionAction):
                continue
            text = formatter._expand_help(action) if action.help is not None else ""
            assert "default" in text.lower(), f"{name} {action.option_strings}: default {default!r} not in help"


def test_prefixes_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["inspect", "x", "--row", "3"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --row" in capsys.readouterr().err
    from goalnet_model.cli import train_main

    assert train_main(["--shard", "x", "--out", "y"]) == 2


def test_same_names_for_the_same_things() -> None:
    parsers = dict(_all_parsers())
    for name in ("goalnet-data build", "goalnet-data synth", "goalnet-train", "goalnet-eval"):
        options = {o for a in parsers[name]._actions for o in a.option_strings}
        assert "--quiet" in options, name
    synth = parsers["goalnet-data synth"].parse_args(["--out", "x", "--version", "v1.0-mini"])
    assert synth.version_name == "mini"  # the same spelling build --version takes
    old = parsers["goalnet-data synth"].parse_args(["--out", "x", "--version-name", "mini"])
    assert old.version_name == "mini"  # the old spelling still works, hidden
    build = parsers["goalnet-data build"].parse_args(["--source", "nuscenes", "--out", "x", "--no-progress"])
    assert build.quiet is True


def test_plain_text_strips_docstring_markup() -> None:
    doc = "Reads ``x.toml`` with :class:`~pkg.Thing` and :func:`run`.\n\nUsage::\n\n    run it"
    assert plain_text(doc) == "Reads x.toml with pkg.Thing and run.\n\nUsage:\n\n    run it"


def test_out_checks(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    assert check_out_file(tmp_path / "new" / "a.png", suffixes=(".png",)) == tmp_path / "new" / "a.png"
    with pytest.raises(ValueError, match=r"--out .*a\.gif: unknown file type '\.gif', use one of \.png"):
        check_out_file(tmp_path / "a.gif", suffixes=(".png",))
    with pytest.raises(ValueError, match="is a directory"):
        check_out_file(tmp_path / "dir")
    with pytest.raises(ValueError, match="is not a directory"):
        check_out_file(tmp_path / "file" / "a.png")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        check_out_dir(tmp_path / "file")
    assert check_out_dir(tmp_path / "dir" / "new" / "deeper") == tmp_path / "dir" / "new" / "deeper"
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(ValueError, match="cannot write"):
            check_out_dir(locked / "ds")


def test_build_refuses_a_file_as_out_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("x")
    assert main(["build", "--source", "nuscenes", "--out", str(tmp_path / "file"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists and is not a directory" in err[0]

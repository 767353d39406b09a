"""The source registry: every ``goalnet-data build --source NAME`` comes from a :class:`SourcePlugin`.

A source lives in ``goalnet_data/sources/<name>/`` and declares, in a light ``plugin.py`` (no heavy imports: it
is imported to draw ``--help``):

- **options**: a frozen dataclass whose fields are made with :func:`option` (flag, help, type, nargs); the build
  parser gets those flags, and the source receives an instance of that dataclass (typed, validated by its
  ``__post_init__`` and the plugin's ``validate``), never an ``argparse.Namespace``;
- **categories**: the source's own type names mapped onto :class:`~goalnet_data.scene.AgentCategory` (shown in
  the README table and tested);
- **input fingerprint**: ``input_files(source)`` lists ``(name, path)`` of every file a build reads;
  :func:`input_fingerprint` hashes them, and the source's ``describe()["inputs_sha256"]`` is that value;
- **factory**: ``factory(options)`` returns a :class:`~goalnet_data.pipeline.source.SceneSource`.

Registering a source is one line in :data:`PLUGINS` (name -> module holding ``PLUGIN``). Two sources may declare
the same flag (``--dataroot``, ``--split``) when its type and arity agree; a flag the chosen source does not
declare is refused with a message naming the sources that take it.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import importlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.source import SceneSource
from goalnet_data.scene.categories import AgentCategory

PLUGINS: dict[str, str] = {
    "nuscenes": "goalnet_data.sources.nuscenes.plugin",
    "mcap": "goalnet_data.sources.mcap.plugin",
    "av2": "goalnet_data.sources.av2.plugin",
    "womd": "goalnet_data.sources.womd.plugin",
}
"""Source name -> module with a module-level ``PLUGIN`` (one line per source)."""

OptionsT = TypeVar("OptionsT")
_CLI = "goalnet_cli"


class SourceOptionError(GoalnetError):
    """Options that the chosen source cannot use (unknown flag, missing or contradictory value)."""


@dataclasses.dataclass(frozen=True)
class OptionSpec:
    """How one option field appears on the command line.

    Attributes:
        flag: the flag (``--dataroot``).
        help: help text.
        type: converter of one value (``str``, ``int``, ``float``); ignored for switches.
        nargs: argparse ``nargs`` (``"+"``: a tuple of values).
        metavar: shown in the help.
        choices: allowed values.
        switch: a flag without a value (``store_true``).
    """

    flag: str
    help: str
    type: Callable[[str], Any] = str
    nargs: str | None = None
    metavar: str | None = None
    choices: tuple[str, ...] | None = None
    switch: bool = False

    def signature(self) -> tuple[Any, ...]:
        """What two sources sharing the flag must agree on (choices may differ: each source checks its own)."""
        return (self.type, self.nargs, self.switch)


def option(
    flag: str,
    help: str,
    *,
    default: Any = None,
    type: Callable[[str], Any] = str,
    nargs: str | None = None,
    metavar: str | None = None,
    choices: Sequence[str] | None = None,
    switch: bool = False,
) -> Any:
    """A dataclass field that is also a CLI option (see :class:`OptionSpec`)."""
    spec = OptionSpec(flag, help, type, nargs, metavar, tuple(choices) if choices else None, switch)
    return dataclasses.field(default=False if switch else default, metadata={_CLI: spec})


def _no_check(options: Any) -> None:
    """Default validation: the options dataclass checks itself."""


@dataclasses.dataclass(frozen=True)
class SourcePlugin(Generic[OptionsT]):
    """What a source declares (see the module docstring).

    Attributes:
        name: the ``--source`` value.
        summary: one line for ``--help``.
        options: the frozen options dataclass (fields made with :func:`option`).
        factory: options -> scene source.
        categories: the source's type name -> category (every name the source maps; unknown names: OTHER
            unless the source says otherwise in ``category_note``).
        input_files: source -> ``(name, path)`` of every file its build reads, for :func:`input_fingerprint`.
        validate: raises :class:`SourceOptionError` for options that cannot work together.
        category_note: how names missing from ``categories`` are mapped.
        schema_files: generated ``schemas/`` files this source owns (file name -> JSON content function).
    """

    name: str
    summary: str
    options: type[OptionsT]
    factory: Callable[[OptionsT], SceneSource]
    categories: Callable[[], Mapping[str, AgentCategory]]
    input_files: Callable[[Any], Iterable[tuple[str, Path]]]
    validate: Callable[[OptionsT], None] = _no_check
    category_note: str = "names not listed map to OTHER"
    schema_files: Callable[[], Mapping[str, Callable[[], dict[str, Any]]]] = dict

    def __post_init__(self) -> None:
        """The options class must be a dataclass whose fields all carry an :class:`OptionSpec`."""
        if not dataclasses.is_dataclass(self.options):
            raise TypeError(f"source {self.name}: options must be a dataclass")
        for f in dataclasses.fields(self.options):
            if _CLI not in f.metadata:
                raise TypeError(f"source {self.name}: option field {f.name} is not made with registry.option()")

    def option_specs(self) -> dict[str, OptionSpec]:
        """Field name -> CLI spec, in declaration order."""
        return {f.name: f.metadata[_CLI] for f in dataclasses.fields(self.options)}  # type: ignore[arg-type]

    def make_options(self, given: Mapping[str, Any]) -> OptionsT:
        """Typed options from ``{field: value}`` (missing fields keep their defaults), validated.

        Raises:
            SourceOptionError: unknown field, or a value the options class or ``validate`` refuses.
        """
        specs = self.option_specs()
        unknown = sorted(set(given) - set(specs))
        if unknown:
            raise SourceOptionError(f"--source {self.name} has no option(s) {', '.join(unknown)}")
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in given.items()}
        for k, v in values.items():
            allowed = specs[k].choices
            if allowed is not None and v not in allowed:
                raise SourceOptionError(
                    f"--source {self.name}: {specs[k].flag} must be one of {', '.join(allowed)}, got {v!r}"
                )
        try:
            opts = self.options(**values)
        except (TypeError, ValueError) as exc:
            raise SourceOptionError(f"--source {self.name}: {exc}") from None
        self.validate(opts)
        return opts

    def create(self, options: OptionsT) -> SceneSource:
        """The scene source for validated options."""
        return self.factory(options)


def load_plugin(name: str) -> SourcePlugin[Any]:
    """The registered plugin ``name``.

    Raises:
        SourceOptionError: no source of that name, or its module is missing from this installation.
    """
    if name not in PLUGINS:
        raise SourceOptionError(f"unknown source {name!r}; available: {', '.join(sorted(PLUGINS))}")
    try:
        module = importlib.import_module(PLUGINS[name])
    except ModuleNotFoundError as exc:
        if exc.name and PLUGINS[name].startswith(exc.name):
            raise SourceOptionError(f"--source {name} is not available in this version of goalnet") from None
        raise
    plugin = module.PLUGIN
    if not isinstance(plugin, SourcePlugin) or plugin.name != name:
        raise TypeError(f"{PLUGINS[name]}.PLUGIN is not the SourcePlugin of {name!r}")
    return plugin


def available_plugins() -> list[SourcePlugin[Any]]:
    """Every registered plugin whose module imports, in name order."""
    out = []
    for name in sorted(PLUGINS):
        try:
            out.append(load_plugin(name))
        except SourceOptionError:
            continue
    return out


def _shared_flags(plugins: Sequence[SourcePlugin[Any]]) -> dict[str, tuple[str, OptionSpec, list[str]]]:
    """Flag -> (field name, spec, sources declaring it); raises TypeError for a flag declared two ways."""
    flags: dict[str, tuple[str, OptionSpec, list[str]]] = {}
    for p in plugins:
        for field, spec in p.option_specs().items():
            if spec.flag in flags:
                f0, s0, names = flags[spec.flag]
                if f0 != field or s0.signature() != spec.signature():
                    raise TypeError(f"sources {names[0]} and {p.name} declare {spec.flag} differently")
                names.append(p.name)
            else:
                flags[spec.flag] = (field, spec, [p.name])
    return flags


def add_source_arguments(parser: argparse.ArgumentParser, plugins: Sequence[SourcePlugin[Any]] | None = None) -> None:
    """Add ``--source`` and every source's options to a build parser.

    Source options default to ``argparse.SUPPRESS``: a flag not given is absent from the namespace, so
    :func:`options_from_namespace` can tell a flag given for the wrong source from a default.
    """
    plugins = list(available_plugins() if plugins is None else plugins)
    parser.add_argument(
        "--source",
        required=True,
        choices=[p.name for p in plugins],
        help="input format: " + "; ".join(f"{p.name}: {p.summary}" for p in plugins),
    )
    group = parser.add_argument_group("source options (the sources that take each option are in brackets)")
    for flag, (field, spec, names) in _shared_flags(plugins).items():
        texts = {p.name: p.option_specs()[field].help for p in plugins if p.name in names}
        choices = [c for p in plugins if p.name in names for c in (p.option_specs()[field].choices or ())]
        if len(set(texts.values())) == 1:
            text = f"[{', '.join(names)}] {next(iter(texts.values()))}"
        else:
            text = "; ".join(f"[{n}] {t}" for n, t in texts.items())
        kwargs: dict[str, Any] = {"dest": field, "default": argparse.SUPPRESS, "help": text}
        if spec.switch:
            kwargs["action"] = "store_true"
        else:
            kwargs.update(type=spec.type, metavar=spec.metavar, choices=list(dict.fromkeys(choices)) or None)
            if spec.nargs is not None:
                kwargs["nargs"] = spec.nargs
        group.add_argument(flag, **kwargs)


def options_from_namespace(plugin: SourcePlugin[OptionsT], args: argparse.Namespace) -> OptionsT:
    """The chosen source's typed options from a namespace parsed with :func:`add_source_arguments`'s flags.

    Raises:
        SourceOptionError: a flag of another source was given, or the options are invalid.
    """
    flags = _shared_flags(available_plugins())
    mine = plugin.option_specs()
    given = vars(args)
    foreign = [
        f"{flag} (an option of {', '.join(names)})"
        for flag, (field, _, names) in flags.items()
        if field in given and field not in mine
    ]
    if foreign:
        raise SourceOptionError(f"--source {plugin.name} does not take {'; '.join(foreign)}")
    return plugin.make_options({k: given[k] for k in mine if k in given})


def input_fingerprint(files: Iterable[tuple[str, Path]]) -> str:
    """``sha256:<hex>`` over ``name:sha256(file)`` lines, in the order given (a source lists them sorted)."""
    from goalnet_data.shards.io import sha256_file

    digest = hashlib.sha256()
    for name, path in files:
        digest.update(f"{name}:{sha256_file(path)}\n".encode())
    return "sha256:" + digest.hexdigest()


def category_of(
    table: Mapping[str, AgentCategory], name: str, default: AgentCategory = AgentCategory.OTHER
) -> AgentCategory:
    """``table[name]``, or ``default`` for a name the source does not list."""
    return table.get(name, default)

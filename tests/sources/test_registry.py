"""The source registry: plugins, the build parser made from them, the import rules and the schema files."""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import io
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from goalnet_data.cli import build_parser, main
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.sources import registry
from goalnet_data.sources.registry import SourceOptionError, SourcePlugin, option
from goalnet_data.testing import ToySource

PKG = Path(__file__).resolve().parents[2] / "goalnet_data"


def _build_help() -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        build_parser().parse_args(["build", "--help"])
    return buf.getvalue()


def test_every_registered_source_loads_and_declares_everything() -> None:
    plugins = registry.available_plugins()
    assert [p.name for p in plugins] == sorted(registry.PLUGINS)  # all four import in this environment
    for p in plugins:
        assert p.summary and p.option_specs()
        table = p.categories()
        assert table and all(isinstance(c, AgentCategory) for c in table.values())
        assert any(c.is_vehicle for c in table.values()), p.name
        for field, spec in p.option_specs().items():
            assert spec.flag.startswith("--") and spec.help, (p.name, field)


def test_build_help_comes_from_the_registry() -> None:
    text = _build_help()
    for p in registry.available_plugins():
        assert p.name in text
        for spec in p.option_specs().values():
            assert spec.flag in text
    assert "[av2]" in text and "[womd]" in text and "[nuscenes]" in text and "[mcap]" in text


def test_a_flag_of_another_source_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(["build", "--source", "av2", "--input", "x.mcap", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "--source av2 does not take --input (an option of mcap, womd)" in err
    assert main(["build", "--source", "nuscenes", "--targets", "all", "--out", str(out)]) == 1
    assert "--targets (an option of av2, womd)" in capsys.readouterr().err
    assert main(["build", "--source", "womd", "--targets", "focal", "--out", str(out)]) == 1
    assert "--targets must be one of all, predict, interest, got 'focal'" in capsys.readouterr().err
    assert main(["build", "--source", "av2", "--out", str(out)]) == 1
    assert "--source av2 needs --dataroot DIR" in capsys.readouterr().err
    assert not out.exists()


# --- adding a source: its own module and one registration line ---------------------------------------------


@dataclasses.dataclass(frozen=True)
class ToyOptions:
    scenes: int = option("--toy-scenes", "number of toy scenes", default=1, type=int)
    split: str | None = option("--split", "split name written into the rows")

    def __post_init__(self) -> None:
        if self.scenes < 1:
            raise ValueError(f"--toy-scenes must be >= 1, got {self.scenes}")


def _toy_plugin() -> SourcePlugin[ToyOptions]:
    return SourcePlugin(
        name="toy",
        summary="toy worlds for the registry test",
        options=ToyOptions,
        factory=lambda o: ToySource(o.scenes),
        categories=lambda: {"car": AgentCategory.CAR},
        input_files=lambda s: [],
    )


@pytest.fixture
def toy_registered(monkeypatch: pytest.MonkeyPatch) -> None:
    module = types.ModuleType("goalnet_test_toy_plugin")
    module.PLUGIN = _toy_plugin()  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "goalnet_test_toy_plugin", module)
    monkeypatch.setitem(registry.PLUGINS, "toy", "goalnet_test_toy_plugin")


@pytest.mark.usefixtures("toy_registered")
def test_a_new_source_is_one_registration_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = _build_help()
    assert "--toy-scenes" in text and "toy worlds for the registry test" in text
    out = tmp_path / "toy"
    assert main(["build", "--source", "toy", "--toy-scenes", "2", "--out", str(out), "--workers", "1"]) == 0
    assert "built" in capsys.readouterr().out
    scenes = set(open_dataset(str(out)).read_all().column("scene_id").to_pylist())
    assert len(scenes) == 2
    # typed and validated: the options class refuses a bad value with a one-line message
    assert main(["build", "--source", "toy", "--toy-scenes", "0", "--out", str(tmp_path / "t0")]) == 1
    assert "--source toy: --toy-scenes must be >= 1, got 0" in capsys.readouterr().err


@pytest.mark.usefixtures("toy_registered")
def test_options_are_typed_not_a_namespace() -> None:
    plugin = registry.load_plugin("toy")
    opts = plugin.make_options({"scenes": 3})
    assert isinstance(opts, ToyOptions) and opts.scenes == 3 and opts.split is None
    with pytest.raises(SourceOptionError, match="has no option"):
        plugin.make_options({"dataroot": "x"})


def test_two_sources_declaring_one_flag_differently_are_refused() -> None:
    @dataclasses.dataclass(frozen=True)
    class A:
        n: int = option("--n", "a number", default=1, type=int)

    @dataclasses.dataclass(frozen=True)
    class B:
        n: str | None = option("--n", "a name", nargs="+")

    def plugin(name: str, options: Any) -> SourcePlugin[Any]:
        return SourcePlugin(name, name, options, lambda o: ToySource(1), dict, lambda s: [])

    import argparse

    with pytest.raises(TypeError, match="declare --n differently"):
        registry.add_source_arguments(argparse.ArgumentParser(), [plugin("a", A), plugin("b", B)])
    with pytest.raises(TypeError, match=r"not made with registry\.option"):

        @dataclasses.dataclass(frozen=True)
        class C:
            n: int = 1

        plugin("c", C)


def test_unknown_source_names_the_available_ones() -> None:
    with pytest.raises(SourceOptionError, match="unknown source 'kitti'; available: av2, mcap, nuscenes, womd"):
        registry.load_plugin("kitti")


# --- import rules --------------------------------------------------------------------------------------------


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_core_and_shards_import_no_source() -> None:
    offenders = []
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG)
        if rel.parts[0] == "sources":
            continue
        for mod in _imports(path):
            if not mod.startswith("goalnet_data.sources"):
                continue
            # the build CLI may use the registry, nothing else outside sources/ may import a source
            if str(rel) == "pipeline/cli.py" and mod == "goalnet_data.sources":
                continue
            # the Foxglove export writes the MCAP input contract (so that it builds again through --source mcap)
            if rel.parts[0] == "export" and mod.startswith("goalnet_data.sources.mcap"):
                continue
            offenders.append(f"{rel}: {mod}")
    assert offenders == []


def test_sources_do_not_import_each_other_in_both_directions() -> None:
    edges: set[tuple[str, str]] = set()
    for name in ("nuscenes", "mcap", "av2", "womd", "synthetic"):
        for path in (PKG / "sources" / name).rglob("*.py"):
            for mod in _imports(path):
                parts = mod.split(".")
                if len(parts) > 2 and parts[:2] == ["goalnet_data", "sources"] and parts[2] != name:
                    if parts[2] not in ("registry",):
                        edges.add((name, parts[2]))
    assert not any((b, a) in edges for a, b in edges), edges
    assert ("mcap", "synthetic") not in edges  # the synthetic world's MCAP writer lives in synthetic/
    assert ("av2", "nuscenes") not in edges and ("womd", "nuscenes") not in edges


def test_category_map_lives_in_the_nuscenes_source() -> None:
    import goalnet_data.scene.categories as core

    assert not hasattr(core, "category_from_nuscenes")
    from goalnet_data.sources.nuscenes.categories import category_from_nuscenes

    assert category_from_nuscenes("vehicle.bus.rigid") is AgentCategory.BUS
    assert category_from_nuscenes("vehicle.busy") is AgentCategory.OTHER
    assert category_from_nuscenes("movable_object.barrier") is AgentCategory.OTHER


# --- generated schema files ----------------------------------------------------------------------------------


def test_all_schema_files_are_generated_and_current() -> None:
    from goalnet_data.shards import schema_files as shard_files
    from goalnet_data.sources import schema_files

    assert schema_files.main(["--check"]) == 0, "run: python -m goalnet_data.sources.schema_files"
    assert set(shard_files.GENERATORS) == {"actor_sample.schema.json"}
    assert {"mcap_lane_map.schema.json", "mcap_traffic_light_states.schema.json"} <= set(schema_files.GENERATORS)
    on_disk = {p.name for p in schema_files.SCHEMAS_DIR.glob("*.json")}
    assert set(schema_files.GENERATORS) <= on_disk


def test_input_fingerprint_follows_the_bytes(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(b"one")
    b.write_bytes(b"two")
    f1 = registry.input_fingerprint([("a", a), ("b", b)])
    assert f1.startswith("sha256:") and f1 == registry.input_fingerprint([("a", a), ("b", b)])
    assert f1 != registry.input_fingerprint([("b", b), ("a", a)])
    b.write_bytes(b"twO")
    assert f1 != registry.input_fingerprint([("a", a), ("b", b)])


def test_nuscenes_source_fingerprint_is_the_plugins() -> None:
    plugin = registry.load_plugin("nuscenes")
    src = plugin.create(plugin.make_options({}))
    assert src.describe()["inputs_sha256"] == registry.input_fingerprint(plugin.input_files(src))

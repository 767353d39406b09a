"""goalnet-data export / report / render / inspect through the CLI entry point: outputs and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hand_rows import read_back

from goalnet_data.cli import main
from goalnet_data.export.mcap import TOPICS
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.testing import ToySource


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli-ux") / "ds"
    build_dataset(ToySource(2), out, PipelineConfig(build=BuildOptions(shard_max_rows=200)), workers=1)
    return out


def _one_line_error(capsys: pytest.CaptureFixture[str], needle: str) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("goalnet-data: error:") and needle in err[0], err


def test_export_all_and_one_scene(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = open_dataset(str(dataset)).read_all()
    out = tmp_path / "all.mcap"
    assert main(["export", str(dataset), "--format", "mcap", "--out", str(out), "--quiet"]) == 0
    assert "samples" in capsys.readouterr().out
    got = read_back(out)
    samples = len(set(zip(table.column("scene_id").to_pylist(), table.column("sample_id").to_pylist(), strict=True)))
    assert len(got[TOPICS["objects"]]) == samples
    assert sum(len(m.entities) for _, _, m in got[TOPICS["objects"]]) == table.num_rows
    scene = table.column("scene_id")[0].as_py()
    one = tmp_path / "one.mcap"
    assert main(["export", str(dataset), "--out", str(one), "--scene", scene, "--quiet"]) == 0
    n = sum(s == scene for s in table.column("scene_id").to_pylist())
    assert sum(len(m.entities) for _, _, m in read_back(one)[TOPICS["objects"]]) == n


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--out", "{tmp}/x.json"], "unknown file type '.json'"),
        (["--out", "{tmp}/x.mcap", "--scene", "nope"], "--scene nope: not in the dataset"),
        (["--out", "{tmp}"], "is a directory"),
    ],
)
def test_export_errors_are_one_line(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    assert main(["export", str(dataset), *[a.format(tmp=tmp_path) for a in args]]) == 1
    _one_line_error(capsys, needle)


def test_report_cli(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.html"
    assert main(["report", str(dataset), "--out", str(out), "--samples", "1"]) == 0
    assert out.read_text().startswith("<!DOCTYPE html>") and "wrote" in capsys.readouterr().out
    assert main(["report", str(dataset), "--out", str(tmp_path / "r.pdf")]) == 1
    _one_line_error(capsys, "unknown file type '.pdf'")
    assert main(["report", str(tmp_path / "missing"), "--out", str(out)]) == 1
    _one_line_error(capsys, "no manifest")


def test_render_format_by_extension(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    row = open_dataset(str(dataset)).read_shard(0).slice(0, 1).to_pylist()[0]
    out = tmp_path / "x.jpg"
    assert main(["render", str(dataset), "--sample", row["sample_id"], "--out", str(out)]) == 0
    assert out.read_bytes()[:3] == b"\xff\xd8\xff"
    capsys.readouterr()
    assert main(["render", str(dataset), "--sample", row["sample_id"], "--out", str(tmp_path / "x.bmp")]) == 1
    _one_line_error(capsys, "unknown file type '.bmp'")


def test_inspect_prints_ids_in_full_and_warnings(dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    row = open_dataset(str(dataset)).read_shard(0).slice(0, 1).to_pylist()[0]
    assert main(["inspect", str(dataset), "--rows", "1"]) == 0
    text = capsys.readouterr().out
    assert f"sample_id={row['sample_id']} " in text and f"actor_id={row['actor_id']} " in text
    assert main(["inspect", str(dataset), "--json"]) == 0
    assert isinstance(json.loads(capsys.readouterr().out)["warnings"], list)


def test_render_accepts_a_unique_id_prefix(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = open_dataset(str(dataset)).read_all()
    samples = sorted(set(table.column("sample_id").to_pylist()))
    sample = samples[0]
    # the shortest prefix that no other sample id shares
    prefix = next(sample[:n] for n in range(1, len(sample) + 1) if sum(s.startswith(sample[:n]) for s in samples) == 1)
    out = tmp_path / "p.png"
    assert main(["render", str(dataset), "--sample", prefix, "--out", str(out)]) == 0
    assert f"of sample {sample}" in capsys.readouterr().out
    shared = next(sample[:n] for n in range(len(sample), 0, -1) if sum(s.startswith(sample[:n]) for s in samples) > 1)
    assert main(["render", str(dataset), "--sample", shared, "--out", str(out)]) == 1
    _one_line_error(capsys, "is ambiguous")

"""The experiment runner: config parsing and the report layout (the full run is pipelines/experiment_*.toml)."""

from __future__ import annotations

from pathlib import Path

import pytest

from goalnet_model.config import ModelConfig, ModelKind
from goalnet_model.experiment import load_experiment, parse_model_name, write_report

ROOT = Path(__file__).resolve().parents[2]


def test_the_committed_experiment_file_parses_and_scales() -> None:
    exp = load_experiment(ROOT / "pipelines" / "experiment_cities.toml")
    big = load_experiment(ROOT / "pipelines" / "experiment_cities.toml", scale=3)
    assert big.data["city1_scenes"] == 3 * exp.data["city1_scenes"]
    names = [m.display_name for m in exp.models]
    assert names[:4] == ["GoalNet-1T", "GoalNet-2T", "MTP", "MultiPath"]
    assert all(m.hidden == exp.train.model.hidden for m in exp.models)


def test_parse_model_name() -> None:
    base = ModelConfig(hidden=7)
    assert parse_model_name("goalnet-2t", base).temporal_modes == 2
    assert parse_model_name("multipath", base).kind is ModelKind.MULTIPATH
    with pytest.raises(ValueError):
        parse_model_name("resnet", base)


def test_unknown_section_is_an_error(tmp_path: Path) -> None:
    p = tmp_path / "x.toml"
    p.write_text('name = "x"\n[bogus]\na = 1\n')
    with pytest.raises(ValueError, match="bogus"):
        load_experiment(p)


def test_report_has_the_paper_tables(tmp_path: Path, toy_shards: Path) -> None:
    exp = load_experiment(ROOT / "pipelines" / "experiment_cities.toml")

    def summary(ade: float) -> dict[str, object]:
        keys = (
            "min1_ade",
            "min1_fde",
            "min3_ade",
            "min3_fde",
            "min5_ade",
            "min10_ade",
            "expected_ade",
            "min1_aate",
            "min1_acte",
            "minstar_ade",
            "minstar_aate",
            "minstar_acte",
            "mr1",
            "mr5",
            "mr10",
            "modes",
            "modes_std",
        )
        return {"count": 10, **{k: ade for k in keys}}

    results = {
        name: {
            "train_s": 1.0,
            "train_metrics": {"train_loss": 1.0, "train_samples_per_s": 5.0},
            "city1": {"all": summary(a), "turning": summary(a + 1)},
            "city2": {"all": summary(b)},
        }
        for name, a, b in (("GoalNet-1T", 2.0, 2.1), ("MTP", 2.5, 3.0), ("Constant velocity", 3.0, 3.3))
    }
    write_report(exp, {"city1-test": toy_shards}, results, tmp_path, ["cfg.toml"])
    text = (tmp_path / "experiment-cities.md").read_text()
    for title in ("Table 1", "Table 2", "Table 4", "Table 5", "Table 6", "## Config"):
        assert title in text
    assert "| GoalNet-1T | 2.00 | 2.10 (+5.00 %) |" in text
    assert "least City 1 -> City 2 degradation of min_1 ADE: GoalNet-1T" in text
    assert (tmp_path / "experiment-cities.json").exists()

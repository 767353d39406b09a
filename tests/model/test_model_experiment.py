"""The experiment runner: config parsing, the claims rule, the report layout (the full run: pipelines/*.toml)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from goalnet_data.shards.dataset import open_dataset
from goalnet_model.config import ModelConfig, ModelKind
from goalnet_model.experiment import load_experiment, model_label, parse_model_name
from goalnet_model.experiment_real import REALDATA_ENV, bootstrap_ci, build_real, real_sets
from goalnet_model.experiment_report import verdict, write_report
from goalnet_model.figures import horizon_plot

ROOT = Path(__file__).resolve().parents[2]
TOML = ROOT / "pipelines" / "experiment_cities.toml"


def test_the_committed_experiment_file_parses_and_scales() -> None:
    exp = load_experiment(TOML)
    small = load_experiment(TOML, scale=0.25, epochs=2, seeds=2)
    assert small.data["city1_scenes"] == round(0.25 * exp.data["city1_scenes"]) and small.train.epochs == 2
    assert load_experiment(TOML, scale=0.01).data["city1_scenes"] == 7  # one full split cycle at least
    assert exp.seeds == (0, 1, 2) and small.seeds == (0, 1)
    names = [m.display_name for m in exp.models]
    assert names[:4] == ["GoalNet-1T", "GoalNet-2T", "MTP", "MultiPath"]
    assert [m.display_name for m in exp.ablations] == [
        "GoalNet-2T (no path rasters)",
        "GoalNet-2T (no rollout edges)",
        "GoalNet-2T (actor frame)",
    ]
    assert all(m.hidden == exp.train.model.hidden and m.residual for m in exp.models)
    assert [r.key for r in real_sets(exp.data, exp.base_dir)] == [
        "nuscenes-mini",
        "nuscenes-mini-all",
        "av2",
        "womd",
        "mcap",
    ]


def test_real_set_discovery_sources_flags_and_overlap(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(REALDATA_ENV, raising=False)
    exp = load_experiment(TOML)
    sets = {r.key: r for r in real_sets(exp.data, exp.base_dir)}
    assert {k: (r.source, r.input_flag) for k, r in sets.items()} == {
        "nuscenes-mini": ("nuscenes", "--dataroot"),
        "nuscenes-mini-all": ("nuscenes", "--dataroot"),
        "av2": ("av2", "--dataroot"),
        "womd": ("womd", "--input"),
        "mcap": ("mcap", "--input"),
    }
    assert sets["av2"].path == (ROOT.parent / "shared" / "realdata" / "av2").resolve()
    assert sets["mcap"].same_scenes == ("av2", "womd") and sets["womd"].same_scenes == ("mcap",)
    assert sets["nuscenes-mini"].same_scenes == ("nuscenes-mini-all",)
    assert sets["nuscenes-mini-all"].path == sets["nuscenes-mini"].path  # one copy, two row sets
    assert "--split" in sets["nuscenes-mini"].build_args and "--split" not in sets["nuscenes-mini-all"].build_args
    only = {k: v for k, v in exp.data.items() if k not in ("mcap", "womd", "nuscenes_mini_all")}  # named sets only
    assert {r.key: r.same_scenes for r in real_sets(only, exp.base_dir)} == {"nuscenes-mini": (), "av2": ()}


def test_real_sets_follow_the_env_override_and_absent_ones_are_not_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "real" / "av2").mkdir(parents=True)
    monkeypatch.setenv(REALDATA_ENV, str(tmp_path / "real"))
    exp = load_experiment(TOML)
    sets = {r.key: r for r in real_sets(exp.data, exp.base_dir)}
    folder = {"nuscenes-mini-all": "nuscenes-mini"}  # the same copy under the override
    assert {k: r.path for k, r in sets.items()} == {k: tmp_path / "real" / folder.get(k, k) for k in sets}
    assert [k for k, r in sets.items() if r.present] == ["av2"]
    for key in ("nuscenes-mini", "nuscenes-mini-all", "womd", "mcap"):
        assert build_real(sets[key], tmp_path / "work", "goalnet-paper") is None
    assert not (tmp_path / "work").exists()


@pytest.mark.realdata
@pytest.mark.skipif(not (ROOT.parent / "shared" / "realdata" / "av2").is_dir(), reason="realdata absent")
def test_real_av2_and_womd_sets_build_through_the_experiments_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(REALDATA_ENV, raising=False)
    exp = load_experiment(TOML)
    sets = {r.key: r for r in real_sets(exp.data, exp.base_dir)}
    for key in ("av2", "womd"):
        assert sets[key].present
        out = build_real(sets[key], tmp_path, "goalnet-paper")
        assert out == tmp_path / f"real-{key}" and (out / "manifest.json").is_file()
        assert open_dataset(str(out)).manifest.eval_eligible_rows > 0


def test_parse_model_name() -> None:
    base = ModelConfig(hidden=7)
    assert parse_model_name("goalnet-2t", base).temporal_modes == 2
    assert parse_model_name("multipath", base).kind is ModelKind.MULTIPATH
    assert not parse_model_name("goalnet-1t/actor-frame", base).path_frame
    nomap = parse_model_name("mtp/no-map", base)
    assert not nomap.bev.map_context and model_label(nomap) == "MTP (no map)"
    for bad in ("resnet", "mtp/actor-frame", "goalnet-1t/no-map"):
        with pytest.raises(ValueError):
            parse_model_name(bad, base)


def test_unknown_section_or_run_key_is_an_error(tmp_path: Path) -> None:
    p = tmp_path / "x.toml"
    p.write_text('name = "x"\n[bogus]\na = 1\n')
    with pytest.raises(ValueError, match="bogus"):
        load_experiment(p)
    p.write_text('name = "x"\n[data]\ncity1_scenes = 7\ncity2_scenes = 2\n[run]\nmodel = ["cv"]\n')
    with pytest.raises(ValueError, match="model"):
        load_experiment(p)


@pytest.mark.parametrize(
    ("claimed", "other", "word"),
    [
        ([2.0, 2.1, 1.9], [2.5, 2.6, 2.4], "holds"),  # gap 0.5 > spread 0.16
        ([2.0, 2.4, 1.6], [2.3, 2.7, 1.9], "within seed spread"),  # gap 0.3 < spread 0.65
        ([2.5, 2.6, 2.4], [2.0, 2.1, 1.9], "reversed"),
        ([], [2.0], "not measured"),
    ],
)
def test_a_claim_holds_only_beyond_the_seed_spread(claimed: list[float], other: list[float], word: str) -> None:
    assert verdict(claimed, other)[0] == word


def test_bootstrap_interval_contains_the_mean_and_shrinks_with_more_actors() -> None:
    rng = np.random.default_rng(0)
    small, large = rng.normal(3.0, 1.0, 30), rng.normal(3.0, 1.0, 3000)
    m, lo, hi = bootstrap_ci(small)
    assert lo < m < hi and m == pytest.approx(small.mean())
    _, lo2, hi2 = bootstrap_ci(large)
    assert hi2 - lo2 < (hi - lo) / 5
    with pytest.raises(ValueError):
        bootstrap_ci(np.zeros(0))


def test_horizon_plot_draws_every_curve() -> None:
    img = horizon_plot("t", {"a": [1.0] * 12, "b": [2.0] * 12}, {"a": [0.1] * 12})
    assert img.shape == (420, 640, 3) and img.dtype == np.uint8 and (img != 255).any()
    with pytest.raises(ValueError):
        horizon_plot("t", {"a": [1.0] * 12, "b": [1.0] * 6})


def test_report_has_every_table_and_marks_absent_real_data(tmp_path: Path, toy_shards: Path) -> None:
    exp = load_experiment(TOML, seeds=2)
    exp = type(exp)(**{**exp.__dict__, "data": {**exp.data, "nuscenes_mini": str(tmp_path / "nope")}})

    def summary(ade: float, count: int = 10) -> dict[str, object]:
        keys = ("min1_ade", "min1_fde", "min3_ade", "min3_fde", "min5_ade", "min10_ade", "expected_ade",
                "min1_aate", "min1_acte", "min3_aate", "min3_acte", "minstar_ade", "minstar_aate", "minstar_acte",
                "mr1", "mr5", "mr10", "modes", "modes_std")  # fmt: skip
        return {"count": count, **{k: ade for k in keys}, "min3_ate_t": [ade] * 12, "min3_cte_t": [ade / 4] * 12}

    def runs(a: float, b: float) -> dict[int, dict[str, object]]:
        return {
            s: {
                "train_s": 1.0,
                "train_metrics": {"train_loss": 1.0, "train_samples_per_s": 5.0},
                "city1": {"all": summary(a + 0.02 * s), "turning": summary(a + 1, 3)},
                "city2": {"all": summary(b)},
            }
            for s in (0, 1)
        }

    results = {
        "GoalNet-1T": runs(2.0, 2.1),
        "GoalNet-2T": runs(2.2, 2.3),
        "MTP": runs(2.5, 3.0),
        "MultiPath": runs(2.6, 3.1),
        "CoverNet": runs(2.7, 3.2),
        "Constant velocity": runs(3.0, 3.3),
        "GoalNet-2T (no path rasters)": runs(2.4, 2.5),
        "GoalNet-2T (no rollout edges)": runs(2.1, 2.5),
        "GoalNet-2T (actor frame)": runs(2.3, 2.5),
    }
    write_report(exp, {"city1-test": toy_shards}, results, tmp_path, ["cfg.toml"], {"total_s": 5.0})
    text = (tmp_path / "experiment-cities.md").read_text()
    for title in ("Table 1", "Table 2", "Table 3", "Table 4", "Table 5", "Table 6", "Fig. 4", "Synthetic -> real",
                  "claims", "## Config"):  # fmt: skip
        assert title in text, title
    assert "| GoalNet-1T | 2.01 ± 0.01 | 2.01 ± 0.01 |" in text  # Table 2: min_1 ADE, min_1 FDE
    assert "| GoalNet-1T | 2.01 ± 0.01 | 2.10 ± 0.00 | 4.5 ± 0.5 % |" in text  # Table 4
    assert "best min_1 ADE, City 1 (Table 2) | GoalNet-1T 2.01 ± 0.01 m | GoalNet-2T 2.21 ± 0.01 m" in text
    assert "| holds |" in text and "absent (no input at" in text
    assert "| Argoverse 2 (raw scenario files) | mcap | absent (no input at" in text
    assert "| Waymo Open Motion (raw TFRecords) | mcap | absent (no input at" in text
    assert "| real MCAP logs (AV2, WOMD, CommonRoad) | av2, womd | " in text and "not independent ones" in text
    assert "no rollout edges hurts min_1 ADE, turning (Table 3) | GoalNet-2T" in text
    assert (tmp_path / "experiment-cities-fig4-ate.png").stat().st_size > 1000
    assert (tmp_path / "experiment-cities.json").exists()

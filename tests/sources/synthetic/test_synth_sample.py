import hashlib
import json
from pathlib import Path

from goalnet_data.sources.synthetic.embedded import SAMPLE_CONFIG, SAMPLE_MAP_NAME, SAMPLE_VERSION, sample_dataroot
from goalnet_data.sources.synthetic.nuscenes_writer import TABLES, write_nuscenes

REGENERATE = (
    "goalnet-data synth --format nuscenes --out goalnet_data/sources/synthetic/sample/nuscenes "
    "--scenes 4 --city grid --seed 0 --version-name mini --overwrite"
)


def _digests(base: Path) -> dict[str, str]:
    files = [p for p in sorted(base.rglob("*")) if p.is_file()]
    return {str(p.relative_to(base)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def test_embedded_sample_is_a_small_nuscenes_dataroot() -> None:
    root = sample_dataroot()
    for t in TABLES:
        assert (root / SAMPLE_VERSION / f"{t}.json").is_file()
    assert (root / "maps" / "expansion" / f"{SAMPLE_MAP_NAME}.json").is_file()
    assert (root / "maps" / "prediction" / "prediction_scenes.json").is_file()
    size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert size < 5_000_000
    scenes = json.loads((root / SAMPLE_VERSION / "scene.json").read_text())
    assert len(scenes) == SAMPLE_CONFIG.num_scenes


def test_embedded_sample_matches_the_generator(tmp_path: Path) -> None:
    fresh = tmp_path / "nuscenes"
    write_nuscenes(SAMPLE_CONFIG, fresh, version=SAMPLE_VERSION.removeprefix("v1.0-"))
    assert _digests(fresh) == _digests(sample_dataroot()), f"embedded sample is stale; regenerate: {REGENERATE}"

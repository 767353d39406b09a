import hashlib
import json
import math
from pathlib import Path

import pytest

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
    assert size < 6_000_000
    scenes = json.loads((root / SAMPLE_VERSION / "scene.json").read_text())
    assert len(scenes) == SAMPLE_CONFIG.num_scenes


def _same(a: object, b: object, where: str) -> str | None:
    """First difference between two JSON values; floats within 1e-9 (numpy's SIMD math may differ by an ulp
    between machines, so the shipped files need not be bit-equal to a fresh generation elsewhere)."""
    if isinstance(a, float) or isinstance(b, float):
        numbers = isinstance(a, int | float) and isinstance(b, int | float)
        ok = numbers and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)  # type: ignore[arg-type]
        return None if ok else f"{where}: {a!r} != {b!r}"
    if type(a) is not type(b):
        return f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, dict):
        assert isinstance(b, dict)
        if list(a) != list(b):
            return f"{where}: keys differ"
        for k in a:
            d = _same(a[k], b[k], f"{where}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        assert isinstance(b, list)
        if len(a) != len(b):
            return f"{where}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _same(x, y, f"{where}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{where}: {a!r} != {b!r}"


def test_embedded_sample_matches_the_generator(tmp_path: Path) -> None:
    fresh = tmp_path / "nuscenes"
    write_nuscenes(SAMPLE_CONFIG, fresh, version=SAMPLE_VERSION.removeprefix("v1.0-"))
    shipped = sample_dataroot()
    new, old = _digests(fresh), _digests(shipped)
    assert sorted(new) == sorted(old), f"embedded sample is stale; regenerate: {REGENERATE}"
    if new == old:
        return  # bit-equal (same platform)
    for name in sorted(new):
        if new[name] != old[name]:
            if not name.endswith(".json"):
                pytest.fail(f"{name} differs; regenerate: {REGENERATE}")
            diff = _same(json.loads((fresh / name).read_text()), json.loads((shipped / name).read_text()), name)
            assert diff is None, f"embedded sample is stale ({diff}); regenerate: {REGENERATE}"

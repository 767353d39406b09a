"""Benchmark: peak RSS of a build with one poisoned input among good ones, against the clean build.

Each build runs in a fresh process (``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of that process). The good
inputs are the real MCAP logs with a lane map in ``../shared/realdata/mcap`` when present (else generated logs);
each poison is one extra log derived from the first good log:

- ``record_length_2**40`` / ``record_length_2**63``: the first top-level record's length field;
- ``chunk_uncompressed_2**45``: the first chunk's ``uncompressed_size``;
- ``diagonal_lane_1e5``: a lane map with one extra 2-point lane from (0, 0) to (1e5, 1e5);
- ``lanes_one_point_90pct``: 90 % of the lane map's lanes cut to one point;
- ``lane_map_nested_5000``: a lane map with a 5,000-level nested array.

And for nuScenes, on the embedded sample dataset: ``arcline_0_1e7_0`` (a lane's segment_length [0, 1e7, 0]),
``arcline_1e9``, ``all_lanes_zero_length`` and ``annotation_length_1e308`` (one annotation, one scene).

Usage::

    python benchmarks/bench_poisoned_rss.py [--json OUT.json]

Prints one line per case: rows built, inputs skipped, peak RSS (MiB) and the ratio to the clean build of the same
inputs (target <= 1.5). Absolute RSS depends on the machine; the ratio is what to compare.
"""

from __future__ import annotations

import argparse
import json
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
REAL_MCAP = ROOT.parent / "shared" / "realdata" / "mcap"
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "sources" / "mcap"), str(ROOT / "tests" / "fuzz")]


def _child(kind: str, out: str, inputs: list[str]) -> None:
    import resource

    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import PipelineConfig

    if kind == "mcap":
        from goalnet_data.sources.mcap.build_source import McapSource

        source: Any = McapSource.from_inputs(inputs)
    else:
        from goalnet_data.sources.nuscenes.build_source import NuScenesSource

        source = NuScenesSource(Path(inputs[0]), "v1.0-mini")
    result = build_dataset(source, out, PipelineConfig())
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"rows": result.rows, "skipped": len(result.skipped), "rss_mib": round(rss, 1)}))


def _measure(kind: str, inputs: list[Path], tmp: Path) -> dict[str, Any]:
    out = tempfile.mkdtemp(dir=tmp)
    cmd = [sys.executable, __file__, "--child", kind, out, *map(str, inputs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, cwd=ROOT)
    if proc.returncode:
        return {"rows": -1, "skipped": -1, "rss_mib": float("nan"), "error": proc.stderr.strip().splitlines()[-1:]}
    res: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    shutil.rmtree(out, ignore_errors=True)
    return res


def _rewrite_lane_map(src: Path, dst: Path, edit: Any) -> None:
    """Copy an MCAP log, passing its lane-map message text through ``edit`` (text -> text)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    from goalnet_data.sources.mcap import contract as C

    with open(src, "rb") as fh, open(dst, "wb") as out:
        reader = make_reader(fh)
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start()
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channel_ids:
                sid = 0
                if schema is not None:
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                    sid = schema_ids[schema.id]
                channel_ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            data = message.data
            if schema is not None and schema.name == C.LANE_MAP_SCHEMA:
                data = edit(data.decode()).encode()
            w.add_message(channel_ids[channel.id], message.log_time, data, message.publish_time)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        w.finish()


def _first_record(data: bytearray, opcode: int) -> int:
    from source_mutations import mcap_records

    return next(o for o, op, _ in mcap_records(bytes(data)) if op == opcode)


def _mcap_poisons(first: Path, tmp: Path) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for name, value in (("record_length_2**40", 2**40), ("record_length_2**63", 2**63)):
        data = bytearray(first.read_bytes())
        struct.pack_into("<Q", data, 8 + 1, value)  # the header record, right after the magic
        out[name] = tmp / f"poison-{len(out)}.mcap"
        out[name].write_bytes(bytes(data))
    data = bytearray(first.read_bytes())
    struct.pack_into("<Q", data, _first_record(data, 0x06) + 9 + 16, 2**45)
    out["chunk_uncompressed_2**45"] = tmp / "poison-chunk.mcap"
    out["chunk_uncompressed_2**45"].write_bytes(bytes(data))

    def diagonal(text: str) -> str:
        doc = json.loads(text)
        doc["lanes"].append({"id": "poison", "centerline": [[0.0, 0.0], [1e5, 1e5]], "successors": []})
        return json.dumps(doc)

    def one_point(text: str) -> str:
        doc = json.loads(text)
        for k, lane in enumerate(doc["lanes"]):
            if k % 10:
                lane["centerline"] = lane["centerline"][:1]
        return json.dumps(doc)

    def nested(text: str) -> str:
        return text.rstrip()[:-1] + ', "poison": ' + "[" * 5000 + "]" * 5000 + "}"

    for name, edit in (("diagonal_lane_1e5", diagonal), ("lanes_one_point_90pct", one_point),
                       ("lane_map_nested_5000", nested)):  # fmt: skip
        out[name] = tmp / f"poison-{name}.mcap"
        _rewrite_lane_map(first, out[name], edit)
    return out


def _good_mcap(tmp: Path) -> list[Path]:
    real = sorted(p for p in REAL_MCAP.glob("*.mcap") if "nuscenes2mcap" not in p.name) if REAL_MCAP.is_dir() else []
    if real:
        return real
    from mcap_logs import Log, moving_cars, straight_lanes, write_log

    log = Log(snapshots=moving_cars(60), lane_map=straight_lanes())
    return [write_log(tmp / f"good{i}.mcap", log) for i in range(3)]


def _nuscenes_poisons(tmp: Path) -> tuple[Path, dict[str, Path]]:
    from goalnet_data.sources.nuscenes.build_source import embedded_dataroot

    clean = tmp / "ns-clean"
    shutil.copytree(embedded_dataroot(), clean)
    maps = sorted((clean / "maps" / "expansion").glob("*.json"))
    out: dict[str, Path] = {}

    def variant(name: str, edit_map: Any = None, edit_ann: Any = None) -> None:
        root = tmp / f"ns-{len(out)}"
        shutil.copytree(clean, root)
        if edit_map is not None:
            path = root / "maps" / "expansion" / maps[0].name
            doc = json.loads(path.read_text())
            edit_map(doc)
            path.write_text(json.dumps(doc))
        if edit_ann is not None:
            path = root / "v1.0-mini" / "sample_annotation.json"
            rows = json.loads(path.read_text())
            edit_ann(rows)
            path.write_text(json.dumps(rows))
        out[name] = root

    def first_path(doc: dict[str, Any]) -> dict[str, Any]:
        path: dict[str, Any] = doc["arcline_path_3"][doc["lane"][0]["token"]][0]
        return path

    def zero_all(doc: dict[str, Any]) -> None:
        for paths in doc["arcline_path_3"].values():
            for p in paths:
                p["segment_length"] = [0.0, 0.0, 0.0]

    variant("arcline_0_1e7_0", lambda d: first_path(d).update(segment_length=[0.0, 1e7, 0.0]))
    variant("arcline_1e9", lambda d: first_path(d).update(segment_length=[1e9, 0.0, 0.0]))
    variant("all_lanes_zero_length", zero_all)
    variant("annotation_length_1e308", edit_ann=lambda rows: rows[0].update(size=[1.9, 1e308, 1.6]))
    return clean, out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", type=Path)
    p.add_argument("--child", nargs="+")
    args = p.parse_args()
    if args.child:
        _child(args.child[0], args.child[1], args.child[2:])
        return 0
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        good = _good_mcap(tmp)
        ref = _measure("mcap", good, tmp)
        rows.append({"source": "mcap", "case": "clean", **ref, "ratio": 1.0})
        for name, poison in _mcap_poisons(good[0], tmp).items():
            res = _measure("mcap", [*good, poison], tmp)
            rows.append({"source": "mcap", "case": name, **res, "ratio": round(res["rss_mib"] / ref["rss_mib"], 3)})
        clean, variants = _nuscenes_poisons(tmp)
        ref = _measure("nuscenes", [clean], tmp)
        rows.append({"source": "nuscenes", "case": "clean", **ref, "ratio": 1.0})
        for name, root in variants.items():
            res = _measure("nuscenes", [root], tmp)
            rows.append({"source": "nuscenes", "case": name, **res, "ratio": round(res["rss_mib"] / ref["rss_mib"], 3)})
    for r in rows:
        print(f"{r['source']:9s} {r['case']:26s} rows {r['rows']:6d} skipped {r['skipped']:3d} "
              f"peak RSS {r['rss_mib']:8.1f} MiB  x{r['ratio']:.3f} {r.get('error', '')}")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0 if all(r["ratio"] <= 1.5 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

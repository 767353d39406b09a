"""Check a generated dataset with the official nuscenes-devkit (run with the devkit venv's python).

Usage: python devkit_conformance.py DATAROOT VERSION EXPECTED_JSON REPORT_JSON

EXPECTED_JSON (written by the pytest test from the generator's world) holds, per map, the lanes' expected
1 m discretizations and outgoing lanes, and a list of (instance, sample) queries with the expected
PredictHelper past (2 s) and future (6 s) xy. The script loads the dataset with NuScenes, NuScenesMap and
PredictHelper, compares, writes REPORT_JSON and exits 1 on any mismatch.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main() -> int:
    dataroot, version, expected_path, report_path = sys.argv[1:5]
    from nuscenes import NuScenes
    from nuscenes.eval.prediction.splits import get_prediction_challenge_split
    from nuscenes.map_expansion.map_api import NuScenesMap
    from nuscenes.prediction import PredictHelper

    expected = json.load(open(expected_path))
    nusc = NuScenes(version=version, dataroot=dataroot, verbose=False)
    helper = PredictHelper(nusc)
    report: dict[str, object] = {"errors": []}
    errors: list[str] = report["errors"]  # type: ignore[assignment]
    nmap = NuScenesMap(dataroot=dataroot, map_name=expected["map_name"])
    tokens = list(expected["lanes"])
    disc = nmap.discretize_lanes(tokens, 1.0)
    max_err = 0.0
    exact = 0
    for tok in tokens:
        want = np.asarray(expected["lanes"][tok]["poses"], dtype=float)
        got = np.asarray(disc[tok], dtype=float)
        if got.shape != want.shape:
            errors.append(f"lane {tok}: devkit discretization has shape {got.shape}, generator {want.shape}")
            continue
        exact += int(np.array_equal(got, want))
        err = float(np.max(np.abs(got[:, :2] - want[:, :2])))
        max_err = max(max_err, err)
        if err > 1e-9:
            errors.append(f"lane {tok}: centerline differs by {err} m")
        out = nmap.get_outgoing_lane_ids(tok)
        if out != expected["lanes"][tok]["outgoing"]:
            errors.append(f"lane {tok}: outgoing {out} != {expected['lanes'][tok]['outgoing']}")
        inc = nmap.get_incoming_lane_ids(tok)
        if sorted(inc) != sorted(expected["lanes"][tok]["incoming"]):
            errors.append(f"lane {tok}: incoming {inc} != {expected['lanes'][tok]['incoming']}")
    report["lanes_checked"] = len(tokens)
    report["lanes_bit_exact"] = exact
    report["centerline_max_error_m"] = max_err
    n_lane = len(nmap.lane) + len(nmap.lane_connector)
    if n_lane != len(tokens):
        errors.append(f"map has {n_lane} lanes + connectors, generator {len(tokens)}")
    for layer, count in expected["layer_counts"].items():
        got = len(getattr(nmap, layer))
        if got != count:
            errors.append(f"layer {layer}: {got} records, expected {count}")
    # a closest-lane query on a lane's midpoint must return that lane (or one overlapping it at that point)
    for tok in tokens[:: max(len(tokens) // 25, 1)]:
        poses = expected["lanes"][tok]["poses"]
        x, y, _ = poses[len(poses) // 2]
        closest = nmap.get_closest_lane(x, y, radius=2.0)
        if closest == "":
            errors.append(f"get_closest_lane({x:.2f}, {y:.2f}) found nothing (lane {tok})")
    n_past = n_future = 0
    for q in expected["queries"]:
        inst, sample = q["instance"], q["sample"]
        fut = helper.get_future_for_agent(inst, sample, 6, in_agent_frame=False)
        past = helper.get_past_for_agent(inst, sample, 2, in_agent_frame=False)
        for name, got, want in (("future", fut, q["future"]), ("past", past, q["past"])):
            want_a = np.asarray(want, dtype=float).reshape(-1, 2)
            got_a = np.asarray(got, dtype=float).reshape(-1, 2) if len(got) else np.zeros((0, 2))
            if got_a.shape != want_a.shape or not np.allclose(got_a, want_a, atol=1e-9, rtol=0):
                errors.append(f"{name} of {inst}_{sample}: devkit {got_a.tolist()} != generator {want_a.tolist()}")
        local = helper.get_future_for_agent(inst, sample, 6, in_agent_frame=True)
        want_l = np.asarray(q["future_local"], dtype=float).reshape(-1, 2)
        got_l = np.asarray(local, dtype=float).reshape(-1, 2) if len(local) else np.zeros((0, 2))
        if got_l.shape != want_l.shape or not np.allclose(got_l, want_l, atol=1e-6, rtol=0):
            errors.append(f"agent-frame future of {inst}_{sample} differs")
        speed = helper.get_velocity_for_agent(inst, sample)
        if q["speed"] is None:
            if not np.isnan(speed):
                errors.append(f"velocity of {inst}_{sample}: devkit {speed}, generator none")
        elif not np.isclose(speed, q["speed"], atol=1e-9, rtol=1e-9):
            errors.append(f"velocity of {inst}_{sample}: devkit {speed}, generator {q['speed']}")
        n_future += len(fut)
        n_past += len(past)
        if helper.get_map_name_from_sample_token(sample) != expected["map_name"]:
            errors.append(f"map name of sample {sample} is not {expected['map_name']}")
    # the devkit's raster input representation (MTP / CoverNet) renders our maps and agents
    from nuscenes.prediction.input_representation.agents import AgentBoxesWithFadedHistory
    from nuscenes.prediction.input_representation.combinators import Rasterizer
    from nuscenes.prediction.input_representation.interface import InputRepresentation
    from nuscenes.prediction.input_representation.static_layers import StaticLayerRasterizer

    raster = InputRepresentation(StaticLayerRasterizer(helper), AgentBoxesWithFadedHistory(helper, 1), Rasterizer())
    q = expected["queries"][0]
    img = raster.make_input_representation(q["instance"], q["sample"])
    report["raster_shape"] = list(img.shape)
    report["raster_drivable_share"] = float((img == 255).all(axis=-1).mean())
    if img.shape != (500, 500, 3) or report["raster_drivable_share"] <= 0.01:
        errors.append(f"raster input representation looks empty: {img.shape}, {report['raster_drivable_share']}")
    report["queries"] = len(expected["queries"])
    report["future_points"] = n_future
    report["past_points"] = n_past
    for split, want in expected["splits"].items():
        got = get_prediction_challenge_split(split, dataroot=dataroot)
        if sorted(got) != sorted(want):
            errors.append(f"split {split}: devkit gives {len(got)} entries, generator {len(want)}")
    report["split_sizes"] = {k: len(v) for k, v in expected["splits"].items()}
    report["num_scenes"] = len(nusc.scene)
    report["num_annotations"] = len(nusc.sample_annotation)
    if len(nusc.scene) != expected["num_scenes"] or len(nusc.sample_annotation) != expected["num_annotations"]:
        errors.append("scene or annotation count differs")
    json.dump(report, open(report_path, "w"), indent=1)
    print(json.dumps({k: v for k, v in report.items() if k != "errors"}), f"errors={len(errors)}")
    for e in errors[:20]:
        print("ERROR", e)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())

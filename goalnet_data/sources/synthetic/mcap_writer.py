"""Write a synthetic world as MCAP logs per the input contract v1 (``goalnet-data synth --format mcap``).

The scene writer itself is :func:`goalnet_data.sources.mcap.writer.write_scene_mcap` (it writes any
:class:`~goalnet_data.scene.Scene`); this module turns a world into scenes on its map and writes one log each.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from goalnet_data.scene.scene import Scene
from goalnet_data.sources.mcap.writer import VARIANTS, write_scene_mcap


def write_world_mcap(
    config: Any,
    out_dir: str | Path,
    variant: str = "goalnet",
    overwrite: bool = False,
    progress: Any = None,
    compression: str | None = None,
) -> dict[str, Any]:
    """Write the synthetic world of ``config`` as one MCAP log per scene (for ``goalnet-data synth --format mcap``).

    The map is written as the nuScenes map expansion ``<out_dir>/maps/expansion/<map>.json`` and read back
    with the nuScenes reader, so that both variants are on exactly the map a nuScenes build of the same world
    uses: ``"goalnet"`` logs carry it as ``goalnet.LaneMap`` (with the simulated light states); the
    ``"nuscenes2mcap"`` logs (``nuscenes-<scene>.mcap``) only name it in ``scene-info`` and are built with
    ``--map-root <out_dir>/maps``. Track ids are the nuScenes instance tokens of the same world. The output
    appears atomically (written to a temporary directory, then renamed).

    Args:
        config: a :class:`goalnet_data.sources.synthetic.world.WorldConfig`.
        out_dir: output directory (must be absent or empty unless ``overwrite``).
        variant: "goalnet" or "nuscenes2mcap".
        overwrite: replace a non-empty ``out_dir``.
        progress: called with ``(done, total)`` after each scene.
        compression: chunk compression (default per variant, see :func:`write_scene_mcap`).

    Returns:
        Statistics: scenes, files, entities, map name, variant.

    Raises:
        ValueError: unknown variant, or ``out_dir`` exists, is not empty and ``overwrite`` is False.
    """
    import os
    import shutil
    import tempfile

    from goalnet_data.map import TrafficLight
    from goalnet_data.sources.nuscenes.map_expansion import load_map
    from goalnet_data.sources.synthetic.cities import build_city
    from goalnet_data.sources.synthetic.nuscenes_map import build_map_expansion
    from goalnet_data.sources.synthetic.world import iter_scenes

    if variant not in VARIANTS:
        raise ValueError(f"write_world_mcap: variant must be one of {VARIANTS}, got {variant!r}")
    out = Path(out_dir)
    if out.exists() and not overwrite and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"output directory {out} exists and is not empty (use --overwrite to replace it)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    stats: dict[str, Any] = {"variant": variant, "scenes": 0, "entities": 0, "files": []}
    try:
        net = build_city(config.style, config.seed)
        expansion = tmp / "maps" / "expansion"
        expansion.mkdir(parents=True)
        (expansion / f"{net.map_name}.json").write_text(json.dumps(build_map_expansion(net)))
        md = load_map(tmp, net.map_name)
        stats["map_name"] = net.map_name
        for sc in iter_scenes(config, net, progress):
            states = {t.id: t for t in sc.scene.traffic_lights} if variant == "goalnet" else {}
            lights = tuple(
                TrafficLight(t.id, t.position, t.lane_ids, states[t.id].state_timestamps_us, states[t.id].states)
                if t.id in states
                else t
                for t in md.traffic_lights
            )
            scene = Scene(sc.scene.scene_id, md.name, sc.scene.tracks, md.lanes, md.stop_lines, lights)
            name = sc.name if variant == "goalnet" else f"nuscenes-{sc.name}"
            info = {"name": sc.name, "description": sc.description, "location": md.name, "split": sc.split}
            write_scene_mcap(
                tmp / f"{name}.mcap",
                scene,
                variant=variant,
                category_names=[str(c) for c in sc.info.category_name],
                heights_m=sc.info.height_m.tolist(),
                compression=compression,
                scene_info=info,
            )
            stats["scenes"] += 1
            stats["entities"] += int((sc.scene.tracks.valid & ~sc.scene.tracks.is_ego[:, None]).sum())
            stats["files"].append(f"{name}.mcap")
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old) if old.is_dir() else old.unlink()
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return stats

"""MCAP logs (Foxglove schemas + goalnet lane map) -> :class:`goalnet_data.scene.Scene`.

Modules: :mod:`.contract` (the input contract v1), :mod:`.probe` (channels and metadata of a log),
:mod:`.collect` and :mod:`.reader` (streaming decode), :mod:`.transforms` (frames through ``/tf``),
:mod:`.tracks` (snapshots -> tracks, id collisions), :mod:`.lanemap` (lane map and traffic lights),
:mod:`.build_source` (the ``goalnet-data build --source mcap`` source), :mod:`.writer` (scenes and synthetic
worlds written as MCAP logs per the contract, both variants).
"""

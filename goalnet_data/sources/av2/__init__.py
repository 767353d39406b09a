"""Argoverse 2 motion forecasting: ``<dataroot>/<split>/<scenario_id>/`` (scenario parquet + map archive JSON).

Read with pyarrow and the JSON reader; the av2 package is not needed. Modules: :mod:`.categories` (object types,
parked types, assumed box sizes), :mod:`.scenario` (tracks), :mod:`.map_archive` (lanes, crossings),
:mod:`.build_source` (the ``--source av2`` source), :mod:`.plugin` (its registry entry).
"""

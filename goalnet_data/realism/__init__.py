"""How realistic a dataset's motion is: per-row motion features, distances between datasets, the report.

``goalnet-data compare DATASET... --out DIR`` (:mod:`.cli`) writes the report; :mod:`.bands` holds the
calibration bands the synthetic worlds are tuned to (issue #15).
"""

"""Exports and reports for people and tools outside goalnet: Foxglove MCAP (``mcap``), the HTML report (``report``).

``goalnet-data export`` and ``goalnet-data report`` live in :mod:`goalnet_data.export.cli`.
"""

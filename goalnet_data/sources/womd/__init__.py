"""Waymo Open Motion Dataset: ``Scenario`` records in TFRecord files, read without TensorFlow.

Modules: :mod:`.crc32c` (masked CRC-32C), :mod:`.tfrecord` (framing, index, checked reads), :mod:`.messages`
(the project's own protobuf descriptors for the fields used, built with ``descriptor_pb2``; field numbers are
WOMD's wire format), :mod:`.scenario` (a Scenario -> tracks, lanes, controls), :mod:`.build_source` (the
``--source womd`` source), :mod:`.plugin` (its registry entry).
"""

"""Shared fixtures for the model tests: a toy dataset built once per session, torch on one thread."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.testing import ToySource


@pytest.fixture(scope="session", autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)  # small models: threads only add contention on a 2-core runner


@pytest.fixture(scope="session")
def toy_shards(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("model-ds") / "toy"
    build_dataset(ToySource(num_scenes=6), out, PipelineConfig(build=BuildOptions(shard_max_rows=500)), workers=1)
    return out

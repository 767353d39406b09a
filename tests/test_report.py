"""goalnet-data report: one self-contained HTML file; parsed back, every embedded image decodes."""

from __future__ import annotations

import base64
import html.parser
from pathlib import Path

import cv2
import numpy as np
import pytest

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.report import bar_chart, write_report
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.testing import ToySource


class _Page(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.headings: list[str] = []
        self.links: list[str] = []
        self.scripts = 0
        self._in: str | None = None
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src") or "")
        if tag in ("link", "script") or (tag == "img" and not (a.get("src") or "").startswith("data:")):
            self.links.append(tag)
        if tag == "script":
            self.scripts += 1
        self._in = tag

    def handle_data(self, data: str) -> None:
        if self._in in ("h1", "h2"):
            self.headings.append(data.strip())
        self.text.append(data)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "ds"
    build_dataset(ToySource(3), out, PipelineConfig(build=BuildOptions(shard_max_rows=300)), workers=1)
    return out


def test_report_is_self_contained_and_every_image_decodes(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    report = write_report(open_dataset(str(dataset)), out, title="toy <b>&", samples=2)
    page = _Page()
    page.feed(out.read_text(encoding="utf-8"))
    assert page.links == [] and page.scripts == 0  # nothing to fetch: images are data URIs, no scripts
    assert len(page.images) == report.images >= 5
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        img = cv2.imdecode(np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[0] > 50 and img.shape[1] > 50
    for h in ("Warnings", "Goals per actor (Table 1)", "Speeds", "Categories", "Splits", "Zero goals by cause",
              "Samples"):  # fmt: skip
        assert h in page.headings, h
    assert page.headings[0] == "goalnet dataset report: toy <b>&"  # escaped in the file, text when parsed
    text = " ".join(page.text)
    rows = open_dataset(str(dataset)).manifest.rows
    assert f"{rows} / " in text and report.rows == rows
    assert "CAR" in text and "standing vehicles" in text
    assert not list(tmp_path.glob(".*.tmp"))


def test_report_counts_match_the_data(dataset: Path, tmp_path: Path) -> None:
    table = open_dataset(str(dataset)).read_all()
    out = tmp_path / "r.html"
    write_report(open_dataset(str(dataset)), out, title="t", samples=0)
    body = out.read_text(encoding="utf-8")
    splits = table.column("split").to_pylist()
    for s in set(splits):
        assert f"<td>{s}</td>" in body
    cats = table.column("category_name").to_pylist()
    for c in set(cats):
        assert f"<td>{c}</td><td>{cats.count(c)}</td>" in body


def test_bar_chart_is_a_png() -> None:
    png = bar_chart(["a", "b"], [3, 0], "t")
    assert png.startswith(b"\x89PNG") and cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR) is not None

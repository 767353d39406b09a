"""Start-up: the command line's parser loads neither the progress bar library nor pandas / torch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_building_the_parser_imports_no_heavy_optional_module() -> None:
    code = (
        "import sys, json; import goalnet_data.cli as c; c.build_parser();"
        "print(json.dumps(sorted(m for m in ('tqdm', 'pandas', 'torch') if m in sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, timeout=120
    )
    assert json.loads(out.stdout) == []


def test_a_quiet_build_progress_makes_no_bar() -> None:
    from goalnet_data.pipeline.progress import Progress

    p = Progress(3, enabled=False)
    p.update(10)
    p.close()
    assert p.done == 1 and p.samples == 10

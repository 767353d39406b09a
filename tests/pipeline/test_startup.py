"""Start-up: the command line's parser loads neither the progress bar library, pandas, torch nor the world generator."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_building_the_parser_imports_no_heavy_optional_module() -> None:
    code = (
        "import sys, json; import goalnet_data.cli as c; c.build_parser();"
        "print(json.dumps(sorted(m for m in ('tqdm', 'pandas', 'torch', 'goalnet_data.sources.synthetic.world')"
        " if m in sys.modules)))"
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


def test_a_whole_cli_build_and_its_diagnostics_import_no_pandas(tmp_path: Path) -> None:
    """pandas costs 0.3-0.5 s per process; pyarrow imports it on a ``to_numpy`` / ``pa.scalar`` / ``pa.array``."""
    import importlib.util

    if importlib.util.find_spec("pandas") is None:  # the check means something only where pandas is installed
        import pytest

        pytest.skip("pandas is not installed")
    code = (
        "import sys, json; from goalnet_data.cli import main;"
        f"rc = main(['build', '--source', 'nuscenes', '--out', {str(tmp_path / 'ds')!r}, '--workers', '1', '--quiet']);"
        "print(json.dumps([rc, 'pandas' in sys.modules]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, timeout=300
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [0, False]

#!/usr/bin/env bash
# Create .venv-devkit/ with nuscenes-devkit 1.2.0 (it pins numpy<2, so it lives apart from the project's
# environment). The devkit conformance test (tests/sources/synthetic/test_synth_devkit.py) runs its checks
# with this interpreter. Idempotent: a working venv is kept as is.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv-devkit
PYTHON_BIN="${PYTHON:-python}"
check() {
  "$VENV/bin/python" -c "import nuscenes, nuscenes.map_expansion.map_api, nuscenes.prediction, nuscenes.eval.prediction.splits; assert nuscenes.__file__" >/dev/null 2>&1
}
if [ -x "$VENV/bin/python" ] && check; then
  echo "devkit venv ready: $VENV"
  exit 0
fi
rm -rf "$VENV"
"$PYTHON_BIN" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "nuscenes-devkit==1.2.0"
check
echo "devkit venv created: $VENV ($("$VENV/bin/python" -c 'import numpy; print("numpy", numpy.__version__)'))"

"""Entry points ``goalnet-train`` and ``goalnet-eval``.

Training and evaluation need the shard format of the nuScenes build; until that lands, both commands say so
and exit with status 2 instead of pretending to work.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

_NOT_YET = (
    "{prog}: not available in goalnet {version}: it trains from dataset shards, which `goalnet-data build` "
    "does not write yet"
)


def _unavailable(prog: str, argv: Sequence[str] | None) -> int:
    from goalnet_model import __version__

    args = list(sys.argv[1:] if argv is None else argv)
    if args in (["--version"],):
        print(f"{prog} {__version__}")
        return 0
    print(_NOT_YET.format(prog=prog, version=__version__), file=sys.stderr)
    return 2


def train_main(argv: Sequence[str] | None = None) -> int:
    """``goalnet-train``."""
    return _unavailable("goalnet-train", argv)


def eval_main(argv: Sequence[str] | None = None) -> int:
    """``goalnet-eval``."""
    return _unavailable("goalnet-eval", argv)

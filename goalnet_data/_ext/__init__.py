"""The optional compiled kernels (``_kernels.c``) and the switch between them and the numpy code.

``setup.py`` builds ``goalnet_data._ext._kernels`` where a C compiler exists (``pip install .`` /
``pip install -e .``; in a source checkout ``python setup.py build_ext --inplace``). Without it, or with the
environment variable ``GOALNET_NO_EXT=1``, every caller runs its numpy code, which computes the same values bit
for bit (the tests compare both on adversarial inputs). The module is imported on first use, not at import time.
"""

from __future__ import annotations

import os
from types import ModuleType

_ENV = "GOALNET_NO_EXT"
_loaded: list[ModuleType | None] = []


def kernels() -> ModuleType | None:
    """The compiled kernels module, or None (not built, or ``GOALNET_NO_EXT`` set to anything but "" / "0")."""
    if os.environ.get(_ENV, "") not in ("", "0"):
        return None
    if not _loaded:
        try:
            from goalnet_data._ext import _kernels
        except ImportError:
            _loaded.append(None)
        else:
            _loaded.append(_kernels)
    return _loaded[0]


def backend() -> str:
    """``"c"`` when the compiled kernels are used, else ``"numpy"`` (for logs and ``goalnet-data version``)."""
    return "numpy" if kernels() is None else "c"

"""The optional compiled kernels (``_kernels.c``) and the switch between them and the numpy code.

``setup.py`` builds ``goalnet_data._ext._kernels`` where a C compiler exists (``pip install .`` /
``pip install -e .``; in a source checkout ``python setup.py build_ext --inplace``). Without it, or with the
environment variable ``GOALNET_NO_EXT=1``, every caller runs its numpy code, which computes the same values bit
for bit (the tests compare both on adversarial inputs). The module is imported on first use, not at import time.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path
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
            _loaded.append(_kernels if _current(_kernels) else None)
    return _loaded[0]


def _current(module: ModuleType) -> bool:
    """False (with a warning) when a source checkout's ``_kernels.c`` is not the source the module was built from.

    An editable install or ``build_ext --inplace`` leaves the compiled module behind when the C source changes
    (a ``git pull``): its functions could then compute something else than the numpy code beside them. A wheel
    ships no C source, so there is nothing to compare.
    """
    source = Path(__file__).with_name("_kernels.c")
    built = getattr(module, "SOURCE_SHA256", "")
    if not built or not source.is_file():
        return True
    if hashlib.sha256(source.read_bytes()).hexdigest() == built:
        return True
    where = getattr(module, "__file__", module.__name__)
    warnings.warn(
        f"{where}: built from another version of {source.name}; using the numpy code (rebuild with "
        "`pip install -e .` or `python setup.py build_ext --inplace`)",
        RuntimeWarning,
        stacklevel=3,
    )
    return False


def backend() -> str:
    """``"c"`` when the compiled kernels are used, else ``"numpy"`` (for logs and ``goalnet-data version``)."""
    return "numpy" if kernels() is None else "c"

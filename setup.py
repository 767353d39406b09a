"""Build of goalnet's optional C extensions (everything else is in pyproject.toml).

Each extension is ``optional=True``: where no C compiler exists, ``pip install .`` still succeeds and the
package runs its numpy code instead (``goalnet_data._ext``), with byte-identical results. The flags keep IEEE
semantics: the kernels must compute bit for bit what the numpy fallback computes, so no FMA contraction
(``-ffp-contract=off``) and never ``-ffast-math``.
"""

import hashlib
import sys
from pathlib import Path

from setuptools import Extension, setup

CFLAGS = [] if sys.platform == "win32" else ["-O3", "-ffp-contract=off", "-fno-fast-math"]
# MSVC: its default /fp:precise does not contract into FMA (VS 2022 needs /fp:contract for that).

KERNELS_C = "goalnet_data/_ext/_kernels.c"


def _source_digest(path: str) -> str:
    """sha256 of a C source, compiled into its module: a source checkout refuses a module built from older code."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# All of the project's extensions, in one place.
EXTENSIONS = [
    Extension(
        "goalnet_data._ext._kernels",
        [KERNELS_C],
        extra_compile_args=CFLAGS,
        define_macros=[("GOALNET_SOURCE_SHA256", '"' + _source_digest(KERNELS_C) + '"')],
        optional=True,
    ),
]

setup(ext_modules=EXTENSIONS)

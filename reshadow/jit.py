"""numba for the compiled kernels, with a lean start-up.

Every kernel module imports numba through here (``from reshadow.jit import
numba``). The first kernel a process runs loads numba's target registries,
and one of them (array math) imports ``scipy.linalg`` to offer BLAS-backed
``np.dot`` inside kernels: a quarter of a second or more of every command's
start-up when SciPy is installed. No kernel of this project calls BLAS, so
the registries load here, once, with SciPy's BLAS module hidden; SciPy
imports as usual afterwards. A kernel that called ``np.dot`` would fail to
compile with numba's own message.
"""

from __future__ import annotations

import sys

import numba
from numba.core.registry import cpu_target

__all__ = ["numba"]

#: The module whose import numba's array-math registry tries.
_BLAS = "scipy.linalg.cython_blas"


def _load_registries() -> None:
    hide = _BLAS not in sys.modules
    if hide:
        # None in sys.modules makes `import scipy.linalg.cython_blas` raise
        # ImportError: numba then offers no BLAS, without importing SciPy
        sys.modules[_BLAS] = None
    try:
        cpu_target.target_context.refresh()
        cpu_target.typing_context.refresh()
    finally:
        if hide and _BLAS in sys.modules and sys.modules[_BLAS] is None:
            del sys.modules[_BLAS]


_load_registries()

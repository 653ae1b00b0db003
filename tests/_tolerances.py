"""Tolerances, set once per dtype."""

import numpy as np

RTOL = {np.float16: 1e-3, np.float32: 1e-5, np.float64: 1e-10}
ATOL = {np.float16: 1e-3, np.float32: 1e-6, np.float64: 1e-12}


def rtol(dtype) -> float:
    """Relative tolerance for arrays of `dtype`."""
    return RTOL[np.dtype(dtype).type]


def atol(dtype) -> float:
    """Absolute tolerance for arrays of `dtype`."""
    return ATOL[np.dtype(dtype).type]

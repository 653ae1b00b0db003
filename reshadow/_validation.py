"""Input checks shared by the core functions."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import NegativeDepthError

__all__ = ["check_depth", "check_rgba", "float_type", "validate_method"]


def float_type(dtype) -> type:
    """Floating type that results from computing with `dtype`.

    float64 stays float64; every other type (integers, float16, float32)
    computes in float32, which holds 24 bits: enough for 16-bit quantized depth
    and for half floats.
    """
    dtype = np.dtype(dtype)
    return np.float64 if dtype == np.float64 else np.float32


def validate_method(value: str, choices: Sequence[str], name: str = "method") -> str:
    """Return `value` if it is one of `choices`, else raise ValueError."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(
            f"`{name}` must be one of {', '.join(repr(c) for c in choices)}, "
            f"got {value!r}"
        )
    return value


def check_depth(depth, *, name: str = "depth", zeroisinf: bool = False) -> np.ndarray:
    """Validate a depth array and return it as float with no-depth = +inf.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth per pixel; +inf or NaN mean no depth (0 too when `zeroisinf`).
    name : str
        Name used in error messages.
    zeroisinf : bool
        Treat 0 as no depth (as ``oiiotool --zover:zeroisinf=1``).

    Returns
    -------
    depth : ndarray of shape (M, N), float32 or float64
        A new array; every no-depth sentinel replaced by +inf.

    Raises
    ------
    ValueError
        If `depth` is not a non-empty 2-D array.
    NegativeDepthError
        If it holds negative values (a ValueError naming `name` and the count).
    """
    arr = np.asarray(depth)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(
            f"`{name}` must be a non-empty 2-D array of shape (M, N), "
            f"got shape {arr.shape}"
        )
    if not np.issubdtype(arr.dtype, np.number):
        raise TypeError(f"`{name}` must be numeric, got dtype {arr.dtype}")
    out = arr.astype(float_type(arr.dtype), copy=True)
    out[np.isnan(out)] = np.inf
    if zeroisinf:
        out[out == 0] = np.inf
    neg = int(np.count_nonzero(out < 0))
    if neg:
        raise NegativeDepthError(name, neg, argument=True)
    return out


def check_rgba(rgba, shape: tuple[int, int] | None = None, *, name: str = "rgba"):
    """Validate a premultiplied RGBA array of shape (M, N, 4); return float."""
    arr = np.asarray(rgba)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(
            f"`{name}` must be a non-empty array of shape (M, N, 4), "
            f"got shape {arr.shape}"
        )
    if shape is not None and arr.shape[:2] != tuple(shape):
        raise ValueError(
            f"`{name}` has shape {arr.shape[:2]}, expected {tuple(shape)} "
            "to match the depth"
        )
    return arr.astype(float_type(arr.dtype), copy=False)

"""The Porter–Duff operators (Porter and Duff 1984; the thesis, fig. 2.1).

Images are premultiplied RGBA arrays of shape (M, N, 4).

Every operator of the thesis' figure 2.1 (from Porter and Duff 1984) is
``out = F_A * A + F_B * B`` on all four premultiplied channels, where ``F_A``
depends only on B's alpha and ``F_B`` only on A's. :data:`PORTER_DUFF` holds
each as two pairs ``(p, q)`` meaning ``F_A = p + q * alpha_B`` and
``F_B = p + q * alpha_A``.
"""

from __future__ import annotations

import numpy as np

from .._validation import float_type, validate_method

__all__ = [
    "PORTER_DUFF",
    "PORTER_DUFF_OPS",
    "PORTER_DUFF_ALIASES",
    "porter_duff",
    "clear",
    "copy_a",
    "copy_b",
    "over",
    "under",
    "in_",
    "mask",
    "out_",
    "stencil",
    "atop",
    "under_atop",
    "xor",
]


# ---------------------------------------------------------------------------
# Porter–Duff

#: The twelve operators of the thesis' figure 2.1: name -> ((p_A, q_A),
#: (p_B, q_B)) with ``F_A = p_A + q_A * alpha_B`` and
#: ``F_B = p_B + q_B * alpha_A``. Names follow Nuke's Merge node where it has
#: one ('under' = B over A, 'mask' = B in A, 'stencil' = B out A).
PORTER_DUFF: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "clear": ((0, 0), (0, 0)),  # 0
    "a": ((1, 0), (0, 0)),  # A
    "b": ((0, 0), (1, 0)),  # B
    "over": ((1, 0), (1, -1)),  # A over B
    "under": ((1, -1), (1, 0)),  # B over A
    "in": ((0, 1), (0, 0)),  # A in B
    "mask": ((0, 0), (0, 1)),  # B in A
    "out": ((1, -1), (0, 0)),  # A out B
    "stencil": ((0, 0), (1, -1)),  # B out A
    "atop": ((0, 1), (1, -1)),  # A atop B
    "under_atop": ((1, -1), (0, 1)),  # B atop A
    "xor": ((1, -1), (1, -1)),  # A xor B
}

#: Operator names, in the order of the thesis' figure 2.1.
PORTER_DUFF_OPS: tuple[str, ...] = tuple(PORTER_DUFF)

#: Other accepted spellings (the figure's own wording, and Nuke's 'copy').
PORTER_DUFF_ALIASES: dict[str, str] = {
    "copy": "a",
    "a_over_b": "over",
    "b_over_a": "under",
    "a_in_b": "in",
    "b_in_a": "mask",
    "a_out_b": "out",
    "b_out_a": "stencil",
    "a_atop_b": "atop",
    "b_atop_a": "under_atop",
    "a_xor_b": "xor",
}


def _as_rgba(rgba, name: str) -> np.ndarray:
    """Premultiplied RGBA (M, N, 4) as float; integers scale to [0, 1]."""
    arr = np.asarray(rgba)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(
            f"`{name}` must be a non-empty array of shape (M, N, 4), "
            f"got shape {arr.shape}"
        )
    if np.issubdtype(arr.dtype, np.integer):
        # integer pixels are fixed point, as OIIO reads them: max value = 1.0
        return arr.astype(np.float32) / np.float32(np.iinfo(arr.dtype).max)
    if not np.issubdtype(arr.dtype, np.floating):
        raise TypeError(f"`{name}` must be numeric, got dtype {arr.dtype}")
    return arr.astype(float_type(arr.dtype), copy=False)


def _check_out(out, shape, dtype, name="out") -> np.ndarray | None:
    if out is None:
        return None
    if not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != dtype:
        got = (
            f"{out.shape} {out.dtype}"
            if isinstance(out, np.ndarray)
            else type(out).__name__
        )
        raise ValueError(
            f"`{name}` must be an ndarray of shape {shape} and dtype "
            f"{np.dtype(dtype)}, got {got}"
        )
    if not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(f"`{name}` must be a writeable C-contiguous array")
    return out


def porter_duff(op: str, a, b, *, out: np.ndarray | None = None) -> np.ndarray:
    """Composite two premultiplied RGBA images with a Porter–Duff operator.

    Parameters
    ----------
    op : str
        One of :data:`PORTER_DUFF_OPS` ('clear', 'a', 'b', 'over', 'under',
        'in', 'mask', 'out', 'stencil', 'atop', 'under_atop', 'xor') or an
        alias from :data:`PORTER_DUFF_ALIASES` ('b_over_a', 'b_in_a', ...).
    a, b : array_like of shape (M, N, 4)
        Premultiplied RGBA. Integer arrays are fixed point (max = 1).
    out : ndarray of shape (M, N, 4), optional
        Where to write the result (may be `a` or `b`); its dtype must be the
        result's.

    Returns
    -------
    out : ndarray of shape (M, N, 4)
        ``F_A * a + F_B * b`` (float32, or float64 for float64 input). Alpha
        in the factors is clipped to [0, 1], as OIIO's ``over`` does.

    Raises
    ------
    ValueError
        For an unknown `op`, mismatched shapes or a wrong `out`.

    Examples
    --------
    >>> import numpy as np
    >>> red = np.array([[[0.5, 0, 0, 0.5]]]); grey = np.array([[[0.2, 0.2, 0.2, 1]]])
    >>> porter_duff("over", red, grey)[0, 0].tolist()
    [0.6, 0.1, 0.1, 1.0]
    """
    name = PORTER_DUFF_ALIASES.get(op, op)
    validate_method(name, PORTER_DUFF_OPS + tuple(PORTER_DUFF_ALIASES), "op")
    a = _as_rgba(a, "a")
    b = _as_rgba(b, "b")
    if a.shape != b.shape:
        raise ValueError(
            f"`a` and `b` must have the same shape, got {a.shape} and {b.shape}"
        )
    dtype = np.result_type(a.dtype, b.dtype)
    out = _check_out(out, a.shape, dtype)
    (pa, qa), (pb, qb) = PORTER_DUFF[name]
    # Factors from the other image's clipped alpha (fig. 2.1), one per pixel
    fa = pa + qa * np.clip(b[..., 3:4], 0, 1).astype(dtype)
    fb = pb + qb * np.clip(a[..., 3:4], 0, 1).astype(dtype)
    if out is None:
        out = np.empty(a.shape, dtype)
    # fa and fb are computed before out is written, so out may alias a or b
    np.multiply(fa, a, out=out)
    out += fb * b
    return out


def _named(op: str, doc: str):
    def f(a, b, *, out=None):
        return porter_duff(op, a, b, out=out)

    f.__name__ = f.__qualname__ = {
        "in": "in_",
        "out": "out_",
        "a": "copy_a",
        "b": "copy_b",
    }.get(op, op)
    f.__doc__ = (
        f"{doc} (Porter–Duff '{op}').\n\n"
        "Parameters\n----------\n"
        "a, b : array_like of shape (M, N, 4)\n    Premultiplied RGBA.\n"
        "out : ndarray of shape (M, N, 4), optional\n    Where to write the result.\n\n"
        "Returns\n-------\nout : ndarray of shape (M, N, 4)\n"
        "    See :func:`porter_duff`.\n"
    )
    return f


clear = _named("clear", "Transparent black")
copy_a = _named("a", "A alone")
copy_b = _named("b", "B alone")
over = _named("over", "A over B")
under = _named("under", "B over A")
in_ = _named("in", "The part of A inside B")
mask = _named("mask", "The part of B inside A (B in A)")
out_ = _named("out", "The part of A outside B")
stencil = _named("stencil", "The part of B outside A (B out A)")
atop = _named("atop", "A atop B")
under_atop = _named("under_atop", "B atop A")
xor = _named("xor", "A xor B")

"""Portable float maps (PFM): the disparity files of the Middlebury benchmark.

A PFM file is a three-line ASCII header and raw float32 samples::

    Pf            # 'Pf': one channel, 'PF': three channels (RGB)
    741 500       # width height
    -1.0          # scale: its sign is the byte order (< 0: little-endian)

followed by ``width * height * channels`` float32 values, row by row from the
*bottom* row of the image to the top (the format's origin is the lower-left
corner). Middlebury writes ``inf`` where there is no ground truth.

Some writers put the three header fields on one line or use other
whitespace; the reader accepts any whitespace between fields, with exactly
one whitespace byte after the scale (the format's rule: the samples start
right after it).
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["PFMError", "read_pfm", "write_pfm"]

_HEADER = re.compile(rb"\A(P[Ff])\s+(\d+)\s+(\d+)\s+([-+0-9.eE]+)\s")


class PFMError(ValueError):
    """A file that is not a valid PFM image."""


def read_pfm(path) -> np.ndarray:
    """Read a PFM file into an array in image order (top row first).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    data : ndarray of float32, shape (H, W) for 'Pf' or (H, W, 3) for 'PF'
        Native byte order; rows flipped so that row 0 is the top of the image.
        Non-finite values (Middlebury's ``inf`` = no ground truth) are kept.

    Raises
    ------
    PFMError
        If the header is malformed, the scale is zero, or the file is shorter
        than the header says (naming the file and the byte counts).
    """
    path = Path(path)
    raw = path.read_bytes()
    m = _HEADER.match(raw[:256])
    if m is None:
        raise PFMError(
            f"{path}: not a PFM file (expected a 'Pf' or 'PF' header, "
            f"width, height and scale; got {raw[:24]!r})"
        )
    kind, width, height, scale_text = m.groups()
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise PFMError(f"{path}: image size must be positive, got {width}x{height}")
    try:
        scale = float(scale_text)
    except ValueError:
        raise PFMError(f"{path}: bad scale {scale_text!r}") from None
    if scale == 0 or not np.isfinite(scale):
        raise PFMError(f"{path}: scale must be a non-zero number, got {scale}")
    channels = 3 if kind == b"PF" else 1
    # The sign of the scale is the byte order (its magnitude is not used)
    dtype = np.dtype("<f4" if scale < 0 else ">f4")
    count = width * height * channels
    start = m.end()
    have = len(raw) - start
    if have < 4 * count:
        raise PFMError(
            f"{path}: truncated: {width}x{height}x{channels} floats need "
            f"{4 * count} bytes, the file has {have}"
        )
    data = np.frombuffer(raw, dtype, count, offset=start).astype(np.float32)
    data = data.reshape((height, width, channels) if channels == 3 else (height, width))
    # Rows are stored bottom-to-top
    return np.ascontiguousarray(data[::-1])


def write_pfm(path, data, *, byteorder: str = "little") -> None:
    """Write a float image as PFM, atomically.

    Parameters
    ----------
    path : str or Path
    data : array_like of shape (H, W), (H, W, 1) or (H, W, 3)
        Top row first (image order); converted to float32. Non-finite values
        are written as they are (``inf`` is Middlebury's "no ground truth").
    byteorder : {'little', 'big'}
        Byte order of the samples (the sign of the header's scale).

    Raises
    ------
    ValueError
        If `data` has another shape, or `byteorder` is not 'little' or 'big'.
    """
    arr = np.asarray(data)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)) or arr.size == 0:
        raise ValueError(
            "`data` must be a non-empty array of shape (H, W) or (H, W, 3), "
            f"got shape {arr.shape}"
        )
    if byteorder not in ("little", "big"):
        raise ValueError(f"`byteorder` must be 'little' or 'big', got {byteorder!r}")
    kind = "PF" if arr.ndim == 3 else "Pf"
    dtype = "<f4" if byteorder == "little" else ">f4"
    scale = -1.0 if byteorder == "little" else 1.0
    header = f"{kind}\n{arr.shape[1]} {arr.shape[0]}\n{scale:.1f}\n".encode("ascii")
    body = np.ascontiguousarray(arr[::-1], dtype=dtype).tobytes()
    _atomic_write_bytes(Path(path), header + body)


def _atomic_write_bytes(path: Path, payload: bytes) -> None:
    """Write through a temporary file and a rename: never a partial file."""
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise FileNotFoundError(f"{path}: directory {directory} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".pfm", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise

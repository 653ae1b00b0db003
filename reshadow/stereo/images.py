"""Stereo photographs in: read, linearised, and converted for the matcher."""

from __future__ import annotations

import os

import numpy as np

from .calib import StereoError

__all__ = ["read_stereo_image", "srgb_to_linear"]


# --------------------------------------------------------------------------
# Images


def srgb_to_linear(values) -> np.ndarray:
    """The sRGB decoding function (IEC 61966-2-1) on values in [0, 1].

    EXR colour is linear; 8-bit photographs are sRGB-encoded.
    """
    v = np.asarray(values, np.float32)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(
        np.float32
    )


def read_stereo_image(path) -> np.ndarray:
    """Read a photograph of a stereo pair as RGB, (H, W, 3) uint8 or uint16.

    A grey image is repeated to three channels; alpha is dropped.
    """
    import cv2

    path = str(path)
    if not os.path.isfile(path):
        raise StereoError(f"{path}: no such image")
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise StereoError(f"{path}: cannot read it as an image")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=-1)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    elif img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    else:
        img = np.repeat(img[..., :1], 3, axis=-1)
    if img.dtype not in (np.uint8, np.uint16):
        raise StereoError(f"{path}: expected an 8- or 16-bit image, got {img.dtype}")
    return img


def _as_image(img, name: str) -> np.ndarray:
    """(H, W, 3) array of the photograph: uint8, uint16 or float in [0, 1]."""
    if isinstance(img, (str, os.PathLike)):
        return read_stereo_image(img)
    arr = np.asarray(img)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=-1)
    if (
        arr.ndim != 3
        or arr.shape[2] not in (3, 4)
        or arr.shape[0] < 2
        or arr.shape[1] < 2
    ):
        raise StereoError(
            f"`{name}` must be an image of shape (H, W), (H, W, 3) or (H, W, 4), "
            f"got shape {arr.shape}"
        )
    arr = arr[..., :3]
    if not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise StereoError(f"`{name}` must be numeric, got dtype {arr.dtype}")
    return arr


def _unit_range(img: np.ndarray) -> np.ndarray:
    """Image values as float32 in [0, 1] (integers by their type's range)."""
    if np.issubdtype(img.dtype, np.integer):
        return img.astype(np.float32) / np.float32(np.iinfo(img.dtype).max)
    return np.clip(np.nan_to_num(img.astype(np.float32)), 0, 1)


def _to_uint8(img: np.ndarray) -> np.ndarray:
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    return np.rint(_unit_range(img) * 255).astype(np.uint8)

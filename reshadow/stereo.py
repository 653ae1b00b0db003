"""Depth images from rectified stereo photographs (the thesis' chapter 6).

The thesis proposes giving real photographs the depth that computer-generated
images carry, "from image methods, such as stereo image matching", and notes
that such depth "will be sparser than that of a computer generated one ... so
some form of reconstruction should be performed" (section 6.1). This module
does both, with OpenCV:

1. **Matching.** Semi-global matching (``cv2.StereoSGBM``) of the left image
   against the right one and of the right against the left
   (``cv2.ximgproc.createRightMatcher``). Both images are padded on the left
   by the search range (border replication) before matching and cropped
   afterwards: a plain ``StereoSGBM`` call leaves the first
   ``minDisparity + numDisparities`` columns empty, 8 % of the Motorcycle
   pair. SGBM returns disparity x 16 (4 fractional bits).
2. **Confidence.** The left-right consistency check and the depth-edge test
   of ``cv2.ximgproc.DisparityWLSFilter`` give a confidence in [0, 1] per
   pixel (``getConfidenceMap() / 255``); matches at the ends of the search
   range are not trusted (the true disparity may lie beyond it).
3. **Sparse to dense.** The WLS filter (a fast global smoother guided by the
   left colour image, weighted by the confidence) fills what the check
   rejected; holes the filter cannot reach are filled by a normalized
   fast-global-smoother pass over the valid disparities, then by
   ``cv2.inpaint``. The pixels that hold no trusted measurement are marked in
   ``Z.filled``.
4. **Depth.** Middlebury's ``Z = baseline * f / (d + doffs)`` (mm), in metres
   unless asked otherwise, then the thesis' "interactive depth scaling"
   (``Z * scale + offset``) for pairs whose scale is unknown.

The thesis leaves the depth of a real image to be "matched in some fashion"
to the computer-generated one by hand. With a calibrated pair that is not
needed: the imported image carries the left camera (``worldToCamera`` the
identity, ``worldToNDC`` from the intrinsics), so a CG layer rendered with
that camera composites directly, and one rendered in another world frame
composites in the shared camera space (the contract's rule).

Disparity convention (Middlebury): the left pixel at column ``x`` with
disparity ``d`` shows the same point as the right pixel at ``x - d``.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from ._constants import STEREO_CONFIDENCE_THRESHOLD, STEREO_TEXTURE_STD
from ._validation import validate_method
from .camera import Camera

__all__ = [
    "PRESETS",
    "StereoCalib",
    "StereoError",
    "StereoMatch",
    "calib_from_q",
    "depth_from_disparity",
    "disparity_from_depth",
    "import_stereo",
    "match_stereo",
    "read_calib",
    "read_middlebury_calib",
    "read_q_matrix",
    "read_stereo_image",
    "srgb_to_linear",
]

log = logging.getLogger(__name__)

Units = Literal["m", "mm"]
_MM_PER_UNIT = {"m": 1000.0, "mm": 1.0}

#: Matching presets, chosen by measurement on the Middlebury 2014 Motorcycle
#: pair (``python examples/bench_stereo.py``; the README gives the figures):
#:
#: * ``draft``: 3-way SGBM, 3x3 blocks, WLS;
#: * ``default``: 4-path SGBM (``MODE_HH4``: on that pair more accurate than
#:   the 8-path ``HH`` and 5-path ``SGBM`` modes, and faster than ``HH``),
#:   3x3 blocks, uniqueness 10, WLS;
#: * ``final``: ``default`` on the pair enlarged 2x (sub-pixel accuracy).
#:
#: Alternatives that measured worse: larger blocks, grey instead of colour,
#: a larger P2, the ximgproc sample's WLS sigma and lambda, padding the
#: right border as well, a larger search range than the scene needs, a
#: colour-guided weighted median over the filled pixels, fusing two block
#: sizes or two modes by confidence.
#:
#: ``P1``/``P2`` are given per channel and block pixel, as OpenCV's docs
#: write them (``P1 = 8 * cn * blockSize**2``): the factors here are the 8.
_PRESET_BASE = dict(
    mode="hh4",
    block_size=3,
    p1=4,
    p2=32,
    uniqueness=10,
    wls_lambda=4000.0,
    wls_sigma=1.0,
    upsample=1,
)
PRESETS: dict[str, dict] = {
    "draft": {**_PRESET_BASE, "mode": "sgbm3way"},
    "default": dict(_PRESET_BASE),
    "final": {**_PRESET_BASE, "upsample": 2},
}

_MODES = {"sgbm": "MODE_SGBM", "hh": "MODE_HH", "sgbm3way": "MODE_SGBM_3WAY"}
_MODES["hh4"] = "MODE_HH4"


class StereoError(ValueError):
    """Bad stereo input: unreadable or mismatched images, a bad calibration."""


# --------------------------------------------------------------------------
# Calibration


@dataclass(frozen=True)
class StereoCalib:
    """Calibration of a rectified stereo pair, in the Middlebury 2014 terms.

    Parameters
    ----------
    cam0, cam1 : ndarray of shape (3, 3)
        Intrinsics ``[f 0 cx; 0 f cy; 0 0 1]`` of the left and right cameras,
        in pixels; pixel centres on integers (OpenCV's and Middlebury's
        convention: the first pixel's centre is at 0).
    doffs : float
        ``cam1.cx - cam0.cx`` in pixels: the disparity offset, so that the
        depth is ``baseline * f / (d + doffs)``.
    baseline : float
        Distance between the camera centres, in millimetres.
    width, height : int or None
        Image size the calibration is for; None when unknown (an OpenCV
        ``Q`` matrix does not say).
    ndisp : int or None
        A conservative bound on the disparities (Middlebury's ``ndisp``).
    vmin, vmax : float or None
        Tight bounds on the disparities, when the file gives them.
    extra : dict
        Other ``key=value`` entries of the file (``isint``, ``dyavg`` ...).
    source : str or None
        The file it came from, for messages.
    """

    cam0: np.ndarray
    cam1: np.ndarray
    doffs: float
    baseline: float
    width: int | None = None
    height: int | None = None
    ndisp: int | None = None
    vmin: float | None = None
    vmax: float | None = None
    extra: dict = field(default_factory=dict, compare=False)
    source: str | None = field(default=None, compare=False)

    def __post_init__(self):
        for name in ("cam0", "cam1"):
            k = np.asarray(getattr(self, name), np.float64)
            if k.shape != (3, 3) or not np.all(np.isfinite(k)):
                raise StereoError(
                    f"{self.name}: `{name}` must be a finite 3x3 matrix, "
                    f"got shape {k.shape}"
                )
            if not (k[0, 0] > 0 and k[1, 1] > 0):
                raise StereoError(
                    f"{self.name}: `{name}` focal lengths must be positive, "
                    f"got fx={k[0, 0]}, fy={k[1, 1]}"
                )
            object.__setattr__(self, name, k)
        if not (np.isfinite(self.baseline) and self.baseline > 0):
            raise StereoError(
                f"{self.name}: `baseline` must be a positive distance in mm, "
                f"got {self.baseline}"
            )
        if not np.isfinite(self.doffs):
            raise StereoError(f"{self.name}: `doffs` must be finite, got {self.doffs}")
        for name in ("width", "height", "ndisp"):
            v = getattr(self, name)
            if v is not None:
                if int(v) != v or int(v) < 1:
                    raise StereoError(
                        f"{self.name}: `{name}` must be a positive integer, got {v}"
                    )
                object.__setattr__(self, name, int(v))
        object.__setattr__(self, "doffs", float(self.doffs))
        object.__setattr__(self, "baseline", float(self.baseline))

    @property
    def name(self) -> str:
        """The source file, or '<calibration>'."""
        return self.source or "<calibration>"

    @property
    def fx(self) -> float:
        """Horizontal focal length of the left camera, pixels."""
        return float(self.cam0[0, 0])

    @property
    def fy(self) -> float:
        """Vertical focal length of the left camera, pixels."""
        return float(self.cam0[1, 1])

    @property
    def cx(self) -> float:
        """Principal point column of the left camera (pixel centres on integers)."""
        return float(self.cam0[0, 2])

    @property
    def cy(self) -> float:
        """Principal point row of the left camera (pixel centres on integers)."""
        return float(self.cam0[1, 2])

    def camera(self, *, width: int | None = None, height: int | None = None) -> Camera:
        """The left camera by the contract (identity worldToCamera, planar depth).

        Parameters
        ----------
        width, height : int, optional
            Image size; if None, the calibration's (an error when unknown).
        """
        w = self.width if width is None else int(width)
        h = self.height if height is None else int(height)
        if w is None or h is None:
            raise StereoError(
                f"{self.name}: the image size is unknown; pass `width` and `height`"
            )
        return Camera.from_intrinsics(self.fx, self.fy, self.cx, self.cy, w, h)

    def scaled(self, factor: float) -> StereoCalib:
        """The calibration of the pair resized by `factor` (0.5: half size).

        Pixel centres sit on integers, so a pixel coordinate ``x`` maps to
        ``(x + 0.5) * factor - 0.5``; lengths in pixels (f, doffs, ndisp)
        scale by `factor`. The size is rounded as ``cv2.resize`` rounds it.
        """
        if not factor > 0:
            raise ValueError(f"`factor` must be positive, got {factor}")

        def k(m):
            m = m.copy()
            m[0, 0] *= factor
            m[1, 1] *= factor
            m[0, 2] = (m[0, 2] + 0.5) * factor - 0.5
            m[1, 2] = (m[1, 2] + 0.5) * factor - 0.5
            return m

        def size(n):
            return None if n is None else max(1, round(n * factor))

        return replace(
            self,
            cam0=k(self.cam0),
            cam1=k(self.cam1),
            doffs=self.doffs * factor,
            width=size(self.width),
            height=size(self.height),
            ndisp=None
            if self.ndisp is None
            else max(1, math.ceil(self.ndisp * factor)),
            vmin=None if self.vmin is None else self.vmin * factor,
            vmax=None if self.vmax is None else self.vmax * factor,
        )

    def q_matrix(self) -> np.ndarray:
        """The OpenCV reprojection matrix ``Q`` (4x4, column vectors) of this pair.

        ``[X Y Z W]^T = Q [x y d 1]^T`` gives the OpenCV camera-frame point
        (+y down) ``(X, Y, Z) / W`` in millimetres, as ``cv2.stereoRectify``
        writes it for cameras translated by ``Tx = -baseline``.
        """
        tx = -self.baseline
        q = np.zeros((4, 4))
        q[0, 0] = q[1, 1] = 1.0
        q[0, 3], q[1, 3], q[2, 3] = -self.cx, -self.cy, self.fx
        q[3, 2] = -1.0 / tx
        q[3, 3] = (self.cx - (self.cx + self.doffs)) / tx
        return q

    @classmethod
    def uncalibrated(
        cls,
        width: int,
        height: int,
        *,
        fov: float = 60.0,
        baseline: float = 1000.0,
    ) -> StereoCalib:
        """A stand-in calibration for a pair whose calibration is unknown.

        A pinhole with horizontal field of view `fov` (degrees), the principal
        point at the image centre, no disparity offset, and a `baseline` in
        mm (1 m by default: depth is then ``f / d`` metres). Depth is right
        only up to a scale; set it with ``import_stereo(..., scale=,
        offset=)`` (the thesis' interactive depth scaling).
        """
        if not 0 < fov < 180:
            raise ValueError(f"`fov` must be in (0, 180) degrees, got {fov}")
        f = 0.5 * width / math.tan(math.radians(fov) / 2)
        k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
        return cls(k, k.copy(), 0.0, baseline, width, height, source="<uncalibrated>")


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def _parse_matrix(text: str, where: str) -> np.ndarray:
    body = text.strip()
    if not (body.startswith("[") and body.endswith("]")):
        raise StereoError(f"{where} must be a matrix in brackets [a b c; d e f; g h i]")
    rows = [r.split() for r in body[1:-1].replace(",", " ").split(";")]
    try:
        values = [[float(x) for x in r] for r in rows]
    except ValueError:
        raise StereoError(f"{where} has entries that are not numbers: {body}") from None
    if [len(r) for r in values] != [3, 3, 3]:
        raise StereoError(
            f"{where} must be 3x3, got rows of {[len(r) for r in rows]} entries"
        )
    return np.array(values, np.float64)


def read_middlebury_calib(path) -> StereoCalib:
    """Read a Middlebury 2014 ``calib.txt``.

    The file holds ``key=value`` lines::

        cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]
        cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]
        doffs=131.111
        baseline=193.001
        width=2964
        height=1988
        ndisp=280
        vmin=31
        vmax=257

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    StereoCalib

    Raises
    ------
    StereoError
        Naming the file and the line: a missing ``cam0`` or ``baseline``, a
        malformed matrix or number, a non-positive focal length or baseline.
        A ``doffs`` that disagrees with ``cam1.cx - cam0.cx`` by more than
        0.01 px is a warning (the file's ``doffs`` is used); a missing
        ``doffs`` is taken from the matrices.
    """
    path = Path(path)
    if not path.is_file():
        raise StereoError(f"{path}: no such calibration file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise StereoError(f"{path}: not a text calibration file") from None
    values: dict[str, str] = {}
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        key, sep, value = line.partition("=")
        if not sep or not key.strip():
            raise StereoError(
                f"{path}, line {lineno}: expected key=value, got {line!r}"
            )
        values[key.strip()] = value.strip()
    where = str(path)

    def number(key, kind=float, required=False):
        if key not in values:
            if required:
                raise StereoError(f"{where}: missing '{key}='")
            return None
        text = values[key]
        if not re.fullmatch(_NUM, text):
            raise StereoError(f"{where}: '{key}' must be a number, got {text!r}")
        v = float(text)
        if kind is int:
            if v != int(v):
                raise StereoError(f"{where}: '{key}' must be an integer, got {text!r}")
            return int(v)
        return v

    if "cam0" not in values:
        raise StereoError(f"{where}: missing 'cam0=[f 0 cx; 0 f cy; 0 0 1]'")
    cam0 = _parse_matrix(values["cam0"], f"{where}: 'cam0'")
    cam1 = (
        _parse_matrix(values["cam1"], f"{where}: 'cam1'")
        if "cam1" in values
        else cam0.copy()
    )
    baseline = number("baseline", required=True)
    doffs = number("doffs")
    from_matrices = float(cam1[0, 2] - cam0[0, 2])
    if doffs is None:
        doffs = from_matrices
    elif abs(doffs - from_matrices) > 0.01:
        warnings.warn(
            f"{where}: doffs={doffs} differs from cam1.cx - cam0.cx = "
            f"{from_matrices:.3f}; using doffs",
            UserWarning,
            stacklevel=2,
        )
    known = {"cam0", "cam1", "doffs", "baseline", "width", "height", "ndisp"}
    known |= {"vmin", "vmax"}
    return StereoCalib(
        cam0,
        cam1,
        doffs,
        baseline,
        number("width", int),
        number("height", int),
        number("ndisp", int),
        number("vmin"),
        number("vmax"),
        extra={k: v for k, v in values.items() if k not in known},
        source=where,
    )


def calib_from_q(
    q,
    *,
    width: int | None = None,
    height: int | None = None,
    units: Units = "mm",
    source: str | None = None,
) -> StereoCalib:
    """Calibration from OpenCV's 4x4 reprojection matrix ``Q``.

    ``cv2.stereoRectify`` writes ``Q = [[1, 0, 0, -cx], [0, 1, 0, -cy],
    [0, 0, 0, f], [0, 0, -1/Tx, (cx - cx')/Tx]]``, so ``f = Q[2,3]``,
    ``baseline = -Tx = 1/Q[3,2]`` and ``doffs = cx' - cx = Q[3,3]/Q[3,2]``.
    ``Q`` may be given up to a non-zero factor (it is homogeneous); it is
    normalized by ``Q[0,0]``.

    Parameters
    ----------
    q : array_like of shape (4, 4)
    width, height : int, optional
        Image size (``Q`` does not carry it).
    units : {'mm', 'm'}
        Unit of the calibration's translation (that of the calibration
        target's square size): ``Q`` itself does not say.

    Raises
    ------
    StereoError
        If `q` is not a finite 4x4 matrix of that form, or its baseline is
        not positive (the cameras are swapped: exchange the images).
    """
    where = source or "<Q matrix>"
    units = validate_method(units, ("m", "mm"), "units")
    q = np.asarray(q, np.float64)
    if q.shape != (4, 4) or not np.all(np.isfinite(q)):
        raise StereoError(
            f"{where}: `Q` must be a finite 4x4 matrix, got shape {q.shape}"
        )
    if q[0, 0] == 0:
        raise StereoError(f"{where}: `Q[0,0]` is 0; not a cv2.stereoRectify matrix")
    q = q / q[0, 0]
    # The rows of a rectified pair's Q: no skew, no rotation terms
    pattern_zero = [
        (0, 1),
        (0, 2),
        (1, 0),
        (1, 2),
        (2, 0),
        (2, 1),
        (2, 2),
        (3, 0),
        (3, 1),
    ]
    off = max(abs(q[i, j]) for i, j in pattern_zero)
    if off > 1e-9 * max(1.0, np.abs(q).max()) or abs(q[1, 1] - 1) > 1e-9:
        raise StereoError(
            f"{where}: not the reprojection matrix of a rectified pair "
            "(expected the form of cv2.stereoRectify's Q)"
        )
    f = q[2, 3]
    if not f > 0:
        raise StereoError(f"{where}: focal length Q[2,3] must be positive, got {f}")
    if q[3, 2] == 0:
        raise StereoError(f"{where}: Q[3,2] = -1/Tx is 0: the baseline is infinite")
    baseline = 1.0 / q[3, 2] * _MM_PER_UNIT[units]
    if not baseline > 0:
        raise StereoError(
            f"{where}: the baseline -Tx = {1.0 / q[3, 2]:.6g} is negative: the left "
            "and right images are swapped"
        )
    cx, cy = -q[0, 3], -q[1, 3]
    doffs = q[3, 3] / q[3, 2]
    cam0 = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]])
    cam1 = np.array([[f, 0, cx + doffs], [0, f, cy], [0, 0, 1]])
    return StereoCalib(cam0, cam1, doffs, baseline, width, height, source=where)


def read_q_matrix(
    path,
    *,
    key: str = "Q",
    width: int | None = None,
    height: int | None = None,
    units: Units = "mm",
) -> StereoCalib:
    """Read ``Q`` from an OpenCV YAML/XML file (``cv2.FileStorage``) or ``.npy``.

    Parameters
    ----------
    path : str or Path
        ``.yml``/``.yaml``/``.xml``/``.json`` (OpenCV FileStorage, node `key`),
        ``.npy`` (a 4x4 array) or a text file of 16 numbers.
    key : str
        FileStorage node that holds ``Q``.
    width, height, units
        As :func:`calib_from_q`; width and height are also read from nodes
        ``width``/``height`` (or ``image_width``/``image_height``) if present.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise StereoError(f"{path}: no such calibration file")
    ext = path.suffix.lower()
    if ext == ".npy":
        try:
            q = np.load(path, allow_pickle=False)
        except ValueError as exc:
            raise StereoError(f"{path}: cannot read: {exc}") from None
    elif ext in (".yml", ".yaml", ".xml", ".json", ".gz"):
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except cv2.error as exc:
            raise StereoError(
                f"{path}: not an OpenCV FileStorage file: {exc}"
            ) from None
        try:
            if not fs.isOpened():
                raise StereoError(f"{path}: OpenCV cannot open it")
            node = fs.getNode(key)
            if node.empty():
                keys = ", ".join(fs.root().keys()) or "none"
                raise StereoError(f"{path}: no node {key!r} (nodes: {keys})")
            q = node.mat()
            if q is None:
                raise StereoError(f"{path}: node {key!r} is not a matrix")
            for wkey, hkey in (("width", "height"), ("image_width", "image_height")):
                wn, hn = fs.getNode(wkey), fs.getNode(hkey)
                if width is None and not wn.empty():
                    width = int(wn.real())
                if height is None and not hn.empty():
                    height = int(hn.real())
        finally:
            fs.release()
    else:
        try:
            q = np.array(path.read_text().replace(",", " ").split(), np.float64)
        except ValueError:
            raise StereoError(f"{path}: expected 16 numbers (the 4x4 Q)") from None
        if q.size != 16:
            raise StereoError(f"{path}: expected 16 numbers (the 4x4 Q), got {q.size}")
        q = q.reshape(4, 4)
    return calib_from_q(q, width=width, height=height, units=units, source=str(path))


def read_calib(path, **kwargs) -> StereoCalib:
    """Read a Middlebury ``calib.txt`` or an OpenCV ``Q`` file, by its content.

    OpenCV files (``.yml``, ``.yaml``, ``.xml``, ``.json``, ``.npy``) go to
    :func:`read_q_matrix` (keywords passed on); anything else is read as a
    Middlebury ``calib.txt``.
    """
    ext = Path(path).suffix.lower()
    if ext in (".yml", ".yaml", ".xml", ".json", ".npy", ".gz"):
        return read_q_matrix(path, **kwargs)
    if kwargs:
        raise TypeError(
            f"unexpected keywords for a Middlebury calib.txt: {list(kwargs)}"
        )
    return read_middlebury_calib(path)


# --------------------------------------------------------------------------
# Depth <-> disparity


def depth_from_disparity(
    disparity, calib: StereoCalib, *, units: Units = "m"
) -> np.ndarray:
    """Planar depth ``baseline * f / (d + doffs)`` of disparities (pixels).

    Parameters
    ----------
    disparity : array_like
        Middlebury disparities; NaN or +-inf where there is none.
    calib : StereoCalib
    units : {'m', 'mm'}

    Returns
    -------
    depth : ndarray of float32, same shape
        +inf where there is no disparity or ``d + doffs <= 0`` (a point at or
        beyond infinity: no depth).
    """
    units = validate_method(units, ("m", "mm"), "units")
    d = np.asarray(disparity, np.float64) + calib.doffs
    with np.errstate(divide="ignore", invalid="ignore"):
        z = calib.baseline * calib.fx / d / _MM_PER_UNIT[units]
    z[~(d > 0) | ~np.isfinite(z)] = np.inf
    return z.astype(np.float32)


def disparity_from_depth(
    depth, calib: StereoCalib, *, units: Units = "m"
) -> np.ndarray:
    """Inverse of :func:`depth_from_disparity`; NaN where there is no depth."""
    units = validate_method(units, ("m", "mm"), "units")
    z = np.asarray(depth, np.float64) * _MM_PER_UNIT[units]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = calib.baseline * calib.fx / z - calib.doffs
    d[~(np.isfinite(z) & (z > 0))] = np.nan
    return d.astype(np.float32)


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


# --------------------------------------------------------------------------
# Matching


@dataclass
class StereoMatch:
    """Dense disparity of the left image, with its confidence.

    Attributes
    ----------
    disparity : ndarray of float32, shape (H, W)
        Middlebury disparity (left column x matches right column x - d); NaN
        where there is no estimate (only when nothing could be matched).
    confidence : ndarray of float32, shape (H, W)
        0 (no trusted match: the value was filled) to 1.
    filled : ndarray of bool, shape (H, W)
        Pixels whose disparity the sparse-to-dense step made up.
    params : dict
        The matcher's parameters, for the record.
    """

    disparity: np.ndarray
    confidence: np.ndarray
    filled: np.ndarray
    params: dict = field(default_factory=dict)


def _resolve_params(preset: str, overrides: Mapping) -> dict:
    preset = validate_method(preset, tuple(PRESETS), "preset")
    params = dict(PRESETS[preset])
    for k, v in overrides.items():
        if v is not None:
            if k not in params:
                raise TypeError(f"unknown matcher parameter {k!r}")
            params[k] = v
    params["mode"] = validate_method(params["mode"], tuple(_MODES), "mode")
    bs = int(params["block_size"])
    if bs < 1 or bs % 2 == 0:
        raise ValueError(f"`block_size` must be odd and >= 1, got {bs}")
    return params


def _num_disparities(width: int, calib: StereoCalib | None, min_disparity: int) -> int:
    """Search range, a multiple of 16 (SGBM's requirement)."""
    if calib is not None and calib.vmax is not None:
        span = calib.vmax - min_disparity + 1
    elif calib is not None and calib.ndisp is not None:
        span = calib.ndisp - min_disparity
    else:
        # No bound given: a quarter of the width (close objects of a
        # typical baseline-to-distance ratio of 1:10 at 60 degrees)
        span = width / 4
    return int(max(16, 16 * math.ceil(span / 16)))


def match_stereo(
    left,
    right,
    *,
    preset: str = "default",
    min_disparity: int = 0,
    num_disparities: int | None = None,
    calib: StereoCalib | None = None,
    fill: bool = True,
    **params,
) -> StereoMatch:
    """Dense disparity of a rectified pair, with confidence and filled mask.

    Parameters
    ----------
    left, right : ndarray of shape (H, W, 3) or (H, W)
        uint8, uint16 or float in [0, 1]; RGB or BGR (the cost is symmetric
        in the channels), the same for both.
    preset : {'draft', 'default', 'final'}
        Matcher settings (see :data:`PRESETS`).
    min_disparity : int
        Smallest disparity searched.
    num_disparities : int, optional
        Search range, rounded up to a multiple of 16. If None, from
        `calib` (``vmax``, else ``ndisp``) or a quarter of the width.
    calib : StereoCalib, optional
        Only for the search range.
    fill : bool
        Fill the pixels without a trusted match (the sparse-to-dense step).
        False leaves NaN there.
    **params
        Overrides of the preset's entries: ``mode`` ('sgbm', 'hh', 'hh4',
        'sgbm3way'), ``block_size``, ``p1``, ``p2``, ``uniqueness``,
        ``wls_lambda``, ``wls_sigma``, ``upsample`` (match the pair
        enlarged by this factor, for sub-pixel accuracy).

    Returns
    -------
    StereoMatch
    """
    import cv2

    a = _to_uint8(_as_image(left, "left"))
    b = _to_uint8(_as_image(right, "right"))
    if a.shape != b.shape:
        raise StereoError(
            f"the images differ in size: left {a.shape[1]}x{a.shape[0]}, "
            f"right {b.shape[1]}x{b.shape[0]}"
        )
    p = _resolve_params(preset, params)
    h, w = a.shape[:2]
    min_d = int(min_disparity)
    nd = num_disparities
    nd = _num_disparities(w, calib, min_d) if nd is None else 16 * math.ceil(nd / 16)
    if nd < 16:
        raise ValueError(f"`num_disparities` must be >= 1, got {num_disparities}")
    p.update(min_disparity=min_d, num_disparities=nd)
    up = int(p["upsample"])
    if up < 1:
        raise ValueError(f"`upsample` must be an integer >= 1, got {p['upsample']}")
    if up > 1:
        return _match_upsampled(a, b, p, up, fill)
    bs = int(p["block_size"])
    cn = 3

    # Padding: SGBM cannot match the first min_d + nd columns (no right pixel
    # at x - d); replicate the border so that they get costs and smoothness
    band = max(0, min_d + nd)
    pa = cv2.copyMakeBorder(a, 0, 0, band, 0, cv2.BORDER_REPLICATE)
    pb = cv2.copyMakeBorder(b, 0, 0, band, 0, cv2.BORDER_REPLICATE)

    # Matching, left against right and right against left
    matcher = cv2.StereoSGBM_create(
        minDisparity=min_d,
        numDisparities=nd,
        blockSize=bs,
        P1=int(p["p1"] * cn * bs * bs),
        P2=int(p["p2"] * cn * bs * bs),
        uniquenessRatio=int(p["uniqueness"]),
        mode=getattr(cv2, "STEREO_SGBM_" + _MODES[p["mode"]]),
    )
    t0 = time.perf_counter()
    raw_left = matcher.compute(pa, pb)
    right_matcher = cv2.ximgproc.createRightMatcher(matcher)
    raw_right = right_matcher.compute(pb, pa)
    log.debug(
        "SGBM pair %dx%d, %d disparities: %.3f s", w, h, nd, time.perf_counter() - t0
    )

    # Matches at the ends of the search range are not trusted: the true
    # disparity may lie beyond it (an identical pair matches at d = 0)
    lo, hi = 16 * min_d, 16 * (min_d + nd - 1)
    raw_left[(raw_left <= lo) | (raw_left >= hi)] = 16 * (min_d - 1)
    rneg = -raw_right.astype(np.int32)
    raw_right[(rneg <= lo) | (rneg >= hi)] = -16 * (min_d + nd)
    n_valid = int(np.count_nonzero(raw_left[:, band:] >= lo))
    if n_valid == 0:
        nan = np.full((h, w), np.nan, np.float32)
        return StereoMatch(nan, np.zeros((h, w), np.float32), np.zeros((h, w), bool), p)

    # Confidence and edge-aware fill: WLS filter guided by the left image
    wls = cv2.ximgproc.createDisparityWLSFilter(matcher)
    wls.setLambda(float(p["wls_lambda"]))
    wls.setSigmaColor(float(p["wls_sigma"]))
    filtered = wls.filter(raw_left, pa, disparity_map_right=raw_right)
    conf = wls.getConfidenceMap()
    crop = slice(band, band + w)
    filtered, conf = filtered[:, crop], conf[:, crop]
    raw = raw_left[:, crop]
    # The filter divides by a weight sum that can vanish: its int16 output
    # then saturates. Anything outside the searched range is a hole
    disp = filtered.astype(np.float32) / 16
    holes = (filtered <= lo) | (filtered > hi)
    confidence = np.clip(conf.astype(np.float32) / 255, 0, 1)
    confidence[(raw <= lo) | holes] = 0
    filled = confidence <= 0
    # No texture, no evidence: a flat window matches at every disparity
    grey = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY).astype(np.float32)
    mean = cv2.blur(grey, (7, 7))
    std = np.sqrt(np.maximum(cv2.blur(grey * grey, (7, 7)) - mean * mean, 0))
    confidence *= np.clip(std / STEREO_TEXTURE_STD, 0, 1)
    if not fill:
        disp[filled] = np.nan
        return StereoMatch(disp, confidence, np.zeros((h, w), bool), p)
    if holes.any():
        disp = _fill_holes(disp, ~holes, a)
    return StereoMatch(disp.astype(np.float32), confidence, filled, p)


def _match_upsampled(a, b, p: dict, up: int, fill: bool) -> StereoMatch:
    """Match the pair enlarged `up` times and shrink the result.

    Why: SGBM's sub-pixel step (a parabola through three costs) pulls
    disparities towards integers; matching at twice the resolution halves
    that error. On Motorcycle bad-2.0 falls from 6.1 % to 5.7 % and the mean
    error from 1.17 to 0.97 px, for 10x the time.
    """
    import cv2

    h, w = a.shape[:2]
    big = [
        cv2.resize(x, (w * up, h * up), interpolation=cv2.INTER_CUBIC) for x in (a, b)
    ]
    q = {k: v for k, v in p.items() if k not in ("min_disparity", "num_disparities")}
    q["upsample"] = 1
    m = match_stereo(
        big[0],
        big[1],
        min_disparity=p["min_disparity"] * up,
        num_disparities=p["num_disparities"] * up,
        fill=fill,
        **{k: v for k, v in q.items()},
    )

    # Area averaging back to the pair's size (disparities scale by 1/up)
    def shrink(x):
        return cv2.resize(x.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)

    disp = shrink(m.disparity) / up
    conf = shrink(m.confidence)
    filled = shrink(m.filled) > 0.5
    conf[filled] = 0
    return StereoMatch(disp, conf, filled, p)


def _fill_holes(disp: np.ndarray, valid: np.ndarray, guide: np.ndarray) -> np.ndarray:
    """Fill ``~valid`` pixels edge-aware from the valid ones (guided by colour).

    Normalized smoothing: ``FGS(d * w) / FGS(w)`` with the validity as the
    weight ``w`` is the valid disparities spread along colour-coherent paths
    (what the WLS filter does with its confidence). Pixels the smoother
    leaves without weight (a hole far from any valid pixel across strong
    edges) are inpainted (Telea).
    """
    import cv2

    w = valid.astype(np.float32)
    d = np.where(valid, disp, 0).astype(np.float32)
    # lambda 500, sigma 8 (of 255): spreads over tens of pixels, stops at edges
    num = cv2.ximgproc.fastGlobalSmootherFilter(guide, d, 500.0, 8.0)
    den = cv2.ximgproc.fastGlobalSmootherFilter(guide, w, 500.0, 8.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = num / den
    # A weight of 1e-3 is one valid pixel's share among ~1000: too little
    ok = den > 1e-3
    out = np.where(valid, disp, np.where(ok, spread, 0)).astype(np.float32)
    rest = ~valid & ~ok
    if rest.any():
        out = cv2.inpaint(out, rest.astype(np.uint8), 3, cv2.INPAINT_TELEA)
    return out


# --------------------------------------------------------------------------
# The importer


def import_stereo(
    left,
    right,
    calib: StereoCalib | None = None,
    *,
    preset: str = "default",
    units: Units = "m",
    scale: float = 1.0,
    offset: float = 0.0,
    confidence_threshold: float | None = None,
    alpha: Literal["trusted", "opaque"] = "trusted",
    disparity_channel: bool = False,
    min_disparity: int = 0,
    num_disparities: int | None = None,
    names: tuple[str, str] | None = None,
    **params,
):
    """Depth image of the left photograph of a rectified stereo pair.

    Parameters
    ----------
    left, right : ndarray of shape (H, W, 3) or (H, W), or path
        The photographs (sRGB-encoded, RGB order): uint8, uint16, or float
        in [0, 1]; paths are read with :func:`read_stereo_image`.
    calib : StereoCalib, optional
        From :func:`read_middlebury_calib`, :func:`read_q_matrix` or
        :func:`calib_from_q`. If None, :meth:`StereoCalib.uncalibrated`
        (depth right only up to `scale`).
    preset : {'draft', 'default', 'final'}
        Matcher settings (:data:`PRESETS`).
    units : {'m', 'mm'}
        World unit of the depth and of `offset`.
    scale, offset : float
        Depth scaling ``Z * scale + offset`` (the thesis' interactive depth
        scaling, section 6.1), for pairs whose scale is unknown or to match
        another image's depths. The camera is unchanged: points move along
        their pixel rays.
    confidence_threshold : float, optional
        Confidence above which a depth is trusted; if None,
        :data:`reshadow._constants.STEREO_CONFIDENCE_THRESHOLD`.
    alpha : {'trusted', 'opaque'}
        'trusted': alpha 1 where the depth is trusted, 0 elsewhere (colour
        premultiplied by it), so a depth composite shows the photograph only
        where its depth is known. 'opaque': alpha 1 wherever there is depth
        (filled depths included), for a background plate.
    disparity_channel : bool
        Also store the ``disparity`` channel (pixels; NaN where none).
    min_disparity, num_disparities, **params
        As :func:`match_stereo`.
    names : (str, str), optional
        Names of the two images in messages (default: the paths, or
        'left'/'right').

    Returns
    -------
    image : reshadow.image.DepthImage
        ``rgba`` the left image, linear, premultiplied; ``z`` planar depth in
        `units`, +inf where there is none; ``camera`` the left camera
        (``worldToCamera`` the identity); channels ``Z.confidence`` (0..1),
        ``Z.filled`` (1 where the depth was filled, not matched), and
        ``disparity`` if asked for.

    Raises
    ------
    StereoError
        If the images differ in size (naming both), cannot be read, or the
        calibration is for another image size.
    """
    from .image import DepthImage

    units = validate_method(units, ("m", "mm"), "units")
    alpha = validate_method(alpha, ("trusted", "opaque"), "alpha")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"`scale` must be a positive number, got {scale}")
    if not np.isfinite(offset):
        raise ValueError(f"`offset` must be finite, got {offset}")
    thr = (
        STEREO_CONFIDENCE_THRESHOLD
        if confidence_threshold is None
        else confidence_threshold
    )
    if not 0 <= thr < 1:
        raise ValueError(f"`confidence_threshold` must be in [0, 1), got {thr}")
    if names is None:
        names = tuple(
            str(x) if isinstance(x, (str, os.PathLike)) else n
            for x, n in ((left, "left"), (right, "right"))
        )
    a = _as_image(left, names[0])
    b = _as_image(right, names[1])
    h, w = a.shape[:2]
    if a.shape[:2] != b.shape[:2]:
        raise StereoError(
            f"{names[0]} and {names[1]} differ in size "
            f"({w}x{h} vs {b.shape[1]}x{b.shape[0]}): a rectified pair has "
            "images of one size"
        )
    if calib is None:
        calib = StereoCalib.uncalibrated(w, h)
    if (calib.width, calib.height) not in ((None, None), (w, h)):
        hint = ""
        f = w / calib.width
        if calib.width and calib.height and abs(h - calib.height * f) < 1:
            hint = f" (the images are {f:g}x its size: use calib.scaled({f:g}))"
        raise StereoError(
            f"{calib.name} is for {calib.width}x{calib.height} images but "
            f"{names[0]} is {w}x{h}{hint}"
        )

    # Matching and the sparse-to-dense step
    m = match_stereo(
        a,
        b,
        preset=preset,
        min_disparity=min_disparity,
        num_disparities=num_disparities,
        calib=calib,
        **params,
    )

    # Depth by the calibration, then the manual scale and offset
    z = depth_from_disparity(m.disparity, calib, units=units).astype(np.float64)
    z = z * scale + offset
    no_depth = ~np.isfinite(z) | (z <= 0)
    z[no_depth] = np.inf
    confidence = np.where(no_depth, 0, m.confidence).astype(np.float32)
    filled = (m.filled & ~no_depth).astype(np.float32)

    # Colour: sRGB-decoded (EXR is linear), premultiplied by alpha
    if alpha == "trusted":
        cover = (confidence > thr) & ~no_depth
    else:
        cover = ~no_depth
    rgba = np.empty((h, w, 4), np.float32)
    rgba[..., 3] = cover
    rgba[..., :3] = srgb_to_linear(_unit_range(a)) * rgba[..., 3:4]
    channels = {"Z.confidence": confidence, "Z.filled": filled}
    if disparity_channel:
        d = np.where(no_depth, np.nan, m.disparity).astype(np.float32)
        channels["disparity"] = d
    attributes = [
        ("reshadow:stereo:preset", "string", preset),
        ("reshadow:stereo:baseline", "float", calib.baseline),
        ("reshadow:stereo:doffs", "float", calib.doffs),
        ("reshadow:stereo:numDisparities", "int", int(m.params["num_disparities"])),
    ]
    if scale != 1.0 or offset != 0.0:
        attributes += [
            ("reshadow:stereo:scale", "float", float(scale)),
            ("reshadow:stereo:offset", "float", float(offset)),
        ]
    if not np.isfinite(z).any():
        warnings.warn(
            f"{names[0]}, {names[1]}: no pixel could be matched (identical "
            "images, or no texture): the image has no depth",
            UserWarning,
            stacklevel=2,
        )
    return DepthImage(
        rgba,
        z.astype(np.float32),
        camera=calib.camera(width=w, height=h),
        channels=channels,
        attributes=attributes,
        source=names[0],
    )

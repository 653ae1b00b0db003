"""OpenImageIO plumbing shared by reading and writing: every OIIO call is
checked, and OIIO's silent ``has_error`` flag becomes an
:class:`reshadow.errors.OIIOError`.
"""

from __future__ import annotations

import os

from ..errors import DepthImageError, OIIOError

#: Channel names accepted as depth, in order of preference (OIIO's z_channel).
Z_NAMES = ("Z", "depth.Z", "depth")

#: Attributes this module reads and writes itself (not carried verbatim).
_MANAGED = {
    "worldToCamera",
    "worldToNDC",
    "reshadow:depth",
    "reshadow:sampling",
    "reshadow:lights",
    "reshadow:zmin",
    "reshadow:zmax",
    "reshadow:zbytes",
    "reshadow:pair",
    "ImageDescription",
}


# --------------------------------------------------------------------------
# OIIO plumbing


def _oiio():
    import OpenImageIO as oiio

    return oiio


def filename(path) -> str:
    """`path` (str, bytes or path-like) as the text OpenImageIO takes.

    Raises
    ------
    DepthImageError
        If the name is not UTF-8 (bytes such as 0xff, which the file system
        allows but OpenImageIO cannot be given), naming the file with those
        bytes escaped (``\\xff``).
    """
    name = os.fsdecode(path)
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        shown = name.encode("utf-8", "surrogateescape").decode(
            "utf-8", "backslashreplace"
        )
        raise DepthImageError(
            f"{shown}: the file name is not UTF-8 text, which OpenImageIO cannot "
            "open (rename the file)"
        ) from None
    return name


def _check(buf, what: str):
    """Raise OIIOError if `buf` carries an error (OIIO does not raise)."""
    oiio = _oiio()
    if buf.has_error:
        raise OIIOError(f"{what}: {buf.geterror()}")
    msg = oiio.geterror()
    if msg:
        raise OIIOError(f"{what}: {msg}")
    return buf

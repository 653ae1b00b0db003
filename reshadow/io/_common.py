"""OpenImageIO plumbing shared by reading and writing: every OIIO call is
checked, and OIIO's silent ``has_error`` flag becomes an
:class:`reshadow.errors.OIIOError`.
"""

from __future__ import annotations

from ..errors import OIIOError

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
    "ImageDescription",
}


# --------------------------------------------------------------------------
# OIIO plumbing


def _oiio():
    import OpenImageIO as oiio

    return oiio


def _check(buf, what: str):
    """Raise OIIOError if `buf` carries an error (OIIO does not raise)."""
    oiio = _oiio()
    if buf.has_error:
        raise OIIOError(f"{what}: {buf.geterror()}")
    msg = oiio.geterror()
    if msg:
        raise OIIOError(f"{what}: {msg}")
    return buf

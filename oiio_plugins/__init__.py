"""OpenImageIO plugins of reshadow: the ``reshadow`` command line and ImageBuf ops.

* :mod:`oiio_plugins.cli` -- ``reshadow``, an oiiotool-style command line
  (``reshadow fg.exr bg.exr --zcomposite -o comp.exr``);
* :mod:`oiio_plugins.imagebufalgo` -- ImageBufAlgo-style functions for the
  project's own operations (``zcomposite``, ``porter_duff``, ``position``).

Importing this package is cheap: OpenImageIO and numpy load on first use.
"""

from __future__ import annotations

__all__ = ["main"]


def main(argv=None) -> int:
    """Run the ``reshadow`` command line (see :func:`oiio_plugins.cli.main`)."""
    from .cli import main as _main

    return _main(argv)

"""Work counters: how many rays, triangles and pixels each stage handled.

The public face of the core's counters, for packages over it that count
their own stages into the same table (:mod:`segmentation` counts
``segmentation_pixels``) and for code that checks what a run did:

>>> from reshadow.instrument import count, counting
>>> with counting() as work:
...     count("example_pixels", 12)
>>> work["example_pixels"]
12
"""

from __future__ import annotations

from ._instrument import count, counters, counting

__all__ = ["count", "counters", "counting"]

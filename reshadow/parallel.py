"""Threads for packages over the core: the public face of its helpers.

:class:`Beside` runs a call in a thread of its own while the caller goes
on (:mod:`segmentation` finds its edge classes beside its regions):

>>> from reshadow.parallel import Beside
>>> job = Beside(sum, [1, 2, 3])
>>> job.result()
6
"""

from __future__ import annotations

from ._parallel import Beside

__all__ = ["Beside"]

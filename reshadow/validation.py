"""The checks the core applies to its array inputs, for code built on it.

Packages over the core (:mod:`segmentation`, plug-ins) validate their
arguments as the core does, with the same messages and errors:

* :func:`check_depth`: a 2-D depth array as float with every no-depth
  sentinel (NaN, and 0 on request) turned into +inf;
  :class:`reshadow.errors.NegativeDepthError` for negative depth;
* :func:`check_rgba`: a premultiplied (M, N, 4) colour array as float;
* :func:`float_type`: the float type a computation on a dtype uses;
* :func:`validate_method`: one of a fixed set of strings.

A :class:`reshadow.image.DepthImage` has been checked already: code given one
uses its ``z`` as it is.
"""

from __future__ import annotations

from ._validation import check_depth, check_rgba, float_type, validate_method

__all__ = ["check_depth", "check_rgba", "float_type", "validate_method"]

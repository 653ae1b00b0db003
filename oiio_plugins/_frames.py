"""Frame-sequence wildcards as oiiotool writes them.

* ``#`` is the frame number padded to ``framepadding`` digits (4 unless
  ``--framepadding`` says otherwise) for each ``#``: ``##`` is 8 digits;
* ``@`` is one digit each: ``@@@`` is 3 digits;
* ``%0Nd`` (printf style) is N digits and ignores ``--framepadding``.

Frame ranges (``--frames``): ``1-24``, ``1-24x2`` (every second frame),
``1,3,5`` and mixes (``1-3,10``); negative frames as ``-5-5``. Without
``--frames`` the range is the frames found on disk for the first input name
that has a wildcard.
"""

from __future__ import annotations

import re

__all__ = [
    "expand",
    "find_frames",
    "has_wildcard",
    "parse_frame_range",
]

_WILDCARD = re.compile(r"#+|@+|%0?(\d*)d")


def has_wildcard(text: str) -> bool:
    """True if `text` holds a frame wildcard."""
    return _WILDCARD.search(text) is not None


def _digits(match: re.Match, padding: int) -> int:
    s = match.group(0)
    if s[0] == "#":
        return padding * len(s)
    if s[0] == "@":
        return len(s)
    return int(match.group(1) or 0)


def expand(text: str, frame: int, padding: int = 4) -> str:
    """`text` with every wildcard replaced by `frame`.

    >>> expand("img.#.exr", 7)
    'img.0007.exr'
    >>> expand("img.@@.exr", 7), expand("img.%03d.exr", -7)
    ('img.07.exr', 'img.-07.exr')
    """
    return _WILDCARD.sub(lambda m: f"{frame:0{_digits(m, padding)}d}", text)


def parse_frame_range(text: str) -> list[int]:
    """Frames named by a range: ``1-24``, ``1-24x2``, ``1,3,5``, ``-3--1``.

    Raises
    ------
    ValueError
        If `text` is not a frame range.
    """
    frames: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(-?\d+)(?:-(-?\d+)(?:x(\d+))?)?", part)
        if not m:
            raise ValueError(
                f"invalid frame range {text!r} (expected e.g. 1-24, 1-24x2, 1,3,5)"
            )
        first = int(m.group(1))
        last = int(m.group(2)) if m.group(2) is not None else first
        step = int(m.group(3)) if m.group(3) else 1
        if step < 1:
            raise ValueError(f"invalid frame range {text!r}: step must be >= 1")
        direction = 1 if last >= first else -1
        frames.extend(range(first, last + direction, step * direction))
    return frames


def find_frames(pattern: str, padding: int = 4) -> list[int]:
    """Frame numbers of the existing files that match a wildcard name."""
    import glob  # here: only runs without --frames need it

    parts = _WILDCARD.split(pattern)
    # _WILDCARD has one group: split yields text, group, text, ... keep text
    texts = parts[0::2]
    regex = ""
    globpat = ""
    for i, wild in enumerate(_WILDCARD.finditer(pattern)):
        n = _digits(wild, padding)
        regex += re.escape(texts[i]) + (rf"(-?\d{{{n},}})" if n else r"(-?\d+)")
        globpat += glob.escape(texts[i]) + "*"
    regex += re.escape(texts[-1])
    globpat += glob.escape(texts[-1])
    found = set()
    for path in glob.glob(globpat):
        m = re.fullmatch(regex, path)
        if m and len({int(g) for g in m.groups()}) == 1:
            found.add(int(m.group(1)))
    return sorted(found)

"""Atomic writes: a reader never sees a half-written file.

Images go to a temporary file beside the target (created exclusively,
as ``tempfile.mkstemp`` does) and are renamed over it when complete;
a failure leaves no partial output and never touches an existing file.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import OIIOError
from ._common import _oiio

__all__ = ["atomic_write", "atomic_write_strips"]


def atomic_write(buf, path, *, fileformat: str = "") -> None:
    """Write an ImageBuf to `path` through a temporary file and a rename.

    A failure leaves no partial output and never touches an existing file.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise OIIOError(f"{path}: directory {directory} does not exist")
    spec = buf.spec()
    if hasattr(spec, "getattribute") and spec.getattribute("DateTime") is None:
        # OIIO stamps the wall-clock time on a header without one: an empty
        # stamp keeps outputs bit-identical between runs and machines
        buf.specmod().attribute("DateTime", "")
    tmp = _temporary_file(directory, path)
    try:
        ok = buf.write(tmp, fileformat=fileformat or path.suffix.lstrip("."))
        if not ok or buf.has_error:
            raise OIIOError(f"{path}: could not write: {buf.geterror()}")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_strips(spec, strips, path) -> None:
    """Write an image strip by strip as it is computed, atomically.

    Each strip is compressed and written in a thread of its own while the
    next one is computed (OpenImageIO releases the GIL while it writes), so
    that the two overlap on separate cores. As :func:`atomic_write`, through
    a temporary file and a rename: an error, in a strip or in the writing,
    leaves no partial output and never touches an existing file.

    Parameters
    ----------
    spec : ImageSpec
        The file's header (``DateTime`` is left empty unless it is set).
    strips : iterable of (int, int, ndarray)
        ``(y0, y1, pixels)``, top to bottom, covering every row once: rows
        y0..y1 as float32 arrays of shape (y1 - y0, W, nchannels).
    path : str or Path
    """
    import queue
    import threading

    oiio = _oiio()
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise OIIOError(f"{path}: directory {directory} does not exist")
    spec = oiio.ImageSpec(spec)
    if spec.getattribute("DateTime") is None:
        spec.attribute("DateTime", "")  # as atomic_write: reproducible files
    tmp = _temporary_file(directory, path)
    out = oiio.ImageOutput.create(tmp)
    if out is None:
        os.unlink(tmp)
        raise OIIOError(f"{path}: could not write: {oiio.geterror()}")
    # two strips in flight at most: the one being written, the next one ready
    todo: queue.Queue = queue.Queue(maxsize=1)
    failed: list[str] = []
    written = [0]  # rows in the file

    def writer():
        # takes every item to the end (None), so that a put never blocks
        while (item := todo.get()) is not None:
            if failed:
                continue
            try:
                if out.write_scanlines(item[0], item[1], 0, item[2]):
                    written[0] = item[1]
                else:
                    failed.append(out.geterror() or "write failed")
            except BaseException as exc:  # noqa: BLE001 - reported by the caller
                failed.append(f"{type(exc).__name__}: {exc}")

    thread = None
    opened = False
    it = iter(strips)
    try:
        if not out.open(tmp, spec):
            raise OIIOError(f"{path}: could not write: {out.geterror()}")
        opened = True
        thread = threading.Thread(target=writer, name=f"write {path}")
        thread.start()
        rows = 0
        for y0, y1, pixels in it:
            if failed:
                break
            if y0 != rows:
                raise ValueError(f"strips must cover rows in order: {y0} after {rows}")
            todo.put((y0, y1, pixels))
            rows = y1
        todo.put(None)
        thread.join()
        thread = None
        if not failed and written[0] != spec.height:
            failed.append(f"{written[0]} of {spec.height} rows written")
        closed = out.close()
        opened = False
        if failed or not closed:
            why = failed[0] if failed else out.geterror()
            raise OIIOError(f"{path}: could not write: {why}")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if thread is not None:
            failed.append("stopped")
            todo.put(None)
            thread.join()
        if opened:
            out.close()
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()  # a generator stopped early frees what it holds now


def _temporary_file(directory: Path, path: Path) -> str:
    """A new empty file beside `path`, as ``tempfile.mkstemp`` makes one (a
    random name, created exclusively, mode 0o600), without importing
    tempfile: a few milliseconds of every command's start-up."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL
    flags |= getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    suffix = path.suffix or ".exr"
    for _ in range(100):
        name = os.path.join(directory, f".{path.stem}.{os.urandom(6).hex()}{suffix}")
        try:
            fd = os.open(name, flags, 0o600)
        except FileExistsError:
            continue
        os.close(fd)
        return name
    raise FileExistsError(f"{directory}: no free temporary file name")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

"""Files written whole: a reader (or a run that was stopped) never sees half of one.

Each is written under a unique temporary name beside its place (``.<name>.<random>.part``), then
renamed over it in one step. Light on purpose (the standard library only): the process that draws
``cosim run``'s figures (:mod:`cosim.reports.drawing`) writes through it without loading the run's
modules.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import tempfile
from collections.abc import Iterator
from pathlib import Path


def temp_name(path: Path) -> Path:
    """A new hidden file beside ``path``, named uniquely (``.<name>.<random>.part``)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    os.close(fd)
    return Path(tmp)


def make_ordinary(path: Path) -> None:
    """mkstemp makes files 0600; results are ordinary files (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary name beside ``path`` to write a file under, unique to this call; the file then
    replaces ``path`` in one step, or is removed if the writing failed: ``path`` is always a
    whole file, the old one or the new one."""
    tmp = temp_name(path)
    try:
        yield tmp
        make_ordinary(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


#: not inherited by child processes; bytes as they are (Windows would translate line ends)
_NO_INHERIT_BINARY = getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)


def atomic_write(path: Path, text: str | bytes) -> None:
    """``text`` (UTF-8 if a str) written to ``path`` whole, as :func:`replacing` would, in fewer
    system calls: the temporary file is made with the ordinary mode (0666 less the umask) in one
    ``open`` and written through its descriptor. A sweep's client writes two small files a run
    through it, serially: its cost bounds a large cluster's runs per second (docs/sweeps.md)."""
    if not isinstance(text, str | bytes | bytearray | memoryview):
        raise TypeError(f"{path}: atomic_write takes str or bytes, not {type(text).__name__}")
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    folder, name = os.path.split(os.fspath(path))
    for _ in range(100):
        tmp = os.path.join(folder, f".{name}.{secrets.token_hex(4)}.part")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NO_INHERIT_BINARY, 0o666)
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(f"{path}: no free temporary name beside it")
    try:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise

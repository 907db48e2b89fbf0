"""Files written whole: a reader (or a run that was stopped) never sees half of one.

Each is written under a unique temporary name beside its place (``.<name>.<random>.part``), then
renamed over it in one step. Light on purpose (the standard library only): the process that draws
``cosim run``'s figures (:mod:`cosim.reports.drawing`) writes through it without loading the run's
modules.
"""

from __future__ import annotations

import contextlib
import os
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


def atomic_write(path: Path, text: str | bytes) -> None:
    with replacing(path) as tmp:
        if isinstance(text, bytes):
            tmp.write_bytes(text)
        else:
            tmp.write_text(text, encoding="utf-8")

"""Files written whole or not at all: a temporary name beside the target, renamed into place.

A full disk, a quota, a crash or Ctrl-C during a write leaves the previous file (or none),
never half of one, and no temporary behind. Report folders are swapped whole by
:func:`toolbox.reporting.write_report`; every single file the toolbox writes goes through
:func:`replacing`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

__all__ = ["replacing", "write_atomically"]


@contextlib.contextmanager
def replacing(target: str | os.PathLike[str], *, mode: int = 0o666) -> Iterator[Path]:
    """A temporary path beside ``target``, renamed onto it when the block completes.

    On an exception the temporary is removed and ``target`` is left as it was. The temporary
    ends in the target's suffix, so a writer that goes by the name (Pillow, ffmpeg) sees the
    format; the file gets ``mode`` less the umask (not ``mkstemp``'s private 0600).

    Parameters
    ----------
    target : path
        The file to write; its folder must exist.
    mode : int, optional
        Permission bits before the umask (``0o777`` for a library or a program).

    Yields
    ------
    Path
        The temporary path to write (it exists, empty; a writer may replace it).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> with replacing(folder / "a.txt") as tmp:
    ...     _ = tmp.write_text("whole")
    >>> (folder / "a.txt").read_text(), sorted(p.name for p in folder.iterdir())
    ('whole', ['a.txt'])
    """
    target = Path(target)
    fd, name = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}"
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, mode & ~umask)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomically(target: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write ``target`` with ``write(stream)``, flushed to the disk, whole or not at all.

    Parameters
    ----------
    target : path
        The file to write; its folder must exist.
    write : callable
        ``write(stream)`` writes the content to a binary stream.

    Raises
    ------
    ValueError
        Where the file cannot be written (an ``OSError``: no such folder, no permission, a
        full disk), naming the target: the command line's one-line error.
    """
    try:
        with replacing(target) as tmp, open(tmp, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())  # a full disk may only tell on the flush to it
    except OSError as exc:
        raise ValueError(f"cannot write {target}: {exc.strerror or exc}") from exc

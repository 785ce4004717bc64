"""Atomic file output: a unique temporary file in the target folder, then :func:`os.replace`.

Readers never see a half-written file: a process killed while writing leaves the previous
file intact (and at most a hidden ``.<name>.<random>.tmp<suffix>`` next to it), and
concurrent writers of the same path never share a temporary name (the last one wins, whole).
Shared by every stage that writes files (specs, measurements, studies, reports, scenes, the
CLI): the one private module below the stages (it imports nothing from pfva_dyn).
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "temp_path", "check_writable", "write_error", "write_target"]

_PROBE_BYTES = 1 << 16   # what the output check writes: a full disk refuses it


def temp_path(path: str | Path) -> Path:
    """A new, unique, empty temporary file next to ``path`` (same suffix, ordinary mode).

    The name is ``.<stem>.<random>.tmp<suffix>`` so that writers that check the suffix
    (``.toml``, ``.csv``) accept it.
    """
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=f".tmp{p.suffix}",
                               dir=p.parent if str(p.parent) else ".")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes 0600; give the file ordinary permissions
    return Path(tmp)


def _named(e: OSError, message: str) -> OSError:
    """``e`` again (same class and errno) with a message naming the user's path."""
    err = type(e)(message)
    err.errno = e.errno
    return err


_WHY = {errno.EROFS: "is on a read-only file system", errno.ENOSPC: "is on a full disk",
        errno.EDQUOT: "is over its disk quota", errno.EACCES: "is not writable",
        errno.EPERM: "is not writable", errno.ENOENT: "does not exist"}


def write_error(e: OSError, path: str | Path) -> OSError:
    """The error of a failed write of ``path`` (through a temporary file) naming ``path``,
    not the temporary file, and the reason."""
    why = _WHY.get(e.errno or 0, e.strerror or str(e))
    return _named(e, f"cannot write {str(path)!r}: " + ("its folder " + why if e.errno in _WHY
                                                         else why))


def write_target(path: str | Path) -> Path:
    """The file a write of ``path`` replaces: ``path``, or the file a symbolic link points to
    (the link is kept). Raises ``FileExistsError`` naming ``path`` when that is a folder or
    not a regular file (a device such as /dev/full, a pipe): a file cannot replace it."""
    p = Path(path)
    target = p.resolve() if p.is_symlink() else p
    if target.exists() and not target.is_file():
        what = "a folder" if target.is_dir() else "not a regular file (a device, a pipe)"
        via = f" (a link to {str(target)!r})" if target != p else ""
        raise FileExistsError(f"cannot write {str(p)!r}{via}: it is {what}; expected a file "
                              "name")
    return target


def atomic_write(path: str | Path, data: str | bytes | Callable[[Path], Any], *,
                 encoding: str = "utf-8") -> Path:
    """Write ``path`` atomically.

    Parameters
    ----------
    path : path
        The target file; its folder must exist.
    data : str, bytes, or callable
        Text (written with ``encoding``), bytes, or a function ``writer(tmp_path)`` that
        writes the whole file to the temporary path it is given.
    encoding : str
        For text.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        If the folder is missing, not writable or full, or ``path`` is a folder or a device
        (also behind a symbolic link, whose file is written and the link kept): the message
        names ``path`` (not the temporary file) and the reason; nothing is changed at
        ``path``.
    """
    p = Path(path)
    target = write_target(p)
    tmp: Path | None = None
    try:
        tmp = temp_path(target)
        if callable(data):
            data(tmp)
        else:
            mode = "wb" if isinstance(data, bytes) else "w"
            kw = {} if isinstance(data, bytes) else {"encoding": encoding, "newline": ""}
            with open(tmp, mode, **kw) as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as e:
        raise write_error(e, p) from None
    finally:
        if tmp is not None and tmp.exists():
            tmp.unlink()
    return p


def check_writable(path: str | Path, *, what: str = "output", directory: bool = False) -> Path:
    """Check before any work that ``path`` can be written: its folder exists or can be made,
    and really accepts a file (a probe is written and removed: a read-only mount, a full disk
    and permissions are found even for root, whom permission bits do not stop).

    Parameters
    ----------
    path : path
        A file (or, with ``directory``, a folder to be created or written into).
    what : str
        The option or role named in the error (``"--json"``).
    directory : bool
        ``path`` is a folder.

    Raises
    ------
    PermissionError, NotADirectoryError, IsADirectoryError, FileExistsError, OSError
        Naming ``what``, the path and the reason.
    """
    p = Path(path)
    name = f"{what} {str(p)!r}"
    if directory:
        if p.exists() and not p.is_dir():
            raise NotADirectoryError(f"{name} exists and is not a folder; expected a folder "
                                     "to write into (or a new name)")
        folder = p
    else:
        if p.is_dir():
            raise IsADirectoryError(f"{name} is a folder; expected a file name")
        if p.exists() and not p.is_file():
            raise FileExistsError(f"{name} exists and is not a regular file (a device, a "
                                  "pipe); expected a file name")
        folder = p.parent if str(p.parent) else Path(".")
    probe = folder
    while not probe.exists() and probe != probe.parent:   # the nearest existing ancestor
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(f"{name}: {str(probe)!r} is not a folder")
    try:   # os.access is wrong for root and read-only mounts: really write
        fd, tmp = tempfile.mkstemp(prefix=".pfva-write-test.", dir=probe)
        try:
            os.write(fd, bytes(_PROBE_BYTES))
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(tmp)
    except OSError as e:
        why = _WHY.get(e.errno or 0, f"cannot be written ({e.strerror or e})")
        where = (f"{name}" if directory and probe == folder else
                 f"{name}: its folder" if probe == folder else
                 f"{name}: {str(probe)!r}, where it would be made,")
        raise _named(e, f"{where} {why}") from None
    if not directory and p.exists() and not os.access(p, os.W_OK):
        # os.replace needs only the folder, but a read-only file signals intent
        raise PermissionError(f"{name} exists and is read-only")
    return p

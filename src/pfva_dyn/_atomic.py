"""Atomic file output: a unique temporary file in the target folder, then :func:`os.replace`.

Readers never see a half-written file: a process killed while writing leaves the previous
file intact (and at most a hidden ``.<name>.<random>.tmp<suffix>`` next to it), and
concurrent writers of the same path never share a temporary name (the last one wins, whole).
Shared by every stage that writes files (specs, measurements, studies, reports, scenes, the
CLI): the one private module below the stages (it imports nothing from pfva_dyn).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "temp_path", "check_writable"]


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
        If the folder is missing or not writable (nothing is changed at ``path``).
    """
    p = Path(path)
    tmp = temp_path(p)
    try:
        if callable(data):
            data(tmp)
        else:
            mode = "wb" if isinstance(data, bytes) else "w"
            kw = {} if isinstance(data, bytes) else {"encoding": encoding, "newline": ""}
            with open(tmp, mode, **kw) as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def check_writable(path: str | Path, *, what: str = "output", directory: bool = False) -> Path:
    """Check before any work that ``path`` can be written (its folder exists or can be made,
    and accepts a new file).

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
    PermissionError, NotADirectoryError, IsADirectoryError
        Naming ``what``, the path and the reason.
    """
    p = Path(path)
    folder = p if directory else p.parent
    if not directory and p.is_dir():
        raise IsADirectoryError(f"{what} {str(p)!r} is a folder; expected a file name")
    if directory and p.exists() and not p.is_dir():
        raise NotADirectoryError(f"{what} {str(p)!r} exists and is not a folder")
    probe = folder
    while not probe.exists():   # the nearest existing ancestor must accept new entries
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(f"{what} {str(p)!r}: {str(probe)!r} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionError(f"{what} {str(p)!r}: folder {str(probe)!r} is not writable")
    if probe == folder:
        try:   # os.access can be wrong (root, ACLs, read-only mounts): really try
            tmp = temp_path(folder / (p.name if not directory else "probe"))
            tmp.unlink()
        except OSError as e:
            raise PermissionError(f"{what} {str(p)!r}: folder {str(folder)!r} is not writable "
                                  f"({e.strerror})") from None
    if not directory and p.exists() and not os.access(p, os.W_OK):
        # os.replace needs only the folder, but a read-only file signals intent
        raise PermissionError(f"{what} {str(p)!r} exists and is read-only")
    return p

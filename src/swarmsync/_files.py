"""Writing output files atomically, with the permissions an ordinary write would give."""

from __future__ import annotations

import errno
import os
import stat
import uuid
from collections.abc import Iterable
from pathlib import Path


def write_atomically(path: str | os.PathLike[str], text: str | Iterable[str],
                     newline: str | None = "") -> Path:
    """Write ``text`` (a string, or strings one after the other: a large file need not be in
    memory at once) to ``path`` (UTF-8; ``newline`` as :func:`open` takes it) through a
    temporary file in the same folder renamed over it, so that a reader never sees half a
    file and a failed write leaves the old one.  Parent folders are made.  Returns the path.

    The file gets the mode an ordinary write would: a new one ``0o666`` less the umask (the
    kernel applies it as the temporary file is made), a rewritten one its old mode.  A
    temporary file from :func:`tempfile.mkstemp` is private (``0o600``), and every plan,
    scenario and export once came out readable by its owner alone.

    Raises
    ------
    IsADirectoryError
        ``path`` is a folder, or names none (``""``).
    """
    target = Path(path)
    if not target.name or target.is_dir():  # (else the rename's error names the temporary)
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file to write; add a file "
                                "name", os.fspath(path))
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline=newline) as fh:
            for chunk in [text] if isinstance(text, str) else text:
                fh.write(chunk)
        try:
            os.chmod(tmp, stat.S_IMODE(target.stat().st_mode))
        except FileNotFoundError:
            pass  # a new file: the mode it was made with
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target

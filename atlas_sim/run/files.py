"""Safe writing of run files: a file is the old one or the new one, never half; a full disk
is recognised as such (the bag writer, the recorder and the summary share these)."""

from __future__ import annotations

import errno
import os

__all__ = ["write_atomic", "is_disk_full"]


def write_atomic(path: str, text: str) -> None:
    """Write a text file through a temporary file and a rename: the old file or the new one, never half."""
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def is_disk_full(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)

"""One command at a time writing into an output folder: an advisory lock (flock) on the folder
itself, held while the command writes there and released when it ends, however it ends (the
kernel drops it with the process). No lock file is made, so nothing is left behind; a second
command on the same folder is refused at once. (Recordings lock their own ``.part`` file the
same way: master/recorder.py.)"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


class FolderBusyError(RuntimeError):
    """Another process holds the folder's lock."""


class FolderLock:
    """``path`` (created if missing) locked until :meth:`close` or the end of a ``with``
    block; FolderBusyError at once when another process holds it."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            raise FolderBusyError(
                f"{self.path}: another command is writing into this folder now (it is locked)"
            ) from None

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None

    def __enter__(self) -> "FolderLock":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

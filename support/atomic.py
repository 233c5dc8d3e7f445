"""Output files that appear whole or not at all.

Every file the commands write (tables, figures, JSON summaries) is written under a temporary
name in its own folder and renamed to its name only when it is complete, so that a full disk,
an error or Ctrl-C in the middle leaves no partial file under the name a user or a later step
reads. (Recordings have their own, longer life cycle: master/recorder.py.)
"""

from __future__ import annotations

import contextlib
import os
import uuid
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yield the temporary path to write ``path`` to (same folder and suffix, so that a writer
    choosing its format by the suffix still does); on success it becomes ``path``, on any
    exception it is removed and the exception goes on."""
    path = Path(path)
    # unique to this writer: two processes (or threads) writing one file at once each write
    # their own and the last rename wins, whole
    partial = path.with_name(f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.part{path.suffix}")
    try:
        yield partial
        os.replace(partial, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            partial.unlink()
        if isinstance(exc, OSError):  # say which output it was (a write's error does not)
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise


def write_text(path: str | Path, text: str) -> None:
    """``Path(path).write_text(text)``, whole or not at all."""
    with atomic_path(path) as partial:
        partial.write_text(text)


def output_error(exc: OSError) -> str:
    """An OSError of writing an output as one line: which file and why (nothing partial of
    it was kept)."""
    where = f"{exc.filename}: " if exc.filename else ""
    return f"writing {where}{exc.strerror or exc} (nothing partial was kept)"

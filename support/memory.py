"""Give the heap memory a process has freed back to the operating system.

glibc's malloc keeps freed memory in its arenas (one per thread that allocates), and a buffer
above the mmap threshold raises that threshold, so that later buffers of that size come from an
arena too: a program that allocates large buffers of varying sizes in several threads (the
recorder: batch copies, encoded records, chunks, compressed chunks) sees its resident size
creep up although nothing is kept (docs/performance.md, Memory). ``malloc_trim(0)`` returns the
free pages of every arena. Elsewhere (another C library) this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools


@functools.cache
def _malloc_trim():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


def release_free_memory() -> bool:
    """Return the free heap pages to the system (glibc); False where that is not possible."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True

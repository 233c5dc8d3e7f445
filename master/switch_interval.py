"""Python's thread switch interval, short while a stepping loop needs it (master.schedule: a
loop watched by an observer that works behind, on a thread of its own that holds the GIL for
most of its work; the loop takes the GIL back at each batch's end and would wait up to the
interval, 5 ms by default).

The interval is the process's. Runs may share a process (threads of the user's): the first
loop to shorten it keeps the interval it found, the last one to end puts that back.
"""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager

_lock = threading.Lock()
_users = 0  # loops running with the short interval
_saved = 0.0  # the interval before the first of them


@contextmanager
def short_switch_interval(seconds: float):
    """Python's switch interval at most ``seconds`` inside (and as it was after the last)."""
    global _users, _saved
    with _lock:
        if _users == 0:
            _saved = sys.getswitchinterval()
            sys.setswitchinterval(min(_saved, seconds))
        _users += 1
    try:
        yield
    finally:
        with _lock:
            _users -= 1
            if _users == 0:
                sys.setswitchinterval(_saved)

"""The ``cosim`` console command. Loading the program (numpy, scipy, Pinocchio, pydantic, the
commands' modules) takes about a second; a Ctrl-C during it is held until the loading is done
(an interrupt inside a compiled module's import would surface as an ImportError) and then ends
the command quietly, like a Ctrl-C during a command."""

from __future__ import annotations

import signal
import sys

INTERRUPTED = "cosim: interrupted"
EXIT_INTERRUPTED = 1  # the command's own code for a run stopped by the user


def _load():
    """The parser of every command, built with SIGINT held; (parser, main) or None if the user
    pressed Ctrl-C meanwhile."""
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    try:
        from cosim.app.cli import build_parser, main

        parser = build_parser()
    finally:
        signal.signal(signal.SIGINT, previous)
    import cosim.app

    return None if pressed or cosim.app.interrupted_while_loading else (parser, main)


def main() -> int:
    try:
        loaded = _load()
    except KeyboardInterrupt:  # before the handler was in place
        loaded = None
    if loaded is None:
        print(INTERRUPTED, file=sys.stderr)
        return EXIT_INTERRUPTED
    parser, cli_main = loaded
    return cli_main(parser=parser)

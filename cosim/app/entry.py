"""The ``cosim`` console command. Loading the program (numpy, Pinocchio, pydantic, ...) takes
a moment; Ctrl-C during it ends quietly too, like Ctrl-C during a command."""

from __future__ import annotations

import sys


def main() -> int:
    try:
        from cosim.app.cli import EXIT_FAILED, main as cli_main
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 1
    try:
        return cli_main()
    except KeyboardInterrupt:  # between the command's own handlers (e.g. at exit)
        print("cosim: interrupted", file=sys.stderr)
        return EXIT_FAILED

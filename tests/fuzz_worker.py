"""The fuzz test's worker process: reads one case per line from stdin (JSON: argv, and the
recording to check), runs ``cosim`` in this process with its output captured, and answers with
one JSON line: exit code, stdout and stderr, the recording's status if it exists, whether a
partial file is left, what is left in the temporary folder, and an escaped exception (a bug)
as text. One process for all cases
keeps the import cost out of them; the test kills it when a case hangs or crashes it."""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import sys
import tempfile
import traceback
from pathlib import Path


def _recording(path: str | None) -> dict:
    if not path:
        return {}
    from master.mcap_info import McapReadError, read_summary

    out = Path(path)
    found = {"exists": out.exists(), "partial": out.with_name(out.name + ".part").exists()}
    if out.exists():
        try:
            found["status"] = read_summary(out)[1].get("run", {}).get("status")
        except McapReadError as exc:
            found["status"] = f"unreadable: {exc}"
    return found


def _left_behind() -> list[str]:
    """What the case left in the temporary folder (the test gives this process its own),
    removed so that the next case starts clean."""
    folder = tempfile.gettempdir()
    left = sorted(os.listdir(folder))
    for name in left:
        path = os.path.join(folder, name)
        shutil.rmtree(path, ignore_errors=True) if os.path.isdir(path) else os.unlink(path)
    return left


def main() -> None:
    from cosim.app.cli import main as cosim

    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        case = json.loads(line)
        stdout, stderr = io.StringIO(), io.StringIO()
        escaped = None
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                code = cosim(case["argv"])
            except BaseException:  # noqa: BLE001 - what the test looks for
                code, escaped = None, traceback.format_exc()
        answer = {
            "code": code,
            "stdout": stdout.getvalue()[-4000:],
            "stderr": stderr.getvalue()[-4000:],
            "escaped": escaped,
            "left": _left_behind(),
            **_recording(case.get("recording")),
        }
        print(json.dumps(answer), flush=True)


if __name__ == "__main__":
    main()

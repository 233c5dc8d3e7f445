"""What a binary wheel carries, built from the sources (``python -m cosim.app.prebuild OUT``,
which the wheel's CMake build runs): every shipped FMU (FMI 2.0, and FMI 3.0 of the native
units) into ``OUT/fmu_sources/prebuilt/``
with the key of the sources they were built from (manifest.json), and the compiled kernels
(the master's stepping loop, the compiled kinematics, the dynamics of the packaged robot, the
loader and front end of users' units) into
``OUT/support/prebuilt/``, found there by the key of their sources
(support.toolchain.artifact). The same code paths as ``cosim build`` and a first run: the same
bytes."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path


def prebuild(out: Path) -> list[Path]:
    """Build everything into ``out`` (the wheel's platlib folder); returns the files made."""
    from fmu_sources.build import FMI_VERSIONS, build_all, sources_key
    from support.toolchain import PREBUILT_OUT_ENV

    fmus = out / "fmu_sources" / "prebuilt"
    kernels = out / "support" / "prebuilt"
    os.environ[PREBUILT_OUT_ENV] = str(kernels)
    try:
        _kernels()
    finally:
        del os.environ[PREBUILT_OUT_ENV]
    built = build_all(fmus, fmi=FMI_VERSIONS)  # FMI 2.0 and the native units' FMI 3.0
    from cosim.app.locations import PREBUILT_MANIFEST

    (fmus / PREBUILT_MANIFEST).write_text(json.dumps({"sources": sources_key()}) + "\n")
    return [*built, *sorted(p for p in kernels.rglob("*") if p.is_file())]


def _kernels() -> None:
    """The compiled code a run, `cosim paper`, `cosim bench` and `cosim verify` load."""
    from cosim.dynamics.compiled import build_library as dynamics
    from cosim.kinematics_compiled import build_library as kinematics
    from cosim.robot import load_robot
    from fmu_sources.user_fmu import front_end_library, loader_library
    from master.stepper import build_library as stepper

    stepper()
    kinematics()
    loader_library()  # what cosim build --unit packs into a user's unit
    front_end_library()
    robot = load_robot()
    for payload in (True, False):
        dynamics(robot, payload)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m cosim.app.prebuild OUT_FOLDER", file=sys.stderr)
        return 2
    for path in prebuild(Path(argv[0])):
        print(f"prebuilt {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

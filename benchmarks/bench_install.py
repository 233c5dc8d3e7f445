"""From `pip install` of the binary wheel to the end of the first run: how long a new user
waits (python benchmarks/bench_install.py [--wheel W.whl] [--repeats N]).

Each round makes a fresh virtual environment, installs the wheel with its dependencies (pip,
and uv where it is installed: `pip install uv`), and runs `cosim run paper_ctc_twin
--stop-time 0.5` from an empty folder. Packages come from the installers' caches after the
first round (a user who has installed anything before); the first round's times include any
download. Without --wheel, the wheel is built from this checkout first (not timed).
Prints the machine, each round and the medians.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import machine

ROOT = Path(__file__).resolve().parents[1]


def build_wheel(out: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(ROOT)],
        check=True,
    )
    return next(out.glob("robot_cosim-*.whl"))


def _timed(command: list, cwd: Path, env: dict) -> float:
    started = time.monotonic()
    subprocess.run(
        [str(c) for c in command],
        cwd=cwd,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    return time.monotonic() - started


def install_commands(installer: str, wheel: Path, venv: Path) -> list[list]:
    """A fresh venv and the wheel installed into it, with its dependencies."""
    if installer == "uv":
        uv = shutil.which("uv") or str(Path(sys.executable).parent / "uv")
        return [
            [uv, "venv", "-q", "--seed", "--python", sys.executable, venv],
            [uv, "pip", "install", "-q", "--python", venv / "bin" / "python", wheel],
        ]
    return [
        [sys.executable, "-m", "venv", venv],
        [venv / "bin" / "python", "-m", "pip", "install", "-q", wheel],
    ]


def one_round(installer: str, wheel: Path, work: Path) -> tuple[float, float]:
    """(install s, first-run s) in a fresh venv under ``work``."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["XDG_CACHE_HOME"] = str(work / "cache")  # no compiled code of earlier runs
    venv = work / "venv"
    install_s = sum(
        _timed(command, work, env) for command in install_commands(installer, wheel, venv)
    )
    (work / "empty").mkdir()
    run_s = _timed(
        [venv / "bin" / "cosim", "run", "paper_ctc_twin", "--stop-time", "0.5"], work / "empty", env
    )
    return install_s, run_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", type=Path, help="the wheel (default: build one)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--plan",
        action="store_true",
        help="print the installers found and a round's commands, run nothing",
    )
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    installers = ["pip"] + (
        ["uv"] if shutil.which("uv") or (Path(sys.executable).parent / "uv").exists() else []
    )
    print(machine.machine_info(), flush=True)
    if args.plan:
        for name in installers:
            print(
                f"{name}: "
                + "; ".join(
                    " ".join(map(str, c))
                    for c in install_commands(name, Path("WHEEL"), Path("VENV"))
                )
            )
        return 0
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="bench_install_") as tmp:
        wheel = args.wheel or build_wheel(Path(tmp) / "wheel")
        print(f"wheel: {wheel.name}, {wheel.stat().st_size / 1e6:.2f} MB")
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in installers}
        for repeat in range(args.repeats):
            for name in installers:
                work = Path(tmp) / f"{name}_{repeat}"
                work.mkdir()
                install_s, run_s = one_round(name, wheel, work)
                times[name].append((install_s, run_s))
                print(
                    f"round {repeat + 1} {name:>3}: install {install_s:6.1f} s, first 0.5 s "
                    f"run {run_s:5.1f} s, together {install_s + run_s:6.1f} s",
                    flush=True,
                )
                shutil.rmtree(work)
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("installer  install s  first run s  together s   (medians)")
    for name, rounds in times.items():
        install = statistics.median(r[0] for r in rounds)
        run = statistics.median(r[1] for r in rounds)
        total = statistics.median(r[0] + r[1] for r in rounds)
        print(f"{name:>9}  {install:9.1f}  {run:11.1f}  {total:10.1f}")
    return 0


if __name__ == "__main__":
    machine.run_main(main)

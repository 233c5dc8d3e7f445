"""Wall time of identifying one excitation run (all six joints): `cosim run twin_excitation`
(20 s simulated), then the identification from its encoder angles and motor currents, timed
by stage (loading the recording, the estimate and the consistent link inertials).

    python benchmarks/bench_identify.py [--run RUN.mcap] [--repeats R] [--stop-time T]

Prints the machine, then the median over R repeats per stage. The issue's target: under a
minute for the whole identification.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.app.locations import SCENARIO_DIR, build_stale_fmus, fmu_search  # noqa: E402
from cosim.app.identify_report import load_measurements  # noqa: E402
from cosim.identification.identify import identify  # noqa: E402
from cosim.identification.data import MeasurementError  # noqa: E402
from cosim.robot import load_robot  # noqa: E402
from machine import machine_info, run_main  # noqa: E402
from master.run import run_scenario  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", help="an excitation recording (default: run twin_excitation)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stop-time", type=float, help="simulated s (default: the scenario's)")
    args = parser.parse_args()
    print(machine_info())
    if args.run:
        run = Path(args.run)
    else:
        build_stale_fmus()
        run = Path(tempfile.mkdtemp()) / "twin_excitation.mcap"
        start = time.perf_counter()
        summary = run_scenario(
            SCENARIO_DIR / "twin_excitation.yaml",
            run,
            stop_time=args.stop_time,
            fmu_search=fmu_search(),
            progress=False,
        )
        print(
            f"excitation run ({summary.simulated_s:g} s simulated): "
            f"{time.perf_counter() - start:.1f} s"
        )
    robot = load_robot()
    load, total = [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        measurements = load_measurements(run, robot)
        loaded = time.perf_counter()
        try:
            identify(measurements, robot, str(run))
        except MeasurementError as exc:  # data that cannot identify (too short a --stop-time)
            print(f"bench_identify.py: {exc}", file=sys.stderr)
            return 2
        end = time.perf_counter()
        load.append(loaded - start)
        total.append(end - start)
    print(f"load recording: {statistics.median(load):.2f} s")
    print(
        f"identification, all six joints (load included): {statistics.median(total):.2f} s "
        f"(target < 60 s)"
    )
    return 0


if __name__ == "__main__":
    run_main(main)

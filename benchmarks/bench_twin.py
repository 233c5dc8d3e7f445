"""The full twin's speed: co-simulation real-time factor (the master's stepping-loop time) next
to the monolithic reference's (cosim.app.reference: Radau at rtol 1e-10 between the 10 kHz PWM
events), per scenario, median of several runs.

    python benchmarks/bench_twin.py [--duration 0.2] [--repeats 3] [--scenario paper_ctc_twin ...]

``cosim bench`` measures the rest (the paper's Tables 2-4, the master's cost per FMU call).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

try:
    import cosim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.app.bench import twin_real_time
from cosim.app.paper import machine_info
from cosim.app.reference import config_from_scenario, simulate
from cosim.app.verify import scenario_path
from machine import run_main


def reference_real_time(name: str, duration: float, repeats: int) -> float:
    """Simulated seconds per wall second of the monolithic reference (median)."""
    config = config_from_scenario(scenario_path(name), stop_time=duration)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(config)
        walls.append(time.perf_counter() - start)
    return duration / statistics.median(walls)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=0.2, help="simulated time (s)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--scenario",
        action="append",
        help="scenario name (default: paper_ctc_twin, twin_ctc_elastic)",
    )
    args = parser.parse_args(argv)
    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()
    names = args.scenario or ["paper_ctc_twin", "twin_ctc_elastic"]
    m = machine_info()
    print(f"machine: {m['platform']} | {m['cpu']} | {m['cores']} cores | Python {m['python']}")
    print(
        f"{'scenario':<22} {'co-simulation':>16} {'reference':>16}   (real-time factor, "
        f"median of {args.repeats}, {args.duration:g} s simulated)"
    )
    for name in names:
        cosim_rtf = twin_real_time([name], args.repeats, args.duration)[0]["real_time_factor"]
        ref_rtf = reference_real_time(name, args.duration, args.repeats)
        print(f"{name:<22} {cosim_rtf:>15.3g}x {ref_rtf:>15.3g}x")
    return 0


if __name__ == "__main__":
    run_main(main)

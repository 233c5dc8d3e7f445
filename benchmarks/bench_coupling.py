"""What handing the friction law to the mechanics costs: the twin's real-time factor (the
master's stepping-loop time) with the friction law evaluated inside the mechanics' step
against the same units run without it (a master that ignores the friction-law variables: the
mechanics integrates the drivetrain's linearisation alone, the coupling before), in the same
run, interleaved, median of several runs; with the mechanics' fmi2DoStep time.

    python benchmarks/bench_coupling.py [--repeats 5] [--scenario paper_ctc_model ...] [--stop-time T]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

try:
    import cosim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.app.paper import machine_info
from cosim.app.verify import _NoViewer, scenario_path, without_friction_law
from machine import run_main


def measure(path: Path, work: Path, stop_time: float | None) -> tuple[float, float]:
    """(real-time factor, mechanics doStep s) of one run."""
    from cosim.app.locations import fmu_search
    from master.run import run_scenario

    summary = run_scenario(
        path,
        work / "run.mcap",
        [],
        stop_time=stop_time,
        fmu_search=fmu_search(),
        progress=False,
        extra_channels=_NoViewer(),
    )
    return summary.real_time_factor, summary.do_step_s.get("mechanics", float("nan"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--scenario",
        action="append",
        help="scenario name (default: paper_ctc_twin, paper_ctc_model)",
    )
    parser.add_argument("--stop-time", type=float, help="simulated s (default: the scenario's)")
    args = parser.parse_args(argv)
    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()
    m = machine_info()
    print(f"machine: {m['platform']} | {m['cpu']} | {m['cores']} cores | Python {m['python']}")
    print(
        f"{'scenario':<18} {'with law':>10} {'without':>10} {'change':>8} "
        f"{'mech with':>10} {'mech w/o':>10}   (real-time factor and mechanics doStep s, "
        f"median of {args.repeats}, interleaved)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in args.scenario or ["paper_ctc_twin", "paper_ctc_model"]:
            path = scenario_path(name)
            legacy = without_friction_law(path, work / f"{path.stem}_without_law.yaml")
            runs = {"law": [], "legacy": []}
            for _ in range(args.repeats):
                runs["law"].append(measure(path, work, args.stop_time))
                runs["legacy"].append(measure(legacy, work, args.stop_time))
            rtf = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
            mech = {k: statistics.median(r[1] for r in v) for k, v in runs.items()}
            change = rtf["law"] / rtf["legacy"] - 1.0
            print(
                f"{name:<18} {rtf['law']:>9.3g}x {rtf['legacy']:>9.3g}x {change:>+8.1%} "
                f"{mech['law']:>10.3f} {mech['legacy']:>10.3f}"
            )
    return 0


if __name__ == "__main__":
    run_main(main)

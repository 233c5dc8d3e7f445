"""The ``cosim`` command line: the twin's commands and the master's.

    cosim scenarios                 the shipped scenarios and sweeps
    cosim paper                     the paper's Sections 2-3 as tables
    cosim build [--force] [--fmi 3] package the units as FMUs (cosim.app.locations.fmu_dir)
    cosim build --unit FILE.py      package your own unit (fmu_sources.user_unit) as an FMU
    cosim run [SCENARIO] [...]      run a scenario (default: the full-twin computed torque)
    cosim validate SCENARIO         every problem of a scenario, as file:line: key: problem
    cosim export-ssp SCENARIO       the scenario as an SSP 1.0 archive (cosim run X.ssp runs it)
    cosim inspect FILE              variables of an .fmu, channels and metadata of an .mcap
    cosim plot RUN.mcap|SWEEP_DIR   the paper's figures of a run / a sweep's metrics (PNG)
    cosim compare A.mcap B.mcap     max and RMS differences per signal, overlays
    cosim sweep SWEEP.yaml          many variants of a scenario on Dask
    cosim export RUN.mcap           one CSV/Parquet table per unit
    cosim verify, cosim bench       the co-simulation against the reference; timings

Exit codes: 0 ok, 1 the simulation or check failed, 2 bad usage or bad input.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

import cosim
from cosim.app import locations
from cosim.robot import RobotFileError
from master.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from master.run import terminate_as_interrupt  # loaded with the parser, with Ctrl-C held
from support.atomic import output_error
from support.toolchain import ToolchainError

# modules with add_commands(subparsers)
EXTENSIONS: tuple[str, ...] = (
    "cosim.app.replay_cli",
    "cosim.app.sweep_cli",
    "cosim.app.verify_cli",
    "cosim.app.calibration_cli",
)
SUMMARY_SIGNALS = ("err", "e_dc")  # the controller's tracking error, the drives' DC energy
EXAMPLES = {  # of the master's commands
    "run": "cosim run paper_ctc_twin --stop-time 0.5 --set controller.kp=200 -o runs/stiff.mcap",
    "validate": "cosim validate my_scenario.yaml --set drives.fidelity=switching",
    "inspect": "cosim inspect runs/paper_ctc_twin.mcap",
    "recover": "cosim recover runs/paper_ctc_twin.mcap.part",
    "export-ssp": "cosim export-ssp twin_push -o twin_push.ssp && cosim run twin_push.ssp",
}


def report_twin(summary, console) -> None:
    """The twin's lines of a run summary: tracking error per joint, DC-bus energy."""
    for signals in summary.max_abs.values():
        err = [v for k, v in signals.items() if k.startswith("err[")]
        if err:
            console.print("max |err| per joint \\[rad]: " + "  ".join(f"{e:.3e}" for e in err))
    for unit, signals in summary.max_abs.items():
        if "e_dc" in signals:
            console.print(f"energy drawn from the DC bus ({unit}): {signals['e_dc']:.2f} J")


def check_robot_files(scenario) -> list:
    """Every ``robot_file`` a unit's parameters name loads as a robot file (the units would
    refuse it at instantiation, after the run has started)."""
    from cosim.robot import RobotFileError, load_robot

    problems = []
    for name, unit in scenario.model.units.items():
        path = unit.parameters.get("robot_file")
        if isinstance(path, str) and path:
            try:
                load_robot(path)
            except RobotFileError as exc:
                problems.append(
                    scenario.problem(("units", name, "parameters", "robot_file"), str(exc))
                )
    return problems


def twin_application():
    """The hooks through which the master's run/validate/inspect serve the twin."""
    from master.cli import Application

    return Application(
        resolve_scenario=locations.resolve,
        fmu_search=lambda: locations.fmu_search(),
        prepare_run=lambda path: locations.build_stale_fmus(path),
        summary_signals=SUMMARY_SIGNALS,
        report=report_twin,
        default_scenario=f"{locations.DEFAULT_SCENARIO_NAME}, the full twin's "
        "computed-torque experiment",
        examples=EXAMPLES,
        check=check_robot_files,
    )


def _scenarios(args: argparse.Namespace) -> int:
    from support.yamlsource import YamlSourceError, load_yaml

    for title, folder in (("scenarios", locations.SCENARIO_DIR), ("sweeps", locations.SWEEP_DIR)):
        print(f"{title} (in {folder}):")
        for name, path in locations.shipped(folder).items():
            try:
                description = load_yaml(path)[1].get("description", "")
            except YamlSourceError:
                description = "(unreadable)"
            print(f"  {name:28s} {description}")
    return EXIT_OK


def _paper(args: argparse.Namespace) -> int:
    from cosim.app.paper import run_paper

    return run_paper(robot_path=args.robot, json_path=args.json, quick=args.quick)


def _build_user_units(args: argparse.Namespace) -> int:
    """``cosim build --unit FILE ...``: users' units (fmu_sources/user_unit.py) as FMUs, each
    next to its file unless --out says otherwise; every file is checked before any is
    written."""
    from fmu_sources.user_fmu import build_user_fmu, check_unit
    from fmu_sources.user_unit import UnitFileError
    from support.toolchain import ToolchainError

    if args.units:
        print("cosim build: give either unit names or --unit FILE, not both", file=sys.stderr)
        return EXIT_USAGE
    if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
        print(f"cosim build: --out {args.out}: not a folder", file=sys.stderr)
        return EXIT_USAGE
    checked, targets = [], {}
    for file in args.unit_files:
        try:
            unit = check_unit(Path(file))
        except UnitFileError as exc:
            print(f"cosim build: {exc}", file=sys.stderr)
            return EXIT_USAGE
        out = Path(args.out) if args.out else unit.path.parent
        target = (out / f"{unit.cls.name}.fmu").resolve()
        if target in targets:
            print(
                f"cosim build: {file} and {targets[target]} both make {target}: expected "
                "units of different names",
                file=sys.stderr,
            )
            return EXIT_USAGE
        targets[target] = file
        checked.append((unit, out))
    for unit, out in checked:
        try:
            path = build_user_fmu(unit, out)
        except (ToolchainError, OSError) as exc:
            print(f"cosim build: {unit.path}: {' '.join(str(exc).split())}", file=sys.stderr)
            return EXIT_FAILED
        print(f"built {path}")
    return EXIT_OK


def _build(args: argparse.Namespace) -> int:
    from fmu_sources.build import FMI_VERSIONS, build_all
    from support.toolchain import ToolchainError

    if args.unit_files:
        return _build_user_units(args)
    out = Path(args.out) if args.out else locations.built_fmu_dir()
    try:
        built = build_all(
            out,
            only_stale=not args.force,
            names=args.units or None,
            fmi=tuple(args.fmi) if args.fmi else FMI_VERSIONS,
        )
    except ToolchainError as exc:
        print(f"cosim build: {exc}", file=sys.stderr)
        return EXIT_FAILED
    for path in built:
        print(f"built {path}")
    if not built:
        print(f"cosim build: every FMU in {out} is up to date (--force rebuilds)")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from master.cli import add_commands

    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulated digital twin of a 6-DOF industrial robot.",
        epilog="exit codes: 0 ok, 1 simulation or check failed, 2 bad usage or input\n"
        "example: cosim run paper_ctc_twin",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {cosim.__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    paper = commands.add_parser(
        "paper",
        help="reproduce the paper's Sections 2-3 (kinematics, dynamics, timings)",
        epilog="example: cosim paper --quick --json paper.json",
    )
    paper.add_argument("--robot", help="robot file (default: the project's at_00011.yaml)")
    paper.add_argument("--json", help="also write the results to this JSON file")
    paper.add_argument(
        "--quick", action="store_true", help="shorter horizons and fewer tolerances (for tests)"
    )
    paper.set_defaults(handler=_paper)

    scenarios = commands.add_parser(
        "scenarios",
        help="list the shipped scenarios and sweeps (run them by name)",
        epilog="example: cosim scenarios",
    )
    scenarios.set_defaults(handler=_scenarios)

    build = commands.add_parser(
        "build",
        help="package the units as FMI 2.0 FMUs (<unit>.fmu) and the native ones as "
        "FMI 3.0 FMUs too (<unit>_fmi3.fmu)",
        epilog="example: cosim build --force mechanics drives; cosim build --fmi 3 (your own "
        "unit: cosim build --unit my_controller.py)",
    )
    build.add_argument(
        "--fmi",
        type=int,
        choices=(2, 3),
        action="append",
        help="only this FMI version (repeatable; default: 2 and 3)",
    )
    build.add_argument("units", nargs="*", help="only these units (default: all)")
    build.add_argument(
        "--unit",
        dest="unit_files",
        action="append",
        default=[],
        metavar="FILE.py",
        help="package your own unit, a Python file with one "
        "fmu_sources.user_unit.Unit class, as an FMU "
        "next to the file (repeatable)",
    )
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.add_argument(
        "--out", help="output folder (default: ./fmus of a checkout, else the per-user cache)"
    )
    build.set_defaults(handler=_build)

    add_commands(commands, twin_application())
    for module in EXTENSIONS:  # commands that live with their own concern
        importlib.import_module(module).add_commands(commands)
    return parser


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """Run one command (``argv``: default sys.argv[1:]; ``parser``: build_parser()'s, when the
    caller built it already)."""
    parser = parser or build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "handler", None):
            parser.print_help()
            return EXIT_USAGE
        with terminate_as_interrupt():  # SIGTERM ends a command as Ctrl-C does
            return args.handler(args)
    except RobotFileError as exc:
        print(f"cosim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ToolchainError as exc:  # FMUs or kernels to build, and no working compiler
        print(f"cosim {args.command}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # the reader (e.g. `| head`) went away: stop quietly
        silence_stdout()
        return EXIT_FAILED
    except OSError as exc:  # an output that cannot be written (a full disk): none partial
        print(f"cosim: {output_error(exc)}", file=sys.stderr)
        return EXIT_FAILED


def silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush raises no second
    BrokenPipeError (the recipe of Python's signal documentation)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())

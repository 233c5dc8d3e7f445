"""``cosim identify``, ``cosim excitation`` and ``cosim import``: from a robot's measured data
to a calibrated twin (docs/calibration.md).

    cosim identify RUN.mcap [-o robot_identified.yaml] [--robot PRIOR.yaml] [--json FILE]
    cosim excitation [--robot FILE] [--frequency HZ] [--seed N] [-o SCENARIO.yaml]
    cosim import LOG [-o RUN.mcap] [--map MAPPING.yaml] [--time COLUMN] ...

Exit codes: 0 ok, 2 bad usage or bad input (the message says what and where).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from master.cli import EXIT_OK, EXIT_USAGE


def add_commands(commands) -> None:
    identify = commands.add_parser(
        "identify",
        help="identify a robot's inertial parameters and friction from a run",
        epilog="example: cosim identify runs/twin_excitation.mcap -o robot_identified.yaml",
        description="From the encoder angles and motor currents (or drive torques) of a "
        "recording: base inertial parameters by weighted least squares on "
        "Pinocchio's joint-torque regressor, per-joint Stribeck friction by "
        "nonlinear least squares, a physically consistent set of link inertials; "
        "writes a robot file, prints the parameters with their standard deviations "
        "and the residual RMS per joint, and a PNG of measured against predicted "
        "torque. Exit 0 ok, 2 bad input.",
    )
    identify.add_argument("run", help="a recording (MCAP) of an excitation run")
    identify.add_argument(
        "-o",
        "--out",
        default="robot_identified.yaml",
        help="robot file to write (default: robot_identified.yaml)",
    )
    identify.add_argument(
        "--robot",
        help="the prior robot file: kinematics, gears, motors, "
        "and the start of the fit (default: the shipped one)",
    )
    identify.add_argument("--json", help="also write the estimate as JSON to this file")
    identify.add_argument("--figure", help="the torque figure (default: <out>_torque.png)")
    identify.set_defaults(handler=_identify)

    excitation = commands.add_parser(
        "excitation",
        help="design a Fourier-series excitation inside the robot's limits",
        epilog="example: cosim excitation --frequency 0.1 -o my_excitation.yaml",
        description="Choose the Fourier coefficients of an excitation trajectory that keep "
        "every joint inside its position, speed, acceleration and torque limits "
        "and make the identification regressor well conditioned; print the "
        "condition number and the share of each limit used, and write the "
        "twin_excitation scenario with these coefficients. Exit 0 ok, 2 bad input.",
    )
    excitation.add_argument("--robot", help="robot file (default: the shipped one)")
    excitation.add_argument(
        "--frequency",
        type=float,
        default=0.1,
        help="base frequency in Hz (default 0.1: a 10 s period)",
    )
    excitation.add_argument(
        "--seed", type=_seed, default=0, help="seed of the random start (an integer >= 0)"
    )
    excitation.add_argument("-o", "--out", help="write the scenario here")
    excitation.set_defaults(handler=_excitation)

    from cosim.app.import_log import add_import_command

    add_import_command(commands)


def _seed(text: str) -> int:
    """A seed of numpy's generators: an integer >= 0 (argparse's type)."""
    import argparse

    try:
        seed = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if seed < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {seed}")
    return seed


def _identify(args) -> int:
    from master.mcap_info import McapReadError

    from cosim.app.identify_report import load_measurements, report_lines
    from cosim.identification.data import MeasurementError
    from cosim.identification.identify import identify
    from cosim.robot import RobotFileError, default_robot_path, load_robot

    prior_path = Path(args.robot) if args.robot else default_robot_path()
    prior = load_robot(prior_path)  # a RobotFileError is reported by cosim.app.cli.main
    try:
        measurements = load_measurements(args.run, prior)
        identified = identify(measurements, prior, str(args.run))
    except (McapReadError, MeasurementError, ValueError) as exc:
        print(f"cosim identify: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out)
    figure = Path(args.figure) if args.figure else out.with_name(f"{out.stem}_torque.png")
    try:
        _write_identified(identified, args, prior_path, out, figure)
    except RobotFileError as exc:  # what would be written does not load: nothing was
        detail = " ".join(line.strip() for line in str(exc).splitlines()[1:])
        print(
            f"cosim identify: {args.run}: the identified robot is not a valid robot file "
            f"({detail}); nothing was written",
            file=sys.stderr,
        )
        return EXIT_USAGE
    for line in report_lines(identified, measurements.sources):
        print(line)
    for path in (out, figure) + ((Path(args.json),) if args.json else ()):
        print(f"wrote {path}")
    return EXIT_OK


def _write_identified(identified, args, prior_path: Path, out: Path, figure: Path) -> None:
    """The robot file (checked by loading it), the figure and the JSON, each under a temporary
    name, all renamed only when every one is whole (support.atomic): a failure leaves none."""
    import contextlib

    from cosim.app.identify_report import report_json, torque_figure
    from cosim.identification.identify import write_robot_file
    from cosim.robot import RobotFileError, load_robot
    from support.atomic import atomic_path

    note = (
        f"Identified by `cosim identify {args.run}` from its encoder angles and motor "
        f"currents;\nprior (kinematics, gears, motors, rotor inertia J_m): {prior_path}.\n"
        "Link inertials: a physically consistent set producing the identified base "
        "parameters.\nFriction: per joint, identified (Stribeck, Eqs. 25-26)."
    )
    with contextlib.ExitStack() as stack:
        robot_file = stack.enter_context(atomic_path(out))
        write_robot_file(identified, prior_path, robot_file, note)
        try:
            load_robot(robot_file)  # what is written is a valid robot file
        except RobotFileError as exc:  # named as the output, not the temporary file
            raise RobotFileError(str(exc).replace(robot_file.name, out.name)) from None
        torque_figure(identified, stack.enter_context(atomic_path(figure)))
        if args.json:
            stack.enter_context(atomic_path(args.json)).write_text(
                json.dumps(report_json(identified), indent=1)
            )


def _excitation(args) -> int:
    import math

    from cosim.excitation import ExcitationError, design_excitation
    from cosim.robot import default_robot_path, load_robot

    if not (math.isfinite(args.frequency) and args.frequency > 0):
        print(
            f"cosim excitation: --frequency must be a finite number > 0 Hz, got {args.frequency}",
            file=sys.stderr,
        )
        return EXIT_USAGE
    robot_path = args.robot or default_robot_path()
    robot = load_robot(robot_path)
    try:
        design = design_excitation(robot, base_frequency_hz=args.frequency, seed=args.seed)
    except ExcitationError as exc:
        print(f"cosim excitation: {robot_path}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"condition number of the base regressor over a period: {design.condition_number:.1f}")
    for name, usage in design.usage.items():
        print(f"{name:>12} limit used per joint: " + "  ".join(f"{100 * u:5.1f} %" for u in usage))
    if args.out:
        from support.atomic import write_text

        write_text(args.out, excitation_scenario(design, args.robot))
        print(f"wrote {args.out}")
    return EXIT_OK


def _flow(values) -> str:
    return "[" + ", ".join(f"{v:.4f}" for v in values) + "]"


def excitation_scenario(design, robot_file: str | None) -> str:
    """The twin_excitation scenario with this design's coefficients (rounded to 1e-4, the
    first harmonic recomputed so that the series still starts at rest)."""
    import numpy as np

    from cosim.app.locations import SCENARIO_DIR

    s = design.series
    a, b = np.round(s.a, 4), np.round(s.b, 4)
    l = np.arange(1, a.shape[1] + 1)
    a[:, 0] = -a[:, 1:].sum(axis=1)
    b[:, 0] = -(l[1:] * b[:, 1:]).sum(axis=1)
    text = (SCENARIO_DIR / "twin_excitation.yaml").read_text()
    out = []
    skip = False
    for line in text.splitlines():
        key = line.strip().split(":")[0]
        if skip and line.startswith("                  "):
            continue
        skip = False
        if key in ("fourier_a", "fourier_b"):
            values = a.ravel() if key == "fourier_a" else b.ravel()
            out.append(f"      {key}: {_flow(values)}")
            skip = True
        elif key == "fourier_frequency":
            out.append(f"      fourier_frequency: {s.w_f / (2 * np.pi):.6g}")
        elif key == "theta0":
            out.append(f"      theta0: {_flow(s.q_start)}")
        else:
            out.append(line)
    text = "\n".join(out) + "\n"
    if robot_file:
        text = text.replace(
            "parameters: {armature: true", f"parameters: {{robot_file: {robot_file}, armature: true"
        )
    return text

"""``cosim verify`` and ``cosim bench``: the co-simulation against the monolithic reference,
and wall times against the paper.

    cosim verify [--all] [--scenario NAME ...] [--stop-time S] [--factors 1,2,5,10] [--json FILE]
    cosim bench [--repeats N] [--quick] [--stop-time S] [--json FILE]

Exit codes: 0 ok (verify: every check passed), 1 a check failed, 2 bad usage.
"""

from __future__ import annotations

import sys

from master.cli import EXIT_USAGE


def _factors(text: str) -> tuple[int, ...]:
    import argparse

    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 1,2,5,10, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected integers >= 1, got {text!r}")
    return values


def _add_results_file(command, default: str) -> None:
    """--json FILE, the command's results file: ``default`` unless given, none for ''
    (the handler passes ``args.json or None``)."""
    command.add_argument(
        "--json",
        default=default,
        help=f"results file (default: {default}; '' for none)",
    )


def add_commands(commands) -> None:
    """Add ``verify`` and ``bench`` to an argparse subparsers object."""
    from cosim.app.verify import FACTORS, SCENARIOS

    verify = commands.add_parser(
        "verify",
        epilog="example: cosim verify --scenario twin_ctc_scaled_friction --stop-time 0.5 --factors 1,10",
        help="co-simulation error against the monolithic reference, convergence, energy balance",
        description="Run each scenario through the co-simulation (its own rates, then every "
        "unit step divided by each factor) and through the monolithic reference "
        "(cosim.app.reference: one Radau solver between the PWM and controller "
        "events); print max |q_cosim - q_ref| per joint, the convergence table "
        "and the energy balance; write the results as JSON. Exit 0 when every "
        "check passes, 1 otherwise.",
    )
    verify.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        help=f"scenario name or file (repeatable; default: {', '.join(SCENARIOS)})",
    )
    verify.add_argument(
        "--all",
        action="store_true",
        dest="all_shipped",
        help="every shipped scenario the reference can model (the report lists the others and why)",
    )
    verify.add_argument("--stop-time", type=float, help="shorter horizon (s)")
    verify.add_argument(
        "--factors",
        type=_factors,
        default=FACTORS,
        help="step divisors of the convergence table (default: "
        f"{','.join(map(str, FACTORS))}; 1 is always run)",
    )
    verify.add_argument("--rtol", type=float, default=1e-10, help="the reference's rtol")
    _add_results_file(verify, "runs/verify.json")
    verify.add_argument("--keep", metavar="DIR", help="keep the runs' MCAP files in DIR")
    verify.set_defaults(handler=_verify)

    bench = commands.add_parser(
        "bench",
        epilog="example: cosim bench --quick",
        help="wall times vs the paper's Tables 2-4, the twin's real-time factor, "
        "the master's cost per FMU call",
        description="Median of several runs of: the paper's circle (closed-form and iterative "
        "IK), Eq. 22 forward dynamics and Eq. 23 inverse-dynamics control by each "
        "method, next to the paper's times; the full twin's real-time factor "
        "(averaged and switching inverters); the master's time per FMU call. "
        "Prints and writes JSON.",
    )
    bench.add_argument("--repeats", type=int, default=3, help="runs per measurement (median)")
    bench.add_argument(
        "--quick",
        action="store_true",
        help="the paper's experiments on shorter horizons (scaled up)",
    )
    bench.add_argument("--stop-time", type=float, help="horizon of the twin runs (s)")
    _add_results_file(bench, "runs/bench.json")
    bench.set_defaults(handler=_bench)


def _verify(args) -> int:
    from master.scenario import ScenarioError

    from cosim.app.verify import run_verify

    try:
        return run_verify(
            args.scenario,
            args.stop_time,
            args.factors,
            args.json or None,
            args.keep,
            args.rtol,
            args.all_shipped,
        )
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"cosim verify: {exc}", file=sys.stderr)
        return EXIT_USAGE


def _bench(args) -> int:
    from cosim.app.bench import run_bench

    if args.repeats < 1:
        print(f"cosim bench: --repeats: expected >= 1, got {args.repeats}", file=sys.stderr)
        return EXIT_USAGE
    return run_bench(args.repeats, args.quick, args.stop_time, args.json or None)

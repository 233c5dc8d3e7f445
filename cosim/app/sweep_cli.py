"""The ``sweep`` and ``export`` commands (wired into ``cosim`` through cosim.app.cli.EXTENSIONS).

    cosim sweep SWEEP.yaml [-o DIR] [--scheduler ADDRESS] [--workers N] [--serial]
                [--stop-time S] [--retry-failed]
    cosim export RUN.mcap --format parquet|csv [--signals PATTERN] [-o DIR]

Exit codes: 0 ok, 1 a variant failed (the others ran; see the table), 2 bad usage or input.
"""

from __future__ import annotations

import os
import sys

from master.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE


def add_commands(commands) -> None:
    """Add ``sweep`` and ``export`` to an argparse subparsers object."""
    sweep = commands.add_parser(
        "sweep",
        epilog="example: cosim sweep gains_grid --stop-time 1.0 --workers 2",
        help="run many variants of a scenario on Dask, one results table",
        description="Run every variant of a sweep file (a base scenario plus parameter axes) "
        "as `cosim run` would, on a Dask cluster; write each MCAP and one table "
        "(results.csv, results.parquet) with parameters, status and metrics. "
        "Variants already done are skipped. Exit codes: 0 all ok, 1 some variant "
        "failed, 2 bad sweep file.",
    )
    sweep.add_argument(
        "sweep", help="sweep YAML file, or the name of a shipped one (`cosim scenarios` lists them)"
    )
    sweep.add_argument("-o", "--output", help="output folder (default: runs/sweeps/<name>)")
    engine = sweep.add_mutually_exclusive_group()
    engine.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (its workers "
        "need the project installed; no shared file system needed)",
    )
    engine.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="LocalCluster worker processes (default: one per core)",
    )
    engine.add_argument(
        "--serial",
        action="store_true",
        help="run the variants one after another in this process, no Dask",
    )
    sweep.add_argument("--stop-time", type=float, help="simulated seconds of every variant")
    sweep.add_argument(
        "--retry-failed",
        action="store_true",
        help="run failed variants again (default: keep their recorded failure)",
    )
    sweep.set_defaults(handler=_sweep)

    export = commands.add_parser(
        "export",
        epilog="example: cosim export runs/paper_ctc_twin.mcap --format csv --signals q,err*",
        help="an MCAP recording as one table per unit (CSV or Parquet)",
        description="Write <DIR>/<unit>.csv|parquet for each unit channel of RUN.mcap: a "
        "column 'time' [s] and one column per output, named as in the FMU.",
    )
    export.add_argument("mcap", help="a recording written by cosim run / cosim sweep")
    export.add_argument(
        "--format",
        choices=("parquet", "csv", "rosbag2"),
        default="parquet",
        help="rosbag2: a ROS 2 bag folder (metadata.yaml and the MCAP file) "
        "for readers of bag folders such as rosbags",
    )
    export.add_argument(
        "--signals",
        metavar="PATTERN",
        help="comma-separated names or globs: q,err*,drives.i_q (default: all)",
    )
    export.add_argument(
        "-o", "--output", help="output folder (default: beside the MCAP, named after it)"
    )
    export.set_defaults(handler=_export)


def _sweep(args) -> int:
    from rich.console import Console

    from cosim.app.locations import build_stale_fmus
    from cosim.app.locations import fmu_search
    from cosim.app.sweep import SweepInterrupted, run_sweep
    from master.scenario import ScenarioError

    if args.workers is not None and args.workers < 1:
        print(f"cosim sweep: --workers: expected >= 1, got {args.workers}", file=sys.stderr)
        return EXIT_USAGE
    from cosim.app.locations import SWEEP_DIR, NotFoundError, resolve

    try:
        sweep_file = resolve(args.sweep, SWEEP_DIR, default=None, what="sweep")
    except NotFoundError as exc:
        print(f"cosim sweep: {exc}", file=sys.stderr)
        return EXIT_USAGE
    build_stale_fmus()
    try:
        result = run_sweep(
            sweep_file,
            args.output,
            scheduler=args.scheduler,
            workers=args.workers,
            serial=args.serial,
            fmu_search=fmu_search(),
            stop_time=args.stop_time,
            retry_failed=args.retry_failed,
        )
    except ScenarioError as exc:  # SweepError too
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return EXIT_USAGE
    except SweepInterrupted as stop:
        _interrupted(stop.result)
    console = Console()
    ok, failed, error = (result.count(s) for s in ("ok", "failed", "error"))
    console.print(
        f"[bold]{len(result.rows)}[/] variants: {result.ran} run now, "
        f"{result.skipped} done before; {ok} ok, {failed} failed, {error} engine "
        f"errors; {result.wall_s:.1f} s -> {result.table_csv}"
        + (f", {result.table_parquet.name}" if result.table_parquet else "")
    )
    for row in result.rows:
        if row["status"] != "ok":
            console.print(
                f"  variant {row['variant']} ({row['key']}): {row['status']}: {row['reason']}",
                markup=False,
                highlight=False,
            )
    return EXIT_OK if ok == len(result.rows) else EXIT_FAILED


def _interrupted(result) -> None:
    """Say how far an interrupted sweep got, then end the process at once (EXIT_FAILED):
    the cluster's shutdown would take seconds, and nothing of it needs waiting for."""
    done = sum(row["status"] in ("ok", "failed") for row in result.rows)
    print(
        f"cosim sweep: interrupted after {result.wall_s:.1f} s: {done} of {len(result.rows)} "
        f"variants done ({result.count('ok')} ok), table in {result.table_csv}; the same "
        "command runs the rest",
        file=sys.stderr,
    )
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_FAILED)


def _export(args) -> int:
    from cosim.app.export import export_mcap

    if args.format == "rosbag2":
        return _export_bag(args)
    try:
        written = export_mcap(args.mcap, args.format, args.signals, args.output)
    except ValueError as exc:  # McapReadError too
        print(f"cosim export: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return EXIT_OK


def _export_bag(args) -> int:
    from pathlib import Path

    from master.rosbag2 import BagError, write_bag

    if args.signals:
        print(
            "cosim export: --signals does not apply to --format rosbag2 (the bag holds the "
            "whole recording)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    mcap = Path(args.mcap)
    try:
        print(write_bag(mcap, args.output or mcap.with_suffix("")).parent)
    except BagError as exc:
        print(f"cosim export: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK

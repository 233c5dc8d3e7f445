"""``cosim plot`` and ``cosim compare``: figures of a recorded run, and run-to-run differences.

    cosim plot RUN.mcap [-o DIR]
    cosim compare A.mcap B.mcap [--signals PATTERN] [-o DIR] [--json FILE]

Exit codes: 0 ok, 2 bad usage or an unreadable (malformed, truncated) MCAP file.
"""

from __future__ import annotations

import sys
from pathlib import Path

from master.cli import EXIT_OK, EXIT_USAGE


def add_commands(commands) -> None:
    """Add ``plot`` and ``compare`` to an argparse subparsers object."""
    plot = commands.add_parser(
        "plot",
        epilog="example: cosim plot runs/paper_ctc_twin.mcap -o figures/",
        help="the paper's figure(s) of a recorded run, and the drives' signals",
        description="Write PNG figures of a run: the paper's figure the scenario mirrors "
        "(Figures 6-7, 9, 11, 15-16) and, with a drives unit, motor currents, "
        "voltages, torques and power. Exit 0 ok, 2 unreadable file.",
    )
    plot.add_argument(
        "run",
        help="an MCAP file written by `cosim run`, or a sweep's output "
        "folder (then: each metric against each swept parameter)",
    )
    plot.add_argument("-o", "--out", help="output folder (default: <run>_plots next to it)")
    plot.set_defaults(handler=_plot)

    compare = commands.add_parser(
        "compare",
        epilog="example: cosim compare runs/paper_ctc_model.mcap runs/paper_ctc_twin.mcap --signals controller.err",
        help="differences between two recorded runs, signal by signal",
        description="Match the signals of two runs by channel and name, put each channel on a "
        "common time grid (the coarser run's times inside the overlap; the finer "
        "run linearly interpolated onto them, or no interpolation when both share "
        "the times) and print max and RMS of B - A per signal. Signals in one run "
        "only are listed. Exit 0 ok, 2 bad usage or unreadable file.",
    )
    compare.add_argument("a", help="run A (MCAP)")
    compare.add_argument("b", help="run B (MCAP)")
    compare.add_argument(
        "--signals",
        action="append",
        default=[],
        metavar="PATTERN",
        help="only these signals: a name (controller.err[3]), an array "
        "(controller.err) or a glob (drives.i_*); repeatable or "
        "comma-separated",
    )
    compare.add_argument("-o", "--out", help="write overlay + difference PNGs into this folder")
    compare.add_argument("--json", help="write the result as JSON to this file")
    compare.set_defaults(handler=_compare)


def _plot(args) -> int:
    from master.mcap_info import McapReadError

    from cosim.app.plots import plot_run

    run = Path(args.run)
    if run.is_dir():  # a sweep's folder: each metric against each swept parameter
        from cosim.app.sweep_plots import plot_sweep

        try:
            written = plot_sweep(run, Path(args.out) if args.out else None)
        except ValueError as exc:  # not a sweep folder
            print(f"cosim plot: {run}: {exc}", file=sys.stderr)
            return EXIT_USAGE
        for path in written:
            print(f"wrote {path}")
        return EXIT_OK
    out = Path(args.out) if args.out else run.with_name(f"{run.stem}_plots")
    try:
        written = plot_run(run, out)
    except McapReadError as exc:
        print(f"cosim plot: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if not written:
        print(
            f"cosim plot: {run}: no signals to plot (no tracking error, joint motion or "
            "drive signals)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def _compare(args) -> int:
    from master.compare import GRID_METHOD, compare_runs, read_run
    from master.mcap_info import McapReadError

    patterns = [p.strip() for text in args.signals for p in text.split(",") if p.strip()]
    try:
        run_a, run_b = read_run(args.a), read_run(args.b)
    except McapReadError as exc:
        print(f"cosim compare: {exc}", file=sys.stderr)
        return EXIT_USAGE
    result = compare_runs(run_a, run_b, patterns)
    if not (result.diffs or result.only_a or result.only_b or result.no_overlap):
        print(
            f"cosim compare: no signal matches {', '.join(patterns)!s} in {args.a} or "
            f"{args.b}; signals are named like controller.err[3]",
            file=sys.stderr,
        )
        return EXIT_USAGE
    _print_table(result, GRID_METHOD)
    if args.json:
        result.write_json(args.json)
        print(f"wrote {args.json}")
    if args.out:
        from cosim.app.plots import plot_comparison

        for path in plot_comparison(result, args.out):
            print(f"wrote {path}")
    return EXIT_OK


def _print_table(result, grid_method: str) -> None:
    """A plain fixed-width table (readable in a terminal, a pipe or a log)."""
    print(f"A = {result.a.path} ({result.a.name})")
    print(f"B = {result.b.path} ({result.b.name})")
    print(f"differences B - A; time grid {grid_method}")
    header = ("signal", "unit", "max |B-A|", "at t [s]", "RMS(B-A)", "max |A|", "grid", "samples")
    rows = [
        (
            d.name,
            d.unit,
            f"{d.max_abs:.3e}",
            f"{d.t_max:.4f}",
            f"{d.rms:.3e}",
            f"{d.as_dict()['max_abs_a']:.3e}",
            {"both": "same", "a": "A's", "b": "B's"}[d.grid],
            str(len(d.t)),
        )
        for d in result.diffs
    ]
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    for row in [header] + rows:
        print(
            "  ".join(
                c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))
            ).rstrip()
        )
    for label, names in (
        ("only in A", result.only_a),
        ("only in B", result.only_b),
        ("no time overlap", result.no_overlap),
    ):
        if names:
            print(f"{label} ({len(names)}): {', '.join(names)}")
